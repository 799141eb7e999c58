"""Checks of drake_sa.gaze.filters: hand values, convergence, frame-rate independence."""

import math

import numpy as np
import pytest

from drake_sa.gaze.filters import (
    HmmGoalFilter,
    KalmanGoalFilter,
    KalmanState,
    LastFrameFilter,
    affine_scan,
    hmm_step,
    kalman_gains,
    last_evidence_index,
    run_filter,
)
from drake_sa.gaze.likelihood import gaze_log_likelihood


def fixation_on(index: int, num_goals: int = 4, ratio: float = 4.0) -> np.ndarray:
    """Normalised log frame distribution of a fixation on goal ``index``, the others at d = ratio·σ."""
    distances = np.full(num_goals, ratio)
    distances[index] = 0.0
    centres = np.stack([distances, np.zeros(num_goals)], axis=1)
    return gaze_log_likelihood(np.zeros(2), centres, 1.0, None, 1.0)


def steady(observation, seconds: float, hz: float, goal_filter, num_goals: int = 4) -> np.ndarray:
    steps = int(round(seconds * hz))
    return run_filter(goal_filter, num_goals, [observation] * steps, 1.0 / hz)


# ---------------------------------------------------------------------------------------------
# Kalman
# ---------------------------------------------------------------------------------------------

def test_kalman_single_step_hand_value():
    f = KalmanGoalFilter(q=0.01, r=0.002, epsilon=0.0, initial_variance=0.01)
    state = f.initial_state(2)
    y = np.array([0.8, 0.2])
    dt = 0.1
    # P⁻ = 0.01 + 0.01·0.1 = 0.011, R = 0.002/0.1 = 0.02, k = 0.011/0.031 = 0.354839;
    # m = 0.5 + k·(±0.3) = (0.606452, 0.393548); P = (1 − k)·0.011 = 0.00709677.
    new = f.step(state, np.log(y), dt)
    np.testing.assert_allclose(new.mean, [0.606452, 0.393548], atol=1e-6)
    np.testing.assert_allclose(new.variance, 0.00709677, atol=1e-8)
    np.testing.assert_allclose(f.distribution(new), new.mean)


def test_kalman_converges_to_constant_observation():
    y = np.array([0.7, 0.2, 0.05, 0.05])
    out = steady(np.log(y), 10.0, 30.0, KalmanGoalFilter(epsilon=0.0))
    np.testing.assert_allclose(out[-1], y, atol=1e-4)
    np.testing.assert_allclose(out.sum(axis=1), 1.0)


def test_kalman_default_time_constant():
    f = KalmanGoalFilter()
    assert f.time_constant == pytest.approx(math.sqrt(0.6))  # 0.775 s
    assert 0.5 <= f.time_constant <= 1.0
    # A step in the observation is tracked as a first-order lag: after τ, 1 − e^−1 of the way.
    hz = 30.0
    out = steady(np.array([0.0, -np.inf]), f.time_constant, hz, KalmanGoalFilter(epsilon=0.0), num_goals=2)
    fraction = (out[-1][0] - 0.5) / 0.5
    assert fraction == pytest.approx(1.0 - math.exp(-1.0), abs=0.02)


def test_kalman_without_observation_only_grows_variance():
    f = KalmanGoalFilter()
    state = KalmanState(np.array([0.6, 0.3, 0.1]), np.full(3, 0.004))
    new = f.step(state, None, 0.5)
    np.testing.assert_array_equal(new.mean, state.mean)
    np.testing.assert_allclose(new.variance, 0.004 + f.q * 0.5)


def test_kalman_epsilon_clips_before_normalising():
    f = KalmanGoalFilter(epsilon=0.01)
    state = KalmanState(np.array([0.99, 0.01, 0.0]), np.full(3, 0.004))
    np.testing.assert_allclose(f.distribution(state), np.array([0.99, 0.01, 0.01]) / 1.01)


# ---------------------------------------------------------------------------------------------
# HMM
# ---------------------------------------------------------------------------------------------

def test_hmm_single_step_hand_value():
    f = HmmGoalFilter(hazard_rate=0.0, likelihood_weight=2.0, floor=0.0)
    log_lik = np.log([0.8, 0.2])
    # exponent = 2·0.5 = 1: b ∝ (0.5·0.8, 0.5·0.2) → (0.8, 0.2).
    np.testing.assert_allclose(f.step(f.initial_state(2), log_lik, 0.5), [0.8, 0.2])
    # exponent = 2·0.25 = ½: b ∝ (√0.8, √0.2) = (2/3, 1/3).
    np.testing.assert_allclose(f.step(f.initial_state(2), log_lik, 0.25), [2 / 3, 1 / 3])


def test_hmm_converges_to_the_observed_object():
    out = steady(fixation_on(2), 10.0, 30.0, HmmGoalFilter())
    assert np.argmax(out[-1]) == 2
    # Under constant evidence the hazard (mixing toward uniform) balances the evidence at a fixed
    # point below 1: with the defaults and the others at 4σ, 0.957.
    assert out[-1][2] == pytest.approx(0.957, abs=0.001)
    np.testing.assert_allclose(out[-1], out[-31], atol=1e-9)  # converged: no change in the last 1 s
    np.testing.assert_allclose(out.sum(axis=1), 1.0)
    assert np.all(out >= 0.01 - 1e-12)  # the floor


def test_hmm_default_weight_one_second_to_about_0p9():
    # The docstring's arithmetic: 4 goals, others at 4σ, 1 s at 30 Hz → p ≈ 0.9.
    out = steady(fixation_on(0), 1.0, 30.0, HmmGoalFilter())
    assert out[-1][0] == pytest.approx(0.906, abs=0.005)
    # Without the hazard and the floor: exactly e⁴/(e⁴ + 3).
    bare = steady(fixation_on(0), 1.0, 30.0, HmmGoalFilter(hazard_rate=0.0, floor=0.0))
    assert bare[-1][0] == pytest.approx(math.exp(4.0) / (math.exp(4.0) + 3.0), rel=1e-12)


def test_hmm_relaxes_to_uniform_at_the_hazard_rate():
    f = HmmGoalFilter(hazard_rate=0.4)
    b0 = np.array([0.7, 0.2, 0.06, 0.04])
    state = b0
    hz, seconds = 30, 2.5
    for _ in range(int(hz * seconds)):
        state = f.step(state, None, 1.0 / hz)
    expected = 0.25 + (b0 - 0.25) * math.exp(-0.4 * seconds)
    np.testing.assert_allclose(f.distribution(state), expected, rtol=1e-12)


def test_hmm_floor_is_applied():
    f = HmmGoalFilter(hazard_rate=0.0, likelihood_weight=1.0, floor=0.05)
    out = steady(fixation_on(1, ratio=50.0), 2.0, 30.0, f)
    assert out[-1].min() == pytest.approx(0.05)
    assert out[-1][1] == pytest.approx(1.0 - 3 * 0.05)


def test_hmm_recovers_after_a_goal_switch():
    f = HmmGoalFilter()
    obs = [fixation_on(0)] * 90 + [fixation_on(3)] * 90  # 3 s on goal 0, then 3 s on goal 3
    out = run_filter(f, 4, obs, 1.0 / 30.0)
    assert np.argmax(out[89]) == 0
    assert np.argmax(out[-1]) == 3 and out[-1][3] > 0.9


def test_hmm_robot_frames_carry_no_evidence():
    f = HmmGoalFilter(hazard_rate=0.0)
    on_robot = gaze_log_likelihood(np.zeros(2), np.array([[0.0, 0.0], [4.0, 0.0]]), 1.0, None, 1.0,
                                   robot_weight=1.0)
    b = np.array([0.3, 0.7])
    np.testing.assert_allclose(f.step(b, on_robot, 1.0 / 30.0), b)


# ---------------------------------------------------------------------------------------------
# Both filters
# ---------------------------------------------------------------------------------------------

FILTERS = [KalmanGoalFilter(), HmmGoalFilter()]


def scripted_observations(hz: int, seconds: float) -> list:
    """Gaze on goal 1 for 0.8 s, a 0.2 s blink (None), then goal 3, at ``hz`` frames per second."""
    obs = []
    for k in range(int(round(hz * seconds))):
        t = k / hz
        obs.append(fixation_on(1) if t < 0.8 else None if t < 1.0 else fixation_on(3))
    return obs


@pytest.mark.parametrize("goal_filter", FILTERS, ids=["kalman", "hmm"])
def test_frame_rate_independence(goal_filter):
    seconds = 2.0
    at30 = run_filter(goal_filter, 4, scripted_observations(30, seconds), 1.0 / 30.0)
    at60 = run_filter(goal_filter, 4, scripted_observations(60, seconds), 1.0 / 60.0)
    # Compare at the common instants (every 30 Hz frame end = every other 60 Hz frame end).
    diff = np.max(np.abs(at30 - at60[1::2]))
    assert diff < 0.02, diff
    # Also for a steady fixation, and the result is not trivially uniform.
    s30 = steady(fixation_on(2), seconds, 30.0, goal_filter)
    s60 = steady(fixation_on(2), seconds, 60.0, goal_filter)
    assert np.max(np.abs(s30 - s60[1::2])) < 0.02
    assert s30[-1][2] > 0.5


@pytest.mark.parametrize("goal_filter", FILTERS, ids=["kalman", "hmm"])
def test_determinism_and_purity(goal_filter):
    obs = scripted_observations(30, 2.0)
    a = run_filter(goal_filter, 4, obs, 1.0 / 30.0)
    b = run_filter(goal_filter, 4, obs, 1.0 / 30.0)
    np.testing.assert_array_equal(a, b)
    # step does not modify its input state.
    state = goal_filter.initial_state(4)
    before = goal_filter.distribution(state).copy()
    goal_filter.step(state, fixation_on(0), 1.0 / 30.0)
    np.testing.assert_array_equal(goal_filter.distribution(state), before)


@pytest.mark.parametrize("goal_filter", FILTERS, ids=["kalman", "hmm"])
def test_single_goal(goal_filter):
    obs = [np.zeros(1), None, np.zeros(1)]
    out = run_filter(goal_filter, 1, obs, 1.0 / 30.0)
    np.testing.assert_allclose(out, 1.0)


@pytest.mark.parametrize("goal_filter", FILTERS, ids=["kalman", "hmm"])
def test_initial_distribution_is_uniform(goal_filter):
    np.testing.assert_allclose(goal_filter.distribution(goal_filter.initial_state(5)), 0.2)


@pytest.mark.parametrize("goal_filter", FILTERS, ids=["kalman", "hmm"])
def test_bad_inputs_raise(goal_filter):
    state = goal_filter.initial_state(3)
    with pytest.raises(ValueError):
        goal_filter.step(state, np.zeros(2), 0.1)  # wrong length
    with pytest.raises(ValueError):
        goal_filter.step(state, None, -0.1)


def test_bad_parameters_raise():
    with pytest.raises(ValueError):
        KalmanGoalFilter(q=0.0)
    with pytest.raises(ValueError):
        KalmanGoalFilter(r=-1.0)
    with pytest.raises(ValueError):
        HmmGoalFilter(hazard_rate=-0.1)
    with pytest.raises(ValueError):
        HmmGoalFilter(likelihood_weight=float("nan"))


# ---------------------------------------------------------------------------------------------
# Last frame, padding, and the blocked recurrences
# ---------------------------------------------------------------------------------------------

def test_last_frame_holds_the_last_evidence():
    obs = [None, fixation_on(2), None, fixation_on(0), None]
    out = run_filter(LastFrameFilter(), 4, obs, 1.0 / 30.0)
    np.testing.assert_allclose(out[0], 0.25)
    np.testing.assert_allclose(out[1], np.exp(fixation_on(2)))
    np.testing.assert_allclose(out[2], out[1])
    np.testing.assert_allclose(out[4], np.exp(fixation_on(0)))
    ok = np.array([[False, True, False, True, False], [False, False, False, False, True]])
    assert last_evidence_index(ok).tolist() == [[-1, 1, 1, 3, 3], [-1, -1, -1, -1, 4]]


def test_hmm_step_leaves_padding_goals_out():
    exists = np.array([[True, True, True, False], [True, True, True, True]])
    b = exists / exists.sum(axis=1, keepdims=True)
    evidence = np.where(exists, np.array([[0.0, -1.0, -2.0, 0.0]]), 0.0)
    out = hmm_step(b, 0.99, 0.01 * exists / exists.sum(axis=1, keepdims=True), evidence, 0.01,
                   exists)
    assert out[0, 3] == 0.0 and np.all(out[1] > 0.0)
    np.testing.assert_allclose(out.sum(axis=1), 1.0)
    # the unpadded row is the live filter's step with the same evidence
    step = HmmGoalFilter(hazard_rate=-math.log(0.99), likelihood_weight=1.0, floor=0.01)
    np.testing.assert_allclose(out[1], step.step(b[1], evidence[1], 1.0), rtol=1e-12)


def test_blocked_recurrences_equal_the_stepwise_ones():
    # The same sums in another order: equal to rounding (~1e-16 per operation; 1e-12 leaves room
    # for 500 steps and the Möbius composition's rescaling).
    rng = np.random.default_rng(0)
    dt = rng.uniform(0.0, 0.02, (3, 500))
    ok = rng.uniform(size=(3, 500)) > 0.2
    keep = np.exp(-dt / 0.3)
    add = rng.uniform(size=(3, 500, 4))
    x0 = rng.uniform(size=(3, 4))
    for blocked_out, stepwise_out in zip(affine_scan(keep, add, x0, True),
                                         affine_scan(keep, add, x0, False)):
        np.testing.assert_allclose(blocked_out, stepwise_out, rtol=1e-12)
    v0 = np.full(3, 0.004)
    for blocked_out, stepwise_out in zip(kalman_gains(dt, ok, v0, 0.005, 0.003, True),
                                         kalman_gains(dt, ok, v0, 0.005, 0.003, False)):
        np.testing.assert_allclose(blocked_out, stepwise_out, rtol=1e-12)
