"""Bayes over fixations (drake_sa.gaze.fixation_bayes): the observation model by hand, a
fixation counted once whatever the frame rate, odds that carry over between 4 candidates and 23,
and the live system stepping the same filter."""

from __future__ import annotations

import numpy as np
import pytest

from drake_sa.common.confidence import DEFAULT_MIN_CONFIDENCE
from drake_sa.gaze.attention import votes
from drake_sa.gaze.fixation_bayes import (
    FixationBayesFilter,
    FixationBayesParams,
    fixation_log_likelihood,
    uniform_elsewhere_ratio,
)
from drake_sa.gaze.systems.fixation_likelihood import FixationGoalLikelihood

#: The defaults: 16% of fixations on the goal, 4% on each other object, 72% elsewhere.
GOAL_RATE, OTHER_RATE = 0.16 / 0.72, 0.04 / 0.72


def test_the_observation_model_by_hand():
    # Squarely on object 0: p ∝ λ_goal for goal 0, λ_other for the others (ratio 4).
    log_lik = fixation_log_likelihood(np.array([1.0, 0.0, 0.0]), GOAL_RATE, OTHER_RATE)
    np.testing.assert_allclose(np.exp(log_lik), [GOAL_RATE, OTHER_RATE, OTHER_RATE], rtol=1e-12)
    # Elsewhere (the gripper, the table): every goal alike, so no evidence.
    np.testing.assert_allclose(fixation_log_likelihood(np.zeros(3), GOAL_RATE, OTHER_RATE),
                               0.0, atol=1e-15)
    # Half on object 1, a quarter elsewhere... (r = [0, 0.5, 0.25]): baseline 0.25 + λ_o·0.75.
    r = np.array([0.0, 0.5, 0.25])
    base = 0.25 + OTHER_RATE * 0.75
    want = base + (GOAL_RATE - OTHER_RATE) * r
    np.testing.assert_allclose(fixation_log_likelihood(r, GOAL_RATE, OTHER_RATE), np.log(want),
                               rtol=1e-12)
    # Vectorised over samples.
    both = fixation_log_likelihood(np.array([[1.0, 0.0, 0.0], r]), GOAL_RATE, OTHER_RATE)
    np.testing.assert_allclose(both[1], np.log(want), rtol=1e-12)


def _filter(**overrides) -> FixationBayesFilter:
    # σ = 1 and squarely-on distances of 0 vs 50 σ give responsibilities of 1/(1 + 1/ρ) and 0.
    return FixationBayesFilter(FixationBayesParams(sigma=1.0, elsewhere_ratio=1e12,
                                                   **overrides))


def _fixate(f: FixationBayesFilter, belief: np.ndarray, target: int, seconds: float,
            rate_hz: float) -> np.ndarray:
    distance = np.full(belief.shape[-1], 50.0)
    distance[target] = 0.0
    r = f.responsibilities(distance)
    for _ in range(round(seconds * rate_hz)):
        belief = f.step(belief, r, 1.0 / rate_hz)
    return belief


def test_one_fixation_multiplies_the_odds_by_the_rate_ratio_once_at_any_frame_rate():
    f = _filter(hazard_rate=0.0, floor=0.0)
    for rate_hz in (30.0, 60.0, 120.0):
        b = _fixate(f, f.initial_state(4), 0, 0.3, rate_hz)    # one 0.3 s fixation = T_fix
        # From uniform over 4: odds 4:1:1:1, p = 4/7 (ρ = 1e12: r = 1 − 1e-12).
        np.testing.assert_allclose(b, [4 / 7, 1 / 7, 1 / 7, 1 / 7], atol=1e-9)
    # Two fixations: 16:1:1:1.
    b = _fixate(f, f.initial_state(4), 2, 0.6, 30.0)
    np.testing.assert_allclose(b, np.array([1, 1, 16, 1]) / 19, atol=1e-9)


def test_the_odds_carry_over_between_a_table_of_4_and_a_stock_of_23():
    f = _filter(hazard_rate=0.0, floor=0.0)
    for goals in (4, 23):
        b = _fixate(f, f.initial_state(goals), 1, 0.3, 30.0)
        assert b[1] / b[0] == pytest.approx(4.0, rel=1e-9)
        np.testing.assert_allclose(b.sum(), 1.0, atol=1e-12)


def test_without_evidence_the_hazard_relaxes_and_the_floor_holds():
    f = _filter()                                   # hazard 0.25/s, floor 0.01
    # Ten fixations in a row: the hazard balances the evidence below certainty.
    b = _fixate(f, f.initial_state(4), 0, 3.0, 30.0)
    assert 0.9 < b[0] < 0.99 and b.min() >= 0.01
    sure = b[0]
    for _ in range(30 * 4):                                # 4 s without evidence
        b = f.step(b, None, 1.0 / 30.0)
    # The deviation from uniform shrinks by e^(−0.25·4) = 0.37.
    assert b[0] - 0.25 == pytest.approx((sure - 0.25) * np.exp(-1.0), abs=1e-9)
    # With no hazard the evidence runs into the floor: 0.01 for each other goal.
    f = _filter(hazard_rate=0.0)
    b = _fixate(f, f.initial_state(4), 0, 3.0, 30.0)
    np.testing.assert_allclose(b, [0.97, 0.01, 0.01, 0.01], atol=1e-12)
    with pytest.raises(ValueError, match="goal_rate must be positive"):
        FixationBayesParams(sigma=1.0, elsewhere_ratio=3.0, goal_rate=0.0)


def test_while_the_user_chooses_what_the_eyes_saw_fades_within_a_fixation_or_two():
    f = _filter(hazard_rate=0.0, floor=0.0)
    assert f.params.choice_hazard_rate == pytest.approx(1.0 / 0.3)  # once per mean fixation
    sure = np.array([0.97, 0.01, 0.01, 0.01])
    # 0.6 s without evidence: choosing, the deviation from uniform shrinks by e^(−0.6/0.3) =
    # 0.135; after the first input (hazard 0 here) it stays.
    b = sure.copy()
    for _ in range(18):
        b = f.step(b, None, 1.0 / 30.0, choosing=True)
    np.testing.assert_allclose(b - 0.25, (sure - 0.25) * np.exp(-2.0), atol=1e-12)
    b = sure.copy()
    for _ in range(18):
        b = f.step(b, None, 1.0 / 30.0)
    np.testing.assert_allclose(b, sure, atol=1e-12)
    # So a look at object 2 after 1 s on object 0 leads when the user starts, as the look
    # people choose by; with the goal held fixed, object 0's 1 s still wins.
    for choosing in (True, False):
        b = f.initial_state(4)
        for target, seconds in ((0, 1.0), (2, 0.5)):
            distance = np.full(4, 50.0)
            distance[target] = 0.0
            for _ in range(round(seconds * 30)):
                b = f.step(b, f.responsibilities(distance), 1.0 / 30.0, choosing=choosing)
        assert np.argmax(b) == (2 if choosing else 0)


K = np.array([[829.0, 0.0, 640.0], [0.0, 800.0, 360.0], [0.0, 0.0, 1.0]])
CENTRES = np.array([[300.0, 300.0], [500.0, 320.0], [700.0, 280.0], [520.0, 500.0]])


def test_the_live_system_steps_the_same_filter_and_ignores_the_robot():
    period = 1.0 / 30.0
    dut = FixationGoalLikelihood(len(CENTRES), K, None, DEFAULT_MIN_CONFIDENCE,
                                 "fixation_bayes", period=period)
    f = dut.goal_filter
    context = dut.CreateDefaultContext()
    dut.GetInputPort("object_centres").FixValue(context, CENTRES.ravel())
    dut.GetInputPort("object_visible").FixValue(context, [1.0, 1.0, 1.0, 0.0])  # 3 out of view
    rng = np.random.default_rng(4)
    want = f.initial_state(4)
    for k in range(60):
        xy = CENTRES[1] + rng.normal(0.0, 15.0, 2)
        confidence = 0.2 if k % 10 == 0 else 0.9       # every tenth sample below threshold
        dut.GetInputPort("gaze_point").FixValue(context, [*xy, confidence, k * period])
        context.SetDiscreteState(dut.EvalUniquePeriodicDiscreteUpdate(context))
        distance = np.hypot(*(CENTRES - xy).T)
        distance[3] = np.nan
        want = f.step(want, f.responsibilities(distance) if confidence > 0.5 else None, period)
    got = dut.GetOutputPort("gaze_belief").Eval(context)
    np.testing.assert_allclose(got, want, rtol=0.0, atol=1e-12)   # the same functions
    # 2 s on object 1 (6.7 fixations), 15 px off its centre: it leads (0.53 here). Not near
    # certainty: the fitted ρ = 3.24 leaves even a sample at an object's centre a quarter
    # "elsewhere", so a fixation multiplies its odds by at most (0.24 + 0.76·λ_goal)/(0.24 +
    # 0.76·λ_other) = 1.45, not 4.
    assert np.argmax(got) == 1 and got[1] > 0.45
    assert dut.GetOutputPort("rejected_frames").Eval(context)[0] == 6
    # A fixation on the robot (robot_weight 1) tells nothing: the belief only relaxes.
    dut.GetInputPort("robot_weight").FixValue(context, [1.0])
    before = dut.GetOutputPort("gaze_belief").Eval(context).copy()
    context.SetDiscreteState(dut.EvalUniquePeriodicDiscreteUpdate(context))
    relaxed = f.step(before, None, period)
    np.testing.assert_allclose(dut.GetOutputPort("gaze_belief").Eval(context), relaxed,
                               atol=1e-12)



def test_the_live_system_reads_the_choice_until_the_users_first_input():
    period = 1.0 / 30.0
    dut = FixationGoalLikelihood(len(CENTRES), K, None, DEFAULT_MIN_CONFIDENCE,
                                 "fixation_bayes", {"hazard_rate": 0.0}, period=period)
    f = dut.goal_filter
    context = dut.CreateDefaultContext()
    dut.GetInputPort("object_centres").FixValue(context, CENTRES.ravel())
    dut.GetInputPort("object_visible").FixValue(context, np.ones(4))
    user = dut.GetInputPort("V_WE_user")
    want = f.initial_state(4)
    r = f.responsibilities(np.hypot(*(CENTRES - CENTRES[1]).T))
    # No input, then a NaN (not an input), then a push, then nothing again (latched).
    for k, (V, choosing) in enumerate([(np.zeros(6), True)] * 10 + [(np.full(6, np.nan), True)]
                                      + [(np.eye(6)[3] * 0.1, False)] + [(np.zeros(6), False)] * 5):
        user.FixValue(context, V)
        dut.GetInputPort("gaze_point").FixValue(context, [*CENTRES[1], 0.9, k * period])
        context.SetDiscreteState(dut.EvalUniquePeriodicDiscreteUpdate(context))
        want = f.step(want, r, period, choosing=choosing)
        np.testing.assert_allclose(dut.GetOutputPort("gaze_belief").Eval(context), want,
                                   rtol=0.0, atol=1e-12)
    # Unconnected: never choosing (replay and a caller without a user).
    plain = FixationGoalLikelihood(len(CENTRES), K, None, DEFAULT_MIN_CONFIDENCE,
                                   "fixation_bayes", {"hazard_rate": 0.0}, period=period)
    c = plain.CreateDefaultContext()
    plain.GetInputPort("object_centres").FixValue(c, CENTRES.ravel())
    plain.GetInputPort("object_visible").FixValue(c, np.ones(4))
    plain.GetInputPort("gaze_point").FixValue(c, [*CENTRES[1], 0.9, 0.0])
    c.SetDiscreteState(plain.EvalUniquePeriodicDiscreteUpdate(c))
    np.testing.assert_allclose(plain.GetOutputPort("gaze_belief").Eval(c),
                               f.step(f.initial_state(4), r, period), atol=1e-12)


def test_elsewhere_uniform_over_the_view_leaves_a_fixation_nearly_its_full_odds():
    # ρ = A/(2πσ²) by hand: A = 8π is one kernel's 2πσ² at σ = 2 and four at σ = 1.
    assert uniform_elsewhere_ratio(2.0, 8.0 * np.pi) == pytest.approx(1.0, rel=1e-15)
    assert uniform_elsewhere_ratio(1.0, 8.0 * np.pi) == pytest.approx(4.0, rel=1e-15)
    with pytest.raises(ValueError, match="must be positive"):
        uniform_elsewhere_ratio(0.0, 1.0)
    # The simulation's world image, 1280 × 720 px, at σ = 32 px: ρ = 921600/(2π·1024) = 143.2.
    rho = uniform_elsewhere_ratio(32.0, 1280 * 720)
    assert rho == pytest.approx(143.24, abs=0.01)
    # A sample at object 0's centre, the others 10σ away: r_0 = 1/(1 + 1/ρ + 3e^-10), and the
    # odds of 0 against 1 move by (1/ρ + λ_goal)/(1/ρ + λ_other) = 3.66 (of the full 4); under the
    # attention model's ρ = 3.24, by 1.45.
    for ratio, want in ((rho, (1 / rho + GOAL_RATE) / (1 / rho + OTHER_RATE)),
                        (3.24, 1.45)):
        r = votes(np.array([0.0, 320.0, 320.0, 320.0]), 32.0, ratio)
        log_lik = fixation_log_likelihood(r, GOAL_RATE, OTHER_RATE)
        assert np.exp(log_lik[0] - log_lik[1]) == pytest.approx(want, abs=0.01)
    assert (1 / rho + GOAL_RATE) / (1 / rho + OTHER_RATE) == pytest.approx(3.66, abs=0.01)


def test_the_live_system_over_a_view_uses_its_uniform_elsewhere():
    dut = FixationGoalLikelihood(len(CENTRES), K, None, DEFAULT_MIN_CONFIDENCE,
                                 "fixation_bayes", {"hazard_rate": 0.0}, view_size=(1280, 720))
    p = dut.goal_filter.params
    assert p.elsewhere_ratio == pytest.approx(uniform_elsewhere_ratio(dut.sigma_px, 1280 * 720),
                                              rel=1e-15)
    assert p.hazard_rate == 0.0
    # Without a view, the attention model's ρ.
    plain = FixationGoalLikelihood(len(CENTRES), K, None, filter="fixation_bayes")
    assert plain.goal_filter.params.elsewhere_ratio == pytest.approx(3.24, abs=0.01)
