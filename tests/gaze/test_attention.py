"""The attention model (drake_sa.gaze.attention): votes, two-time-scale forgetting, prediction."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drake_sa.gaze.attention import (
    AttentionFilter,
    AttentionParams,
    aggregate_params,
    default_params,
    load_params,
    sigma_deg_from_cm,
    votes,
)

PARAMS = AttentionParams(sigma=2.0, elsewhere_ratio=math.e**2, tau_fast_s=0.2, tau_slow_s=4.0,
                         kappa_slow=0.05, alpha_s=0.01, max_vote_s=0.1)


def test_votes_hand_checked():
    # on object 0 (d = 0), object 1 at 2σ: kernels 1 and e^-2, elsewhere 1/ρ = e^-2
    r = votes(np.array([0.0, 4.0]), sigma=2.0, elsewhere_ratio=math.e**2)
    total = 1 + 2 * math.exp(-2)
    np.testing.assert_allclose(r, [1 / total, math.exp(-2) / total])
    # at d = σ·ln ρ a lone object gets half the vote
    np.testing.assert_allclose(votes(np.array([[PARAMS.half_vote_distance]]), 2.0, math.e**2), 0.5)


def test_votes_ignore_unknown_objects_and_give_no_nan_far_away():
    r = votes(np.array([[np.nan, 20.0, 22.0], [np.nan, np.nan, np.nan], [1e6, 1e6, 1e6]]),
              2.0, 10.0)
    assert np.all(np.isfinite(r)) and r[0, 0] == 0.0
    np.testing.assert_allclose(r[0, 1] / r[0, 2], math.e)      # exp(2/σ)
    np.testing.assert_allclose(r[0, 1], math.exp(-10) / (math.exp(-10) + math.exp(-11) + 0.1))
    assert np.all(r[1] == 0.0) and np.all(r[2] < 1e-300)        # far from everything: elsewhere


def test_one_step_and_decay_by_hand():
    f = AttentionFilter(PARAMS)
    s = f.step(f.initial_state(2), np.array([0.0, 4.0]), 0.05)
    total = 1 + 2 * math.exp(-2)
    np.testing.assert_allclose(s.fast, [0.05 / total, 0.05 * math.exp(-2) / total])
    np.testing.assert_allclose(s.slow, s.fast)
    later = f.decay(s, 0.2)
    np.testing.assert_allclose(later.fast, s.fast * math.exp(-1.0))
    np.testing.assert_allclose(later.slow, s.slow * math.exp(-0.05))
    n = f.dwell(later)
    np.testing.assert_allclose(f.distribution(later), (n + 0.01) / (n + 0.01).sum())


def test_a_long_gap_counts_at_most_max_vote_s():
    f = AttentionFilter(PARAMS)
    s = f.step(f.initial_state(1), np.array([0.0]), 5.0)
    np.testing.assert_allclose(s.fast, [0.1 * votes(np.array([0.0]), 2.0, math.e**2)[0]])


def test_batched_steps_equal_single_steps_and_frames_without_evidence_only_decay():
    rng = np.random.default_rng(1)
    f = AttentionFilter(PARAMS)
    dist = rng.uniform(0, 10, (3, 50, 4))
    dist[1, :, 2] = np.nan
    usable = rng.random((3, 50)) > 0.3
    dt = rng.uniform(0.01, 0.2, (3, 50))
    batch = f.initial_state((3, 4))
    for k in range(50):
        batch = f.step(batch, dist[:, k], dt[:, k], usable[:, k])
    for e in range(3):
        single = f.initial_state(4)
        for k in range(50):
            single = f.step(single, dist[e, k] if usable[e, k] else None, dt[e, k])
        np.testing.assert_allclose(batch.fast[e], single.fast, rtol=1e-12)
        np.testing.assert_allclose(batch.slow[e], single.slow, rtol=1e-12)


def test_distribution_over_candidates_sums_to_one():
    f = AttentionFilter(PARAMS)
    s = f.step(f.initial_state((2, 3)), np.array([[0.0, 3.0, 9.0], [1.0, 1.0, 1.0]]), 0.05)
    cands = np.array([[True, False, True], [False, False, False]])
    p = f.distribution(s, cands)
    np.testing.assert_allclose(p.sum(axis=1), [1.0, 0.0])
    assert p[0, 1] == 0.0 and p[0, 0] > p[0, 2]
    np.testing.assert_allclose(f.distribution(f.initial_state(4)), 0.25)


def test_shipped_parameters_and_the_degree_conversion():
    params, record = load_params()
    assert params == default_params() and record["units"] == "cm"
    assert 1.0 < params.sigma < 4.0 and params.tau_fast_s < params.tau_slow_s
    assert sigma_deg_from_cm(2.0, 63.0) == pytest.approx(math.degrees(math.atan(2.0 / 63.0)))
    assert sigma_deg_from_cm(2.0, 63.0) == pytest.approx(1.818, abs=1e-3)


def test_bad_parameters_are_rejected():
    with pytest.raises(ValueError, match="sigma must be positive"):
        AttentionParams(0.0, 10.0, 0.1, 1.0, 0.1, 0.0)
    with pytest.raises(ValueError, match="kappa_slow must be >= 0"):
        AttentionParams(1.0, 10.0, 0.1, 1.0, -0.1, 0.0)


def test_aggregate_gaze_is_the_share_of_the_votes_so_far():
    f = AttentionFilter(aggregate_params())
    state = f.initial_state(3)
    on = {0: np.array([0.0, np.inf, np.inf]), 1: np.array([np.inf, 0.0, np.inf])}
    # 0.6 s on object 0, then 0.3 s on object 1, then 20 s elsewhere (the gripper): nothing is
    # forgotten, so the shares stay 2 : 1 (each vote r = 1/(1 + 1/ρ) of its sample).
    for target, seconds in ((0, 0.6), (1, 0.3)):
        for _ in range(round(seconds * 30)):
            state = f.step(state, on[target], 1.0 / 30.0)
    for _ in range(20 * 30):
        state = f.step(state, None, 1.0 / 30.0)
    r = 1.0 / (1.0 + 1.0 / f.params.elsewhere_ratio)
    n = np.array([0.6 * r, 0.3 * r, 0.0]) + 1e-3
    np.testing.assert_allclose(f.distribution(state), n / n.sum(), rtol=1e-6)
