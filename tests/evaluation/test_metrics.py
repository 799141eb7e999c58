"""Trial metrics (docs/model.md) on hand-made traces."""

import numpy as np
import pytest

from drake_sa.evaluation.metrics import (
    accuracy_at,
    active_fraction,
    belief_scores,
    completion_time,
    early_belief_peak,
    fixation_goal_share,
    input_integral,
    stabilization_time,
)


def test_stabilization_and_accuracy_on_a_hand_made_belief():
    times = np.arange(10) * 0.5  # 0 .. 4.5 s
    # The true goal (1) leads from t = 1.0, loses it at t = 2.0, and leads again from 2.5 on.
    lead = np.array([0, 0, 1, 1, 0, 1, 1, 1, 1, 1], bool)
    beliefs = np.where(lead[:, None], [0.2, 0.7, 0.1], [0.6, 0.3, 0.1])
    assert stabilization_time(times, beliefs, 1) == 2.5
    assert stabilization_time(times, beliefs, 0) is None  # goal 0 does not lead at the end
    # A tie is no prediction: the uniform start never counts as leading.
    assert stabilization_time(times[:2], np.full((2, 3), 1 / 3), 0) is None
    # 25% of 4.5 s = 1.125 s → the sample at 1.0 (leads); 50% = 2.25 → 2.0 (does not).
    assert accuracy_at(times, beliefs, 1) == {"0.25": True, "0.5": False, "0.75": True}


def test_input_metrics():
    times = np.arange(4) * 0.025
    twists = np.array([[0] * 6, [0, 0, 0, 0.2, 0, 0], [0, 0, 0, 0, 0, 0], [0.4, 0, 0, 0, 0, 0]])
    assert active_fraction(twists) == 0.5
    assert completion_time(times, twists, 1.0) == pytest.approx(1.0 - 0.025)
    assert completion_time(times, twists, None) is None
    deflections = np.array([[0.6, 0.8, 0, 0, 0, 0], [1, 0, 0, 0, 0, 0]])  # norms 1 and 1
    assert input_integral(deflections, 0.025) == pytest.approx(0.05)


def test_fixation_goal_share_counts_fixations_not_samples():
    # Labels: 0 goal, 1 end effector, 5 saccade, 6 blink. With blinks bridged (as the trial
    # counts): [1 1 1] [0 0] [1 (6) 1] [0 (6 6) 0], 2 of 4 on the goal; a blink between two
    # labels still leaves two fixations ([1] (6) [0]).
    labels = [1, 1, 1, 5, 0, 0, 5, 1, 6, 1, 5, 0, 6, 6, 0]
    assert fixation_goal_share(labels, 0, (0, 1, 2, 3, 4), (6,)) == pytest.approx(2 / 4)
    assert fixation_goal_share([1, 6, 0], 0, (0, 1, 2, 3, 4), (6,)) == pytest.approx(1 / 2)
    # Unbridged, a blink splits a fixation: [1 1 1] [0 0] [1] [1] [0] [0], 3 of 6.
    assert fixation_goal_share(labels, 0, (0, 1, 2, 3, 4)) == pytest.approx(3 / 6)
    assert fixation_goal_share([5, 5, 6], 0, (0, 1, 2, 3, 4)) is None
    assert fixation_goal_share([6, 6], 0, (0, 1, 2, 3, 4), (6,)) is None


def test_belief_scores_by_hand():
    # Eight ticks over two goals, the true goal 0: uniform for the first quarter, then 0.8,
    # then certainty (capped as the estimator caps it), then 0.2 (a wrong turn at the end).
    p = np.array([0.5, 0.5, 0.8, 0.8, 0.99, 0.99, 0.2, 0.2])
    scores = belief_scores(np.column_stack([p, 1 - p]), goal=0)
    log_p = np.log([0.5, 0.8, 0.99, 0.2])
    brier = 2 * (1 - np.array([0.5, 0.8, 0.99, 0.2])) ** 2   # (1 − p)² + (0 − (1 − p))²
    for q in range(4):
        assert scores[f"log_p_true_q{q + 1}"] == pytest.approx(log_p[q], abs=1e-12)
        assert scores[f"brier_q{q + 1}"] == pytest.approx(brier[q], abs=1e-12)
    assert scores["log_p_true_mean"] == pytest.approx(np.mean(log_p), abs=1e-12)
    assert scores["brier_mean"] == pytest.approx(np.mean(brier), abs=1e-12)
    # The uniform prior over 4 goals scores log(1/4) and 3/4; a belief of 0 stays finite.
    uniform = belief_scores(np.full((3, 4), 0.25), goal=2)
    assert uniform["log_p_true_mean"] == pytest.approx(np.log(0.25), abs=1e-12)
    assert uniform["brier_mean"] == pytest.approx(0.75, abs=1e-12)
    assert np.isnan(uniform["log_p_true_q4"])           # 3 ticks: the last quarter has none
    assert np.isfinite(belief_scores(np.array([[1.0, 0.0]]), goal=1)["log_p_true_mean"])


def test_early_belief_peak_looks_only_at_the_first_fifth_of_a_second():
    times = np.array([0.0, 0.1, 0.2, 0.3])
    beliefs = np.array([[0.25] * 4, [0.5, 0.2, 0.2, 0.1], [0.1, 0.7, 0.1, 0.1],
                        [0.97, 0.01, 0.01, 0.01]])
    assert early_belief_peak(times, beliefs) == 0.7          # t = 0.2 s is in, 0.3 s is not
    assert early_belief_peak(times, beliefs, until_s=0.1) == 0.5
    assert np.isnan(early_belief_peak(times + 1.0, beliefs))
