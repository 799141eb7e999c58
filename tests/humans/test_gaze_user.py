"""Statistics of the simulated eyes and head, measured from the model's own output.

A trial is 10 s at 30 Hz unless said: three objects on the table, the user's first joystick
input at a seed-dependent time in [0.6, 1.5] s, and the hand moving at constant speed from then
on so that it reaches the goal at exactly T = 10 s, when the trial ends. The fixation statistics
come from 400 such trials of the fixation process alone (``fixation_run``), and the goal share's
at other lengths from trials of 5 s and 15 s (``short_run``, ``long_run``); the tracker
statistics from 60 trials with a gaze sample every frame (``sample_run``). Every tolerance below
is 3.5 standard errors of the statistic, computed as stated, plus any stated model
approximation. Fixations are counted as the trial's counter counts them (label runs, blinks
bridged: :func:`label_runs`).
"""

import dataclasses
import math

import numpy as np
import pytest

from drake_sa.evaluation.metrics import fixation_goal_share
from drake_sa.humans.eye_params import (
    DEFAULT_PARAMS,
    MAX_FREE_GOAL_PROBABILITY,
    TARGETS,
    Forced,
    GazeLabel,
    GazeUserParams,
    choice_fixation_probabilities,
    expected_free_fixations,
    fixation_cycle,
    fixation_probabilities,
    free_goal_probability,
    normal_trial_goal_share,
)
from drake_sa.humans.eye_state import (
    STATE_SIZE,
    GazeContext,
    GazeState,
    hand_speeds,
    time_to_arrival,
)
from drake_sa.humans.eyes import (
    choosing,
    goal_probability_now,
    initial_gaze_state,
    step_gaze,
)
from drake_sa.humans.head_motion import base_head_pose, head_motion, head_pose, look_at
from drake_sa.humans.tracker_noise import (
    GazeTargets,
    apply_tracker_offset,
    fixation_point_W,
    gaze_sample,
    sample_stream,
    true_gaze_direction_H,
)

P = DEFAULT_PARAMS
DT = 1.0 / 30.0
T_ARRIVE = 10.0
NUM_TRIALS = 400
NUM_LENGTH_TRIALS = 300  # per length of the goal share's test at 5 s and 15 s
NUM_SAMPLE_TRIALS = 60
NUM_DRAWS = 4000  # trial-level draws only (initial states)
OBJECTS_W = np.array([[0.50, -0.20, 0.05], [0.55, 0.00, 0.05], [0.50, 0.20, 0.05]])
EE_START_W = np.array([0.30, 0.00, 0.40])
ROBOT_W = np.array([[0.00, 0.00, 0.30], [0.10, 0.05, 0.55], [0.25, 0.05, 0.45]])


def targets_at(ee_W: np.ndarray) -> GazeTargets:
    return GazeTargets(objects_W=OBJECTS_W, end_effector_W=ee_W, robot_W=ROBOT_W,
                       table_center_W=np.array([0.55, 0.0, 0.0]),
                       table_half_extents=np.array([0.25, 0.35]))


def run_trial(seed: int, params: GazeUserParams = P, dt: float = DT, duration: float = T_ARRIVE,
              samples: bool = True, first_input=None, hand: bool = True):
    """One trial; returns per-step records and the fixations seen (by index)."""
    goal = seed % len(OBJECTS_W)
    t_in = (0.6 + 0.9 * ((seed * 0.6180339887) % 1.0)) if first_input is None else first_input
    goal_W = OBJECTS_W[goal] + np.array([0.0, 0.0, 0.05])
    state = initial_gaze_state(seed, params, len(OBJECTS_W), goal, first_input_time=t_in)
    steps = int(round(duration / dt))
    rec = dict(t=[], kind=[], label=[], conf=[], err=[], noise_err=[], forced=[], index=[],
               seen=[])
    fixations = {}
    for k in range(steps):
        t = k * dt
        if hand and t >= t_in:
            frac = (t - t_in) / (duration - t_in)
            ee = EE_START_W + frac * (goal_W - EE_START_W)
            tta = duration - t
        else:
            ee, tta = EE_START_W, math.inf
        fixations[state.fixation_index] = (state.kind, state.index, state.forced,
                                           state.saccade_start, state.saccade_end,
                                           state.fixation_end)
        rec["t"].append(t)
        rec["kind"].append(state.kind)
        rec["forced"].append(state.forced)
        rec["index"].append(state.fixation_index)
        rec["label"].append(int(state.label()))
        rec["seen"].append(state.fixations_seen)
        if samples:
            X_WH = head_pose(t, params, seed=seed)
            tg = targets_at(ee)
            d, conf, label = gaze_sample(state, tg, X_WH, sample_stream(seed, k), params)
            assert label == state.label()
            d_true = true_gaze_direction_H(state, tg, X_WH, params)
            d_biased = apply_tracker_offset(state, d_true)
            rec["conf"].append(conf)
            rec["err"].append(math.degrees(math.acos(min(1.0, float(d @ d_true)))))
            rec["noise_err"].append(math.degrees(math.acos(min(1.0, float(d @ d_biased)))))
        info = GazeContext(goal, first_input_time=t_in, time_to_arrival=tta)
        state = step_gaze(state, seed, params, t, dt, info)
    rec = {key: np.array(value) for key, value in rec.items()}
    rec["t_in"] = t_in
    return rec, fixations, state


def label_runs(labels: np.ndarray) -> np.ndarray:
    """The label of each fixation in a trial's frames, as the trial's counter counts them
    (drake_sa.evaluation.metrics.fixation_goal_share): runs of one target label, blink frames
    dropped first."""
    labels = np.asarray(labels).astype(int)
    labels = labels[labels != GazeLabel.BLINK]
    starts = np.isin(labels, [int(t) for t in TARGETS]) & np.concatenate(
        [[True], labels[1:] != labels[:-1]])
    return labels[starts]


@pytest.fixture(scope="module")
def fixation_run():
    return [run_trial(seed, samples=False) for seed in range(NUM_TRIALS)]


@pytest.fixture(scope="module")
def short_run():
    return [run_trial(seed, duration=5.0, samples=False) for seed in range(NUM_LENGTH_TRIALS)]


@pytest.fixture(scope="module")
def long_run():
    return [run_trial(seed, duration=15.0, samples=False) for seed in range(NUM_LENGTH_TRIALS)]


@pytest.fixture(scope="module")
def initial_states():
    return [initial_gaze_state(seed, P, 3, 0) for seed in range(NUM_DRAWS)]


@pytest.fixture(scope="module")
def sample_run():
    return [run_trial(seed) for seed in range(NUM_SAMPLE_TRIALS)]


# --------------------------------------------------------------------------------------------
# Parameters and frames
# --------------------------------------------------------------------------------------------

def test_default_shares_and_free_probabilities():
    assert P.shares().sum() == pytest.approx(1.0)
    assert (P.goal_fixation_share, P.no_goal_fixation_trial_rate, P.grasp_lead_s) == (
        0.16, 0.10, 0.6)
    # A normal trial aims at 0.16 / 0.9, so that with the no-goal trials' 0 the share is 0.16.
    assert normal_trial_goal_share(P) == pytest.approx(0.16 / 0.9)
    probs = fixation_probabilities(P, 3, no_goal_trial=False)
    assert probs.sum() == pytest.approx(1.0)
    assert probs[GazeLabel.GOAL] == pytest.approx(normal_trial_goal_share(P))
    probs = fixation_probabilities(P, 3, no_goal_trial=False, goal_probability=0.05)
    assert probs[GazeLabel.GOAL] == 0.05 and probs.sum() == pytest.approx(1.0)
    # The rest keeps the non-goal shares' ratios: 0.95 · 0.55 / 0.84 on the gripper.
    assert probs[GazeLabel.END_EFFECTOR] == pytest.approx(0.95 * 0.55 / 0.84)
    no_goal = fixation_probabilities(P, 3, no_goal_trial=True, goal_probability=0.05)
    assert no_goal[GazeLabel.GOAL] == 0.0
    # The goal share is redistributed in proportion to the others.
    np.testing.assert_allclose(no_goal[1:], P.shares()[1:] / P.shares()[1:].sum())
    one_object = fixation_probabilities(P, 1, no_goal_trial=False)
    assert one_object[GazeLabel.OTHER_OBJECT] == 0.0 and one_object.sum() == pytest.approx(1.0)
    with pytest.raises(ValueError, match="not in"):
        fixation_probabilities(P, 3, no_goal_trial=False, goal_probability=1.0)


# --------------------------------------------------------------------------------------------
# The free fixations' goal probability
# --------------------------------------------------------------------------------------------

def _share_at_end(s, n, g, N, F, p):
    """f(p) of free_goal_probability's docstring: the expected share at the trial's end."""
    return (g + p * N + F * (1 - p)) / (n + N + F * (1 - p))


def test_free_goal_probability_by_hand():
    # 10 fixations so far, 1 on the goal; 5 free ones to come (this one included) and the lead.
    # p = (0.2·(10 + 5 + 1) − 1 − 1) / (5 − 1·0.8) = 1.2 / 4.2 = 2/7: then the expected share
    # at the end is (1 + 5·2/7 + 5/7) / (10 + 5 + 5/7) = (22/7) / (110/7) = 0.2.
    assert free_goal_probability(0.2, 10, 1, 5, 1) == pytest.approx(2 / 7)
    assert _share_at_end(0.2, 10, 1, 5, 1, 2 / 7) == pytest.approx(0.2)
    # Nothing forced to come and one fixation left: p = 0.2·(n + 1) − g = 0.2·4 − 0.5 = 0.3.
    assert free_goal_probability(0.2, 3, 0.5, 1, 0) == pytest.approx(0.3)
    # The glance and the lead still to come alone make 2 of 3 fixations: none free on the goal.
    assert free_goal_probability(0.2, 0, 0, 1, 2) == 0.0
    # 20 fixations, none on the goal, 2 free and the lead to come: p = 3.6 / 1.2 = 3, out of
    # reach; p = 1 comes nearest (share 2/22 against 1/23), clipped below 1.
    assert free_goal_probability(0.2, 20, 0, 2, 1) == MAX_FREE_GOAL_PROBABILITY < 1.0
    # Two fixations, none on the goal, the glance and the lead to come, one free: f falls with p
    # (a goal fixation now is one the glance extends instead of adding one), from 2/5 at p = 0
    # to 1/3 at p = 1, both above 0.2: the nearer end is p = 1.
    assert _share_at_end(0.2, 2, 0, 1, 2, 0.0) == pytest.approx(2 / 5)
    assert _share_at_end(0.2, 2, 0, 1, 2, 1.0) == pytest.approx(1 / 3)
    assert free_goal_probability(0.2, 2, 0, 1, 2) == MAX_FREE_GOAL_PROBABILITY
    # An unbounded rest of the trial: the target share itself, whatever came before.
    assert free_goal_probability(0.2, 7, 5, math.inf, 2) == 0.2
    with pytest.raises(ValueError, match="need"):
        free_goal_probability(0.2, 3, 4, 2, 1)
    with pytest.raises(ValueError, match="need"):
        free_goal_probability(0.2, 3, 1, 0.5, 1)


def test_expected_free_fixations_and_the_cycle_by_hand():
    # The default cycle: 0.30 s fixation + 0.04 s saccade; variance 0.3²/4 + 0.02²/12.
    mean, cv2 = fixation_cycle(P)
    assert mean == pytest.approx(0.34)
    assert cv2 == pytest.approx((0.0225 + 0.0004 / 12) / 0.34 ** 2)
    # R/c + (1 + cv²)/2: 3.0 / 0.3 + 1.2 / 2 = 10.6; never fewer than the one now.
    assert expected_free_fixations(3.0, 0.3, 0.2) == pytest.approx(10.6)
    assert expected_free_fixations(0.0, 0.3, 0.2) == 1.0
    assert expected_free_fixations(-2.0, 0.3, 0.2) == 1.0
    assert expected_free_fixations(math.inf, 0.3, 0.2) == math.inf


def test_expected_free_fixations_against_a_renewal_simulation():
    """The renewal count against 20,000 simulated default cycles per length: within 0.1 of the
    mean number of fixations starting in [0, R) (the SE of each mean is below 0.01)."""
    rng = np.random.default_rng(0)
    mean, cv2 = fixation_cycle(P)
    cycles = (rng.gamma(P.fixation_shape, P.fixation_mean_s / P.fixation_shape, (20000, 40))
              + rng.uniform(P.saccade_min_s, P.saccade_max_s, (20000, 40)))
    starts = np.cumsum(cycles, axis=1) - cycles  # the first starts now
    for R in (0.2, 0.34, 1.0, 3.0, 10.0):
        simulated = np.mean(np.sum(starts < R, axis=1))
        assert expected_free_fixations(R, mean, cv2) == pytest.approx(simulated, abs=0.1), R


def test_goal_probability_now_by_hand():
    dt = 1 / 30
    # 10 fixations, 1.5 on the goal (free ones counted as their probability), the glance done,
    # the hand 3 s from the goal. The lead's trigger is 0.6 + 0.05 + dt/2 before the arrival, so
    # 3 − 0.6 − 0.05 − 1/60 = 2.3333 s are free: N = 2.3333 / 0.34 + (1 + cv²)/2 = 7.4602, and
    # p = (0.17778·(10 + 7.4602 + 1) − 1.5 − 1) / (7.4602 − 0.82222) = 0.11778.
    mean, cv2 = fixation_cycle(P)
    N = (3.0 - 0.6 - 0.05 - dt / 2) / 0.34 + 0.5 * (1 + cv2)
    assert N == pytest.approx(7.4602, abs=1e-4)
    s = 0.16 / 0.9
    assert goal_probability_now(P, 10, 1.5, None, 3.0, dt) == pytest.approx(
        (s * (10 + N + 1) - 2.5) / (N - (1 - s)))
    assert goal_probability_now(P, 10, 1.5, None, 3.0, dt) == pytest.approx(0.11778, abs=1e-5)
    # The glance still to come takes its 0.55 s from the free time and is a forced fixation.
    N2 = (3.0 - 0.6 - 0.05 - dt / 2 - 0.55) / 0.34 + 0.5 * (1 + cv2)
    assert goal_probability_now(P, 10, 1.5, 5.0, 3.0, dt) == pytest.approx(
        free_goal_probability(s, 10, 1.5, N2, 2))
    # The arrival unknown: the free time is up to the glance (here 0.5 s), else none.
    assert goal_probability_now(P, 4, 1.0, 0.5, math.inf, dt) == pytest.approx(
        free_goal_probability(s, 4, 1.0, 0.5 / 0.34 + 0.5 * (1 + cv2), 2))
    assert goal_probability_now(P, 12, 1.0, None, math.inf, dt) == pytest.approx(
        free_goal_probability(s, 12, 1.0, 1.0, 1))
    # Arrived: nothing forced to come.
    assert goal_probability_now(P, 12, 1.0, None, 0.0, dt) == pytest.approx(
        free_goal_probability(s, 12, 1.0, 1.0, 0))


def test_free_goal_probability_invariants():
    """Over 5,000 random situations: p in [0, 1); where a p in [0, 1] reaches the target the
    expected share at the end is the target, else p is the end of [0, 1] nearer to it."""
    rng = np.random.default_rng(1)
    for _ in range(5000):
        s = rng.uniform(0.01, 0.9)
        n = int(rng.integers(0, 60))
        g = rng.uniform(0, n)
        N = 1.0 + rng.exponential(5.0)
        F = int(rng.integers(0, 3))
        p = free_goal_probability(s, n, g, N, F)
        assert 0.0 <= p < 1.0
        lo, hi = sorted((_share_at_end(s, n, g, N, F, 0.0), _share_at_end(s, n, g, N, F, 1.0)))
        if lo <= s <= hi:
            assert _share_at_end(s, n, g, N, F, p) == pytest.approx(s, abs=1e-9)
        else:
            assert p in (0.0, MAX_FREE_GOAL_PROBABILITY)
            end = _share_at_end(s, n, g, N, F, round(p))
            assert abs(end - s) <= min(abs(lo - s), abs(hi - s)) + 1e-12


def test_invalid_params_are_rejected():
    with pytest.raises(ValueError, match="sum to 1"):
        GazeUserParams(goal_fixation_share=0.5)
    with pytest.raises(ValueError, match="overlap"):
        GazeUserParams(blink_rate_per_min=400.0)


def test_look_at_uses_the_camera_convention():
    X = look_at([0.0, 0.0, 0.0], [1.0, 0.0, 0.0])
    R = X[:3, :3]
    np.testing.assert_allclose(R[:, 2], [1, 0, 0], atol=1e-12)   # +z forward
    np.testing.assert_allclose(R[:, 0], [0, -1, 0], atol=1e-12)  # +x right (looking along +x)
    np.testing.assert_allclose(R[:, 1], [0, 0, -1], atol=1e-12)  # +y down
    assert np.linalg.det(R) == pytest.approx(1.0)
    X = base_head_pose()
    np.testing.assert_allclose(X[:3, 3], [-0.15, 0.30, 0.50])
    forward = np.array([0.55, 0.0, 0.0]) - X[:3, 3]
    np.testing.assert_allclose(X[:3, 2], forward / np.linalg.norm(forward), atol=1e-12)
    assert X[2, 1] < 0  # image down is world down-ish
    with pytest.raises(ValueError):
        look_at([0, 0, 0], [0, 0, 1])


def test_state_vector_round_trip():
    state = initial_gaze_state(3, P, 3, 1)
    for k in range(40):
        state = step_gaze(state, 3, P, k * DT, DT, GazeContext(1, 0.8))
    vector = state.to_vector()
    assert vector.shape == (STATE_SIZE,)
    assert GazeState.from_vector(vector) == state


def test_single_object_scene_has_no_other_object_fixations():
    kinds = set()
    for seed in range(5):
        state = initial_gaze_state(seed, P, 1, 0)
        for k in range(300):
            state = step_gaze(state, seed, P, k * DT, DT, GazeContext(0, 1.0))
            kinds.add(state.kind)
    assert GazeLabel.OTHER_OBJECT not in kinds and GazeLabel.GOAL in kinds


def test_time_to_arrival_at_the_nearest_grasp_target_by_hand():
    # Two targets; the hand 0.11 m and 0.2 rad from the first, 0.05 m and 0.5 rad from the
    # second; tolerances 0.01 m and 0.05 rad; speeds 0.2 m/s and 0.3 rad/s.
    d, theta = np.array([0.11, 0.05]), np.array([0.2, 0.5])
    # First: 0.10 / 0.2 = 0.5 s to translate, then 0.15 / 0.3 = 0.5 s to turn, 1.0 s; second:
    # 0.04 / 0.2 = 0.2 s + 0.45 / 0.3 = 1.5 s, 1.7 s.
    assert time_to_arrival(d, theta, 0.2, 0.3, 0.01, 0.05) == (pytest.approx(1.0), False)
    # The second already within the angle: its translation alone, 0.2 s.
    assert time_to_arrival(d, [0.2, 0.04], 0.2, 0.3, 0.01, 0.05)[0] == pytest.approx(0.2)
    # Within the distance but not the angle is not arrived (0.05 / 0.3 s to go); within both is.
    assert time_to_arrival([0.005], [0.1], 0.2, 0.3, 0.01, 0.05) == (pytest.approx(1 / 6),
                                                                     False)
    assert time_to_arrival([0.005, 0.3], [0.03, 0.0], 0.2, 0.3, 0.01, 0.05) == (0.0, True)
    # A speed not known yet (0: the hand has not turned) makes that part inf, unless it is
    # within its tolerance; the default angle (π) ignores orientation.
    assert time_to_arrival(d, theta, 0.2, 0.0, 0.01, 0.05)[0] == math.inf
    assert time_to_arrival(d, [0.01, 0.5], 0.2, 0.0, 0.01, 0.05)[0] == pytest.approx(0.5)
    info = GazeContext.from_targets(2, [0.12], [3.0], 0.2, 0.0)
    assert (info.goal, info.time_to_arrival, info.arrived) == (2, pytest.approx(0.6), False)


def test_hand_speeds_by_hand():
    R_before = np.eye(3)
    c, s = math.cos(0.03), math.sin(0.03)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])  # 0.03 rad about z
    v, w = hand_speeds([0.0, 0.0, 0.0], R_before, [0.003, 0.004, 0.0], R, 0.1)
    assert v == pytest.approx(0.05) and w == pytest.approx(0.3)
    assert hand_speeds([1.0, 2.0, 3.0], R, [1.0, 2.0, 3.0], R, 0.1) == (0.0, pytest.approx(0.0))


# --------------------------------------------------------------------------------------------
# Fixations
# --------------------------------------------------------------------------------------------

def _pooled_share(counts: np.ndarray, kind: int) -> tuple[float, float]:
    """The share of ``kind`` among the fixations counted per trial (trials × kinds), pooled
    over trials, and its standard error: that of a ratio of per-trial sums (delta method, trials
    independent), which includes the clustering from no-goal trials."""
    totals = counts.sum(axis=1)
    share = counts[:, kind].sum() / totals.sum()
    residual = counts[:, kind] - share * totals
    return float(share), math.sqrt(np.sum(residual ** 2)) / totals.sum()


def test_share_of_fixations_on_each_target(fixation_run):
    """Counted over fixations as the trial's counter counts them (label runs, blinks bridged),
    pooled over trials: the goal's over all of them (the user's choice before its first input
    included), each other target's among the fixations off the goal after the choice, where
    they are drawn in the ratio of their shares.

    The goal's SE is ≈ 0.004 (the binomial SE of n ≈ 11,300 independent fixations would be
    ≈ 0.0034). The extra 0.005 allows for the approximations of :func:`free_goal_probability`
    (renewal count, the forced fixations' floor in trials with few fixations) and for the
    consecutive fixations on one kind of target that the counter runs together (the other
    targets' shares are of the fixations drawn, ~1–2% more than the counter sees).
    """
    counts = np.zeros((NUM_TRIALS, 5))
    after_choice = np.zeros((NUM_TRIALS, 5))
    for i, (rec, _, _) in enumerate(fixation_run):
        np.add.at(counts[i], label_runs(rec["label"]), 1)
        chosen = rec["t"] >= rec["t_in"] - P.initial_glance_s
        np.add.at(after_choice[i], label_runs(rec["label"][chosen]), 1)
    share, se = _pooled_share(counts, GazeLabel.GOAL)
    print(f"GOAL: {share:.4f} (param {P.goal_fixation_share}, SE {se:.4f})")
    assert abs(share - P.goal_fixation_share) < 3.5 * se + 0.005
    after_choice[:, GazeLabel.GOAL] = 0.0
    for kind in TARGETS[1:]:
        expected = P.shares()[kind] / (1.0 - P.goal_fixation_share)
        share, se = _pooled_share(after_choice, kind)
        print(f"{kind.name}: {share:.4f} of the fixations off the goal after the choice "
              f"(param {expected:.4f}, SE {se:.4f})")
        assert abs(share - expected) < 3.5 * se + 0.005, kind.name
    # Every fixation index in a trial was seen (none shorter than a step went unrecorded).
    assert all(len(f) == max(f) + 1 for _, f, _ in fixation_run)


def test_the_eyes_count_fixations_as_the_trials_counter_does(fixation_run):
    """The state's own count (what a free fixation's goal probability is set from) is the
    counter's, frame by frame; and the counter bridges blinks."""
    for rec, _, _ in fixation_run[:50]:
        seen = np.array([label_runs(rec["label"][:i + 1]).size for i in range(rec["t"].size)])
        np.testing.assert_array_equal(rec["seen"], seen)
        assert fixation_goal_share(rec["label"], int(GazeLabel.GOAL),
                                   tuple(int(t) for t in TARGETS),
                                   (int(GazeLabel.BLINK),)) == pytest.approx(
            np.mean(label_runs(rec["label"]) == GazeLabel.GOAL))


@pytest.mark.parametrize("run", ["short_run", "long_run"])
def test_goal_share_holds_at_any_trial_length(run, request):
    """The goal share of normal trials of 5 s and 15 s (300 trials each, the no-goal ones left
    out: theirs is 0 by construction, and the no-goal rate is tested below) is the target
    0.16 / 0.9 = 0.178 at both lengths (with the goal probability fixed for a 10 s trial, as it
    was before, these trials gave 0.232 ± 0.005 and 0.163 ± 0.003).

    Mean over trials of each trial's share (as drake-sa calibrate reports it); SE from the
    trials' spread (≈ 0.003). The extra 0.006 is the model's approximation: a trial whose
    forced glance and lead alone exceed the target cannot come down to it (5 s: 0.1822 ± 0.0018
    over 714 normal trials).
    """
    shares = np.array([np.mean(label_runs(rec["label"]) == GazeLabel.GOAL)
                       for rec, _, state in request.getfixturevalue(run)
                       if not state.no_goal_trial])
    target = normal_trial_goal_share(P)
    se = shares.std(ddof=1) / math.sqrt(shares.size)
    print(f"{run}: goal share {shares.mean():.4f} over {shares.size} normal trials (target "
          f"{target:.4f}, SE {se:.4f})")
    assert abs(shares.mean() - target) < 3.5 * se + 0.006


def test_trials_without_a_goal_fixation(fixation_run, initial_states):
    """A normal trial always glances at the goal, so the chance of a normal trial with no goal
    fixation is 0 and the expected share of such trials is exactly the no-goal rate."""
    no_goal = np.array([not any(kind == GazeLabel.GOAL for kind, *_ in f.values())
                        for _, f, _ in fixation_run])
    flags = np.array([s.no_goal_trial for _, _, s in fixation_run])
    np.testing.assert_array_equal(no_goal, flags)
    se = math.sqrt(P.no_goal_fixation_trial_rate * (1 - P.no_goal_fixation_trial_rate)
                   / NUM_TRIALS)
    print(f"no-goal trials: {no_goal.mean():.3f} (param 0.10, SE {se:.3f})")
    assert abs(no_goal.mean() - P.no_goal_fixation_trial_rate) < 3.5 * se
    # The flag alone over many more trials (it is one draw of the trial stream).
    many = np.mean([s.no_goal_trial for s in initial_states])
    assert abs(many - 0.10) < 3.5 * math.sqrt(0.09 / NUM_DRAWS)


def test_fixation_duration_distribution():
    """Free fixations not cut short by a trigger (glance and lead off), 20 trials of 60 s."""
    params = dataclasses.replace(P, initial_glance_s=0.0, grasp_lead_s=0.0)
    durations, saccades = [], []
    for seed in range(20):
        _, fixations, _ = run_trial(seed, params, duration=60.0, samples=False, hand=False)
        for k in sorted(fixations)[1:-1]:  # the first has no saccade, the last may run on
            _, _, forced, s0, s1, end = fixations[k]
            assert forced == Forced.FREE
            assert fixations[k + 1][3] == end  # the next saccade starts when this fixation ends
            durations.append(end - s1)
            saccades.append(s1 - s0)
    durations = np.array(durations)
    sd_expected = P.fixation_mean_s / math.sqrt(P.fixation_shape)
    se = sd_expected / math.sqrt(len(durations))
    print(f"fixations: n {len(durations)}, mean {durations.mean():.4f} s (param 0.30, SE "
          f"{se:.4f}), sd {durations.std():.4f} (expected {sd_expected:.3f})")
    assert abs(durations.mean() - P.fixation_mean_s) < 3.5 * se
    # SE of a standard deviation: sd·√((kurtosis − 1)/(4n)), kurtosis 3 + 6/shape for a gamma.
    rel_se = math.sqrt((2.0 + 6.0 / P.fixation_shape) / (4 * len(durations)))
    assert durations.std() == pytest.approx(sd_expected, rel=3.5 * rel_se)
    assert 0.2 < np.median(durations) < 0.4
    assert min(saccades) >= P.saccade_min_s - 1e-12
    assert max(saccades) <= P.saccade_max_s + 1e-12


# --------------------------------------------------------------------------------------------
# Eye-hand coordination
# --------------------------------------------------------------------------------------------

def test_eyes_lead_the_hand_to_the_goal(fixation_run):
    """Over [T − 0.6 s, T) the eyes are on the goal (landed, not in a saccade) in normal trials."""
    on_goal, no_goal_trials = [], []
    for rec, _, state in fixation_run:
        window = rec["t"] >= T_ARRIVE - P.grasp_lead_s - 1e-9
        fixated = (rec["kind"][window] == GazeLabel.GOAL) & (
            rec["label"][window] != GazeLabel.SACCADE)
        (no_goal_trials if state.no_goal_trial else on_goal).append(fixated.mean())
        if not state.no_goal_trial:
            assert np.all(rec["forced"][window] == Forced.LEAD)
    print(f"lead: on goal {np.mean(on_goal):.4f} of the last 0.6 s samples; no-goal trials "
          f"{np.mean(no_goal_trials):.4f}")
    assert np.mean(on_goal) == 1.0
    assert np.mean(no_goal_trials) == 0.0


def test_initial_glance_precedes_the_first_input(fixation_run):
    for rec, fixations, state in fixation_run:
        glances = [f for f in fixations.values() if f[2] == Forced.GLANCE]
        if state.no_goal_trial:
            assert not glances
            continue
        assert len(glances) == 1
        kind, _, _, _, landed, left = glances[0]
        t_in = rec["t_in"]
        assert kind == GazeLabel.GOAL
        assert landed <= t_in - P.initial_glance_s + 1e-9
        # It ends within two steps and 20 ms before the input (later only if it extended a
        # fixation already on the goal).
        assert left >= t_in - 2 * DT - (P.saccade_max_s - P.saccade_min_s) - 1e-9
        assert left - landed >= P.initial_glance_s - 1e-9
        # The last frame before the input sees the eyes on the goal.
        last = np.flatnonzero(rec["t"] < t_in - DT - P.saccade_max_s)[-1]
        assert rec["kind"][last] == GazeLabel.GOAL


def test_choice_fixation_probabilities_by_hand():
    # c = 0.8 on 3 objects: the goal 0.8/3, the two others 1.6/3; the rest 0.2 over the
    # gripper, the table and the arm as 0.55 : 0.07 : 0.10 (of 0.72).
    rest = 0.2 * np.array([0.0, 0.55, 0.0, 0.07, 0.10]) / 0.72
    np.testing.assert_allclose(choice_fixation_probabilities(P, 3, False),
                               rest + np.array([0.8 / 3, 0.0, 1.6 / 3, 0.0, 0.0]))
    # A no-goal trial looks only at the others; with no other object, at the rest.
    np.testing.assert_allclose(choice_fixation_probabilities(P, 3, True),
                               rest + np.array([0.0, 0.0, 0.8, 0.0, 0.0]))
    np.testing.assert_allclose(choice_fixation_probabilities(P, 1, True), rest / 0.2)
    np.testing.assert_allclose(choice_fixation_probabilities(P, 1, False),
                               rest + np.array([0.8, 0.0, 0.0, 0.0, 0.0]))
    # A fixation is the choice's while the glance (0.5 s before the input) lands after it.
    assert choosing(P, 1.0, 0.0) and choosing(P, 1.0, 0.449)
    assert not choosing(P, 1.0, 0.451) and not choosing(P, None, 0.0)


def test_while_choosing_the_eyes_look_the_objects_over_evenly(fixation_run):
    """The free fixations that start while the user chooses (its first input at 0.6–1.5 s, so
    up to 1 s of choice) land on the objects with the choice's share, evenly among the three,
    the goal one of them; pooled over the trials, each within 3.5 binomial SEs."""
    kinds = []
    for rec, fixations, _ in fixation_run:
        # Each fixation as first seen: one on the goal may become the glance later.
        _, first = np.unique(rec["index"], return_index=True)
        kinds += [rec["kind"][i] for i in first
                  if rec["forced"][i] == Forced.FREE
                  and choosing(P, rec["t_in"], fixations[rec["index"][i]][3])]
    kinds = np.array(kinds)
    on_objects = np.isin(kinds, [GazeLabel.GOAL, GazeLabel.OTHER_OBJECT])
    n = len(kinds)
    assert n > 500
    assert abs(on_objects.mean() - P.choice_object_share) < 3.5 * math.sqrt(0.16 / n)
    goal_share = np.mean(kinds[on_objects] == GazeLabel.GOAL)
    m = on_objects.sum()
    # No-goal trials (a tenth) put all of theirs on the others: 0.9/3 of the objects' looks.
    expected = (1.0 - P.no_goal_fixation_trial_rate) / 3.0
    assert abs(goal_share - expected) < 3.5 * math.sqrt(expected * (1 - expected) / m)


def test_glance_at_once_when_the_input_time_is_unknown():
    state = initial_gaze_state(5, P, 3, 2)
    state = step_gaze(state, 5, P, 0.0, DT, GazeContext(2, first_input_time=None))
    assert state.no_goal_trial or (state.kind == GazeLabel.GOAL and state.forced == Forced.GLANCE
                                   and state.fixation_end >= DT + P.initial_glance_s)


def test_change_of_goal_ends_the_forced_fixation_and_glances_at_the_new_goal():
    seed = next(s for s in range(50) if not initial_gaze_state(s, P, 3, 0).no_goal_trial)
    state = initial_gaze_state(seed, P, 3, 0)
    for k in range(60):  # the lead holds goal 0
        state = step_gaze(state, seed, P, k * DT, DT, GazeContext(0, 0.0, time_to_arrival=0.5))
    assert state.forced == Forced.LEAD and state.index == 0
    state = step_gaze(state, seed, P, 60 * DT, DT, GazeContext(1, 0.0))
    assert state.goal == 1 and state.kind == GazeLabel.GOAL and state.index == 1
    assert state.forced == Forced.GLANCE and state.prev_kind == GazeLabel.OTHER_OBJECT


def test_lead_is_released_on_arrival():
    seed = next(s for s in range(50) if not initial_gaze_state(s, P, 3, 0).no_goal_trial)
    state = initial_gaze_state(seed, P, 3, 0)
    for k in range(30):
        state = step_gaze(state, seed, P, k * DT, DT, GazeContext(0, 0.0, time_to_arrival=0.4))
    assert state.forced == Forced.LEAD
    state = step_gaze(state, seed, P, 30 * DT, DT, GazeContext(0, 0.0, 0.0, arrived=True))
    assert state.forced == Forced.FREE and state.saccade_start == pytest.approx(31 * DT)


# --------------------------------------------------------------------------------------------
# Tracker
# --------------------------------------------------------------------------------------------

def test_blink_rate_and_duty(fixation_run):
    """Fraction of frames in a blink ≈ rate · mean duration (the gaps are built so that blinks
    start at exactly the rate). ~670 blinks: the count's Poisson SE is 3.9%; the duration's CV
    (0.29) adds 1.1%, so the SE of the fraction is ≈ 4.0%."""
    label = np.concatenate([rec["label"] for rec, _, _ in fixation_run])
    blink = label == GazeLabel.BLINK
    expected = P.blink_rate_per_min / 60.0 * P.blink_mean_s()
    starts = sum(int(np.sum(np.diff((r["label"] == GazeLabel.BLINK).astype(int)) == 1))
                 for r, _, _ in fixation_run)
    per_min = starts / (NUM_TRIALS * T_ARRIVE) * 60.0
    print(f"blinking frames: {blink.mean():.4f} (rate·duration {expected:.4f}); {starts} blinks "
          f"= {per_min:.2f}/min (param {P.blink_rate_per_min})")
    assert blink.mean() == pytest.approx(expected, rel=3.5 * 0.040)
    n_expected = P.blink_rate_per_min / 60.0 * NUM_TRIALS * T_ARRIVE
    assert abs(starts - n_expected) < 3.5 * math.sqrt(n_expected)


def test_confidence(sample_run):
    conf = np.concatenate([rec["conf"] for rec, _, _ in sample_run])
    label = np.concatenate([rec["label"] for rec, _, _ in sample_run])
    blink = conf == 0.0
    np.testing.assert_array_equal(blink, label == GazeLabel.BLINK)  # zero exactly in blinks
    low = conf[~blink] < P.low_confidence_threshold
    se = math.sqrt(P.low_confidence_share * (1 - P.low_confidence_share) / low.size)
    print(f"low-confidence non-blink samples: {low.mean():.4f} (param "
          f"{P.low_confidence_share}, SE {se:.4f}); all samples below 0.6: "
          f"{np.mean(conf < 0.6):.4f}")
    assert abs(low.mean() - P.low_confidence_share) < 3.5 * se
    assert conf[~blink][~low].min() >= P.good_confidence_min


def test_tracker_noise_and_offset(sample_run, initial_states):
    """The white error is measured against the true direction turned by the trial's offset."""
    good = np.radians(np.concatenate([rec["noise_err"][rec["conf"] >= P.low_confidence_threshold]
                                      for rec, _, _ in sample_run]))
    rms = math.degrees(math.sqrt(np.mean(good ** 2)))
    # n ≈ 16,000: the squared angle is exponential (2 axes), relative SE of the RMS 1/(2√n).
    se = 1.0 / (2.0 * math.sqrt(good.size))
    print(f"white tracker error: RMS {rms:.4f}° (param {P.tracker_noise_deg}), mean "
          f"{math.degrees(good.mean()):.4f}° (Rayleigh: "
          f"{P.tracker_noise_deg * math.sqrt(math.pi) / 2:.4f}°)")
    assert rms == pytest.approx(P.tracker_noise_deg, rel=3.5 * se)
    # The per-trial offset, over 4,000 trials' draws: relative SE of the RMS 1/(2√4000).
    bias = [math.hypot(s.bias_x, s.bias_y) for s in initial_states]
    bias_rms = math.degrees(math.sqrt(np.mean(np.square(bias))))
    print(f"per-trial offset: RMS {bias_rms:.4f}° (param {P.tracker_bias_deg})")
    assert bias_rms == pytest.approx(P.tracker_bias_deg, rel=3.5 / (2 * math.sqrt(NUM_DRAWS)))
    total = np.radians(np.concatenate([rec["err"][rec["conf"] >= P.low_confidence_threshold]
                                       for rec, _, _ in sample_run]))
    total_rms = math.degrees(math.sqrt(np.mean(total ** 2)))
    print(f"total error of good samples (offset + white): RMS {total_rms:.3f}°")
    # √(noise² + offset²) = 1.17° for the defaults, up to the sampling of 60 trials' offsets.
    assert total_rms == pytest.approx(math.hypot(P.tracker_noise_deg, P.tracker_bias_deg),
                                      rel=0.15)
    bad = np.radians(np.concatenate([rec["noise_err"][rec["conf"] < P.low_confidence_threshold]
                                     for rec, _, _ in sample_run]))
    expected_bad = math.hypot(P.tracker_noise_deg, P.low_confidence_noise_deg)
    assert math.degrees(math.sqrt(np.mean(bad ** 2))) == pytest.approx(expected_bad, rel=0.1)


def test_saccades_move_the_gaze_between_the_fixation_points():
    """Mid-saccade the true direction is on the arc from the previous fixation point to the next,
    at the minimum-jerk fraction of the way."""
    seed = 11
    state = initial_gaze_state(seed, P, 3, 0)
    X_WH = base_head_pose()
    tg = targets_at(EE_START_W)
    for k in range(3000):
        state = step_gaze(state, seed, P, k * 0.005, 0.005, GazeContext(0, 0.5))
        if (state.in_saccade and state.fixation_index > 2
                and np.linalg.norm(fixation_point_W(state, tg)
                                   - fixation_point_W(state, tg, previous=True)) > 0.1):
            break
    assert state.in_saccade

    def direction(p_W):
        v = X_WH[:3, :3].T @ (p_W - X_WH[:3, 3])
        return v / np.linalg.norm(v)

    def angle(x, y):
        return math.acos(min(1.0, float(x @ y)))

    a = direction(fixation_point_W(state, tg, previous=True))
    b = direction(fixation_point_W(state, tg))
    d = true_gaze_direction_H(state, tg, X_WH)
    assert angle(a, d) + angle(d, b) == pytest.approx(angle(a, b), abs=1e-9)  # on the arc
    tau = (state.t - state.saccade_start) / (state.saccade_end - state.saccade_start)
    assert angle(a, d) / angle(a, b) == pytest.approx(tau ** 3 * (10 - 15 * tau + 6 * tau ** 2))
    np.testing.assert_allclose(true_gaze_direction_H(state._replace(in_saccade=False), tg, X_WH),
                               b, atol=1e-12)


# --------------------------------------------------------------------------------------------
# Determinism
# --------------------------------------------------------------------------------------------

def test_same_seed_same_output_and_different_seed_different():
    a, _, _ = run_trial(7, duration=3.0)
    b, _, _ = run_trial(7, duration=3.0)
    c, _, _ = run_trial(8, duration=3.0)
    for key in ("kind", "label", "conf", "err", "seen"):
        np.testing.assert_array_equal(a[key], b[key])
    assert not np.array_equal(a["conf"], c["conf"])
    # A step and a sample are pure: evaluating again gives the same result.
    state = initial_gaze_state(4, P, 3, 0)
    info = GazeContext(0, 1.0)
    assert step_gaze(state, 4, P, 0.0, DT, info) == step_gaze(state, 4, P, 0.0, DT, info)
    tg = targets_at(EE_START_W)
    s1 = gaze_sample(state, tg, base_head_pose(), sample_stream(4, 17))
    s2 = gaze_sample(state, tg, base_head_pose(), sample_stream(4, 17))
    np.testing.assert_array_equal(s1[0], s2[0])
    assert s1[1:] == s2[1:]


def test_fixation_timeline_does_not_depend_on_the_step_rate():
    """The fixations' times do not depend on the step; their targets may (a free one's goal
    probability is set from the fixations counted in the frames, which depend on the frame
    rate), and they do not differ much."""
    params = dataclasses.replace(P, initial_glance_s=0.0, grasp_lead_s=0.0)
    _, slow, _ = run_trial(21, params, dt=1 / 30, duration=20.0, samples=False, hand=False)
    _, fast, _ = run_trial(21, params, dt=1 / 240, duration=20.0, samples=False, hand=False)
    common = sorted(set(slow) & set(fast))[:-1]
    assert len(common) > 50
    for k in common:
        assert slow[k][3:] == fast[k][3:]
    assert np.mean([slow[k][0] == fast[k][0] for k in common]) > 0.9
    # With the triggers on, the fixations before the first trigger agree too.
    _, slow, _ = run_trial(22, dt=1 / 30, duration=6.0, samples=False, first_input=3.0)
    _, fast, _ = run_trial(22, dt=1 / 240, duration=6.0, samples=False, first_input=3.0)
    first_forced = min(min(k for k, f in run.items() if f[2] != Forced.FREE)
                       for run in (slow, fast))
    assert first_forced > 3
    for k in range(first_forced - 1):
        assert slow[k][3:] == fast[k][3:]


# --------------------------------------------------------------------------------------------
# Head
# --------------------------------------------------------------------------------------------

def test_head_motion_is_small_and_bounded():
    times = np.arange(0.0, 120.0, 0.1)
    motion = np.array([np.concatenate(head_motion(t, P, seed=3)) for t in times])
    rot_deg = np.degrees(np.abs(motion[:, :3]))
    trans = np.abs(motion[:, 3:])
    print(f"head: max |rotation component| {rot_deg.max():.3f}° (bound "
          f"{P.head_rotation_amplitude_deg}), max |translation component| {trans.max():.4f} m "
          f"(bound {P.head_translation_amplitude_m})")
    assert rot_deg.max() <= P.head_rotation_amplitude_deg + 1e-12
    assert trans.max() <= P.head_translation_amplitude_m + 1e-12
    assert rot_deg.max() > 0.3 * P.head_rotation_amplitude_deg
    assert trans.max() > 0.3 * P.head_translation_amplitude_m
    # Slow: the head turns by well under its amplitude in one 30 Hz frame.
    step = np.degrees(np.abs(np.diff(motion[:, :3], axis=0))).max() / 3.0
    assert step < 0.05
    X0, X1 = head_pose(5.0, P, seed=3), head_pose(5.0, P, seed=3)
    np.testing.assert_array_equal(X0, X1)
    assert not np.allclose(head_pose(5.0, P, seed=4), X0)
    np.testing.assert_allclose(X0[:3, :3].T @ X0[:3, :3], np.eye(3), atol=1e-12)
    assert np.linalg.norm(X0[:3, 3] - base_head_pose()[:3, 3]) <= math.sqrt(3) * 0.01 + 1e-12
    base = look_at([0.0, 0.5, 0.6], [0.5, 0.0, 0.0])
    np.testing.assert_allclose(head_pose(5.0, P, base, seed=3),
                               base @ np.linalg.inv(base_head_pose()) @ X0, atol=1e-12)


def test_params_with_rescales_the_shares_that_are_not_set():
    from drake_sa.humans.eye_params import SHARE_FIELDS, params_with

    p = params_with({"goal_fixation_share": 0.5})
    assert p.goal_fixation_share == 0.5
    assert sum(getattr(p, f) for f in SHARE_FIELDS) == pytest.approx(1.0)
    # The others keep their proportions: 0.55 : 0.12 of the default, scaled by 0.5 / 0.84.
    assert p.end_effector_share == pytest.approx(0.55 * 0.5 / 0.84)
    assert p.other_objects_share / p.end_effector_share == pytest.approx(0.12 / 0.55)
    assert params_with({"tracker_noise_deg": 2.0}).goal_fixation_share == 0.16
