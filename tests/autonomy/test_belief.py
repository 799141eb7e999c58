"""Checks of drake_sa.autonomy.belief against hand-computed values and invariants."""

import math

import numpy as np
import pytest

from drake_sa.autonomy.belief import (
    cap_and_floor,
    fuse_log_linear,
    logsumexp,
    maxent_update,
    normalize_log,
    switch_hazard,
    uniform_log,
)
from drake_sa.autonomy.huber import (
    REFERENCE_PARAMS,
    huber_step_cost,
    huber_value_to_targets,
    q_values,
)
from drake_sa.common.rotations import apply_twist


def random_peaked_beliefs(rng: np.random.Generator, num: int, num_goals: int) -> np.ndarray:
    """Dirichlet draws with small concentration, so many have a max above 0.99 or tiny entries."""
    return rng.dirichlet(np.full(num_goals, 0.05), size=num)


# ---------------------------------------------------------------------------------------------
# Normalisation and the MaxEnt update
# ---------------------------------------------------------------------------------------------

def test_normalize_log_hand_values_and_stability():
    # log of (1, 3) → (1/4, 3/4)
    np.testing.assert_allclose(np.exp(normalize_log(np.log([1.0, 3.0]))), [0.25, 0.75])
    # Shifting by a huge constant changes nothing (no overflow in exp).
    np.testing.assert_allclose(np.exp(normalize_log(np.log([1.0, 3.0]) + 1e4)), [0.25, 0.75])
    np.testing.assert_allclose(np.exp(normalize_log(np.array([0.0, -np.inf]))), [1.0, 0.0])
    np.testing.assert_allclose(np.exp(normalize_log(np.full(3, -np.inf))), 1.0 / 3.0)
    assert logsumexp(np.log([0.2, 0.3])) == pytest.approx(math.log(0.5))


def test_maxent_update_hand_values():
    log_b = uniform_log(2)
    # Q − V = (0.1, 0.4); dt = dt_la, β = 1: b ∝ (e^−0.1, e^−0.4) = (0.904837, 0.670320)
    # → (0.574443, 0.425557).
    log_b1 = maxent_update(log_b, q=np.array([1.1, 2.4]), v=np.array([1.0, 2.0]), dt=0.1)
    np.testing.assert_allclose(np.exp(log_b1), [0.574443, 0.425557], atol=1e-6)
    assert np.exp(log_b1).sum() == pytest.approx(1.0)
    # Half the step (dt = 0.05) halves the exponent: (e^−0.05, e^−0.2) normalised.
    log_b2 = maxent_update(log_b, np.array([1.1, 2.4]), np.array([1.0, 2.0]), dt=0.05)
    expected = np.exp([-0.05, -0.2]) / np.exp([-0.05, -0.2]).sum()
    np.testing.assert_allclose(np.exp(log_b2), expected)
    # β = 2 equals two identical steps with β = 1.
    twice = maxent_update(log_b1, np.array([1.1, 2.4]), np.array([1.0, 2.0]), dt=0.1)
    beta2 = maxent_update(log_b, np.array([1.1, 2.4]), np.array([1.0, 2.0]), dt=0.1, beta=2.0)
    np.testing.assert_allclose(beta2, twice)


def test_update_telescopes_over_a_teleoperated_trajectory():
    # Pure teleoperation, look-ahead = step: x_{t+1} = x_t after u_t for dt_la. Then
    # Σ_t (Q_g(x_t, u_t) − V_g(x_t)) = Σ_t C_g(x_t) + V_g(x_N) − V_g(x_0)  (the V terms cancel),
    # i.e. the per-step updates sum to the MaxEnt-IOC trajectory likelihood.
    params = REFERENCE_PARAMS
    rng = np.random.default_rng(3)
    p_WT = np.array([[0.4, 0.1, 0.0], [0.1, -0.3, 0.2], [0.02, 0.01, 0.0]])
    R_WT = np.stack([np.eye(3)] * 3)
    p, R = np.zeros(3), np.eye(3)
    log_b = uniform_log(3)
    p0, R0 = p, R
    total_cost = np.zeros(3)
    for _ in range(30):
        twist = np.concatenate([rng.normal(scale=0.3, size=3), rng.normal(scale=0.1, size=3)])
        q = q_values(p, R, twist, p_WT, R_WT, params)
        v = huber_value_to_targets(p, R, p_WT, R_WT, params)
        total_cost += huber_step_cost(p, R, p_WT, R_WT, params)
        log_b = maxent_update(log_b, q, v, dt=params.dt_la, dt_la=params.dt_la)
        p, R = apply_twist(p, R, twist, params.dt_la)
    one_shot = normalize_log(uniform_log(3) - total_cost
                             - huber_value_to_targets(p, R, p_WT, R_WT, params)
                             + huber_value_to_targets(p0, R0, p_WT, R_WT, params))
    np.testing.assert_allclose(log_b, one_shot, atol=1e-10)


def test_sum_of_updates_equals_one_update_with_summed_advantage():
    rng = np.random.default_rng(4)
    q = rng.uniform(0.0, 2.0, size=(20, 4))
    v = rng.uniform(0.0, 2.0, size=(20, 4))
    log_b = np.log([0.1, 0.2, 0.3, 0.4])
    stepwise = log_b
    for q_t, v_t in zip(q, v):
        stepwise = maxent_update(stepwise, q_t, v_t, dt=0.025)
    one_shot = maxent_update(log_b, q.sum(axis=0), v.sum(axis=0), dt=0.025)
    np.testing.assert_allclose(stepwise, one_shot, atol=1e-12)


def test_update_is_rate_independent():
    # The same per-look-ahead advantage (Q − V) held for 1 s: 40 steps of 25 ms vs 80 of 12.5 ms.
    advantage = np.array([0.05, 0.2, 0.0])
    coarse = fine = uniform_log(3)
    for _ in range(40):
        coarse = maxent_update(coarse, advantage, np.zeros(3), dt=0.025)
    for _ in range(80):
        fine = maxent_update(fine, advantage, np.zeros(3), dt=0.0125)
    np.testing.assert_allclose(coarse, fine, atol=1e-12)
    # 1 s = 10 look-aheads: b ∝ exp(−10·advantage) = (e^−0.5, e^−2, 1).
    expected = np.exp([-0.5, -2.0, 0.0]) / np.exp([-0.5, -2.0, 0.0]).sum()
    np.testing.assert_allclose(np.exp(coarse), expected)


# ---------------------------------------------------------------------------------------------
# Cap and floor
# ---------------------------------------------------------------------------------------------

def test_cap_spreads_excess_evenly_like_the_reference():
    # excess 0.995 − 0.99 = 0.005, 0.0025 to each of the two others.
    out = cap_and_floor(np.array([0.995, 0.003, 0.002]), floor=0.0)
    np.testing.assert_allclose(out, [0.99, 0.0055, 0.0045], atol=1e-15)
    # Proportional alternative: 0.005 split 3 : 2.
    out = cap_and_floor(np.array([0.995, 0.003, 0.002]), floor=0.0, spread="proportional")
    np.testing.assert_allclose(out, [0.99, 0.006, 0.004], atol=1e-15)


def test_cap_matches_reference_log_space_formula_on_random_inputs():
    # The reference (GoalPredictor.clip_prob) works in log space: with diff_per = (p_max − 0.99)
    # / (G − 1) it adds log(1 + diff_per / p) to every entry, then sets the max to log 0.99.
    rng = np.random.default_rng(11)
    for num_goals in (2, 3, 5):
        for b in random_peaked_beliefs(rng, 200, num_goals):
            log_b = np.log(np.maximum(b, 1e-300))
            top = np.argmax(log_b)
            if log_b[top] > math.log(0.99):
                diff_per = (np.exp(log_b[top]) - 0.99) / (num_goals - 1)
                log_b = log_b + np.log(1.0 + diff_per / np.exp(log_b))
                log_b[top] = math.log(0.99)
            np.testing.assert_allclose(cap_and_floor(b, floor=0.0), np.exp(log_b),
                                       rtol=1e-9, atol=1e-15)


@pytest.mark.parametrize("num_goals", [2, 3, 4, 7])
@pytest.mark.parametrize("floor", [1e-4, 1e-3, 0.01])
@pytest.mark.parametrize("spread", ["even", "proportional"])
def test_cap_and_floor_invariants_on_random_inputs(num_goals, floor, spread):
    rng = np.random.default_rng(1000 * num_goals + int(1e4 * floor))
    for b in random_peaked_beliefs(rng, 300, num_goals):
        out = cap_and_floor(b, 0.99, floor=floor, spread=spread)
        assert out.sum() == pytest.approx(1.0, abs=1e-12)
        assert out.max() <= 0.99 + 1e-12
        assert out.min() >= floor - 1e-15
        assert np.argmax(out) == np.argmax(b)
        # Order is preserved (ties allowed where entries were lifted to the floor).
        order = np.argsort(b, kind="stable")
        assert np.all(np.diff(out[order]) >= -1e-15)
        # Idempotent: a belief that already satisfies both bounds is left alone.
        np.testing.assert_allclose(cap_and_floor(out, 0.99, floor=floor, spread=spread), out,
                                   atol=1e-15)


def test_floor_lifts_small_entries_and_scales_the_excess():
    # G = 2, floor 0.02: cap gives (0.99, 0.01); excess above the floor is (0.97, 0), total 0.97;
    # the mass to share above the floor is 1 − 2·0.02 = 0.96 → (0.02 + 0.96, 0.02).
    out = cap_and_floor(np.array([0.999, 0.001]), 0.99, floor=0.02)
    np.testing.assert_allclose(out, [0.98, 0.02], atol=1e-15)
    # Without a floor the cap alone: (0.99, 0.01).
    np.testing.assert_allclose(cap_and_floor(np.array([0.999, 0.001]), floor=0.0), [0.99, 0.01])
    # A belief inside both bounds is unchanged.
    b = np.array([0.5, 0.3, 0.2])
    np.testing.assert_allclose(cap_and_floor(b, floor=1e-4), b, atol=1e-15)


def test_cap_and_floor_single_goal():
    np.testing.assert_array_equal(cap_and_floor(np.array([1.0]), floor=1e-4), [1.0])
    np.testing.assert_array_equal(cap_and_floor(np.array([1.0]), 0.99, floor=0.0), [1.0])


def test_cap_and_floor_rejects_impossible_bounds():
    with pytest.raises(ValueError):
        cap_and_floor(np.array([0.5, 0.5]), floor=0.6)
    with pytest.raises(ValueError):
        cap_and_floor(np.array([0.5, 0.3, 0.2]), cap=0.3, floor=0.0)
    with pytest.raises(TypeError):
        cap_and_floor(np.array([0.5, 0.5]))  # the floor must be chosen by the caller


# ---------------------------------------------------------------------------------------------
# Hazard and fusion
# ---------------------------------------------------------------------------------------------

def test_switch_hazard():
    b = np.array([0.7, 0.2, 0.1])
    np.testing.assert_array_equal(switch_hazard(b, 0.0, 0.025), b)
    np.testing.assert_allclose(switch_hazard(b, 1e4, 1.0), 1.0 / 3.0)
    # rate 1/s for ln 2 s: keep e^−ln2 = 1/2 → 0.5·b + 0.5/3.
    np.testing.assert_allclose(switch_hazard(b, 1.0, math.log(2.0)), 0.5 * b + 0.5 / 3.0)
    # Rate independent: two steps of dt/2 equal one step of dt.
    half = switch_hazard(switch_hazard(b, 0.8, 0.05), 0.8, 0.05)
    np.testing.assert_allclose(half, switch_hazard(b, 0.8, 0.1))
    assert switch_hazard(b, 0.8, 0.1).sum() == pytest.approx(1.0)


def test_fuse_log_linear():
    p_joystick = np.array([0.5, 0.3, 0.2])
    p_gaze = np.array([0.1, 0.6, 0.3])
    log_ps = np.log(np.stack([p_joystick, p_gaze]))
    # Weights 1: product (0.05, 0.18, 0.06) / 0.29.
    fused = np.exp(fuse_log_linear(log_ps, np.array([1.0, 1.0])))
    np.testing.assert_allclose(fused, np.array([0.05, 0.18, 0.06]) / 0.29)
    # Weight 0 drops a stream, even one with a zero probability (log 0 = −inf).
    log_with_zero = np.stack([np.log(p_joystick), [-np.inf, math.log(0.5), math.log(0.5)]])
    np.testing.assert_allclose(np.exp(fuse_log_linear(log_with_zero, np.array([1.0, 0.0]))),
                               p_joystick)
    # Weight 2 squares: (0.25, 0.09, 0.04) / 0.38.
    np.testing.assert_allclose(np.exp(fuse_log_linear(log_ps[:1], np.array([2.0]))),
                               np.array([0.25, 0.09, 0.04]) / 0.38)
