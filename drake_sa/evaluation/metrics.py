"""Trial metrics (defined in docs/model.md), computed from logged arrays (pure numpy)."""

from __future__ import annotations

import numpy as np

from drake_sa.autonomy.huber import target_distances


def at_goal(p: np.ndarray, R: np.ndarray, p_WT: np.ndarray, R_WT: np.ndarray,
            max_distance: float, max_angle: float) -> bool:
    """True when the pose is within both tolerances of one and the same target."""
    p_WT = np.asarray(p_WT, dtype=float).reshape(-1, 3)
    # A cheap pre-check with a margin (the exact test below decides): the usual case, checked
    # at every plant step, is a hand far from every target, and needs no rotations.
    near = np.sum((p_WT - np.asarray(p, dtype=float)) ** 2, axis=1) <= 1.01 * max_distance ** 2
    if not np.any(near):
        return False
    d, theta = target_distances(p, R, p_WT[near], np.asarray(R_WT, dtype=float)
                                .reshape(-1, 3, 3)[near])
    return bool(np.any((d <= max_distance) & (theta <= max_angle)))


def first_input_time(times: np.ndarray, user_twists: np.ndarray) -> float | None:
    """Time of the first sample with a non-zero user command, or None if there is none."""
    active = np.any(user_twists != 0.0, axis=1)
    return float(times[np.argmax(active)]) if np.any(active) else None


def completion_time(times: np.ndarray, user_twists: np.ndarray,
                    success_time: float | None) -> float | None:
    """Time from the first non-zero user input to success (None when the trial failed)."""
    start = first_input_time(times, user_twists)
    if success_time is None or start is None:
        return None
    return success_time - start


def active_fraction(user_twists: np.ndarray) -> float:
    """Share of the control ticks with a non-zero joystick input (Aronson & Admoni 2022)."""
    return float(np.mean(np.any(user_twists != 0.0, axis=1))) if len(user_twists) else 0.0


def input_integral(deflections: np.ndarray, period: float) -> float:
    """∫‖j‖ dt of the joystick deflection over the trial [s at full deflection]."""
    return float(np.sum(np.linalg.norm(deflections, axis=1)) * period)


def leads(beliefs: np.ndarray, goal: int) -> np.ndarray:
    """Per sample, whether ``goal`` has strictly the largest belief (a tie is no prediction)."""
    others = np.delete(beliefs, goal, axis=1)
    return beliefs[:, goal] > np.max(others, axis=1, initial=-np.inf)


def stabilization_time(times: np.ndarray, beliefs: np.ndarray, goal: int) -> float | None:
    """Earliest time after which ``goal`` leads the belief to the end; None if it never does."""
    lead = leads(beliefs, goal)
    if len(lead) == 0 or not lead[-1]:
        return None
    lost = np.flatnonzero(~lead)
    return float(times[0] if len(lost) == 0 else times[lost[-1] + 1])


def accuracy_at(times: np.ndarray, beliefs: np.ndarray, goal: int,
                fractions: tuple[float, ...] = (0.25, 0.5, 0.75)) -> dict[str, bool]:
    """Whether ``goal`` leads the belief at each fraction of the trial's duration."""
    lead = leads(beliefs, goal)
    end = times[-1]
    index = np.searchsorted(times, [f * end for f in fractions], side="right") - 1
    return {f"{f:g}": bool(lead[max(i, 0)]) for f, i in zip(fractions, index)}


def fixation_goal_share(labels: np.ndarray, goal_label: int, target_labels: tuple[int, ...],
                        bridged_labels: tuple[int, ...] = ()) -> float | None:
    """Share of fixations on the goal: runs of one fixation-target label, as HARMONIC counts.

    ``labels`` is the per-sample gaze label. Samples whose label is in ``bridged_labels`` (the
    simulated eyes' blinks) are dropped first, so a fixation runs on across them, as a fixation
    detector that drops low-confidence samples sees it (drake_sa.humans.eyes, "How fixations are
    counted"); the other samples whose label is not a fixation target (saccades) separate
    fixations. None when there was no fixation at all.
    """
    labels = np.asarray(labels).astype(int)
    labels = labels[~np.isin(labels, bridged_labels)]
    is_target = np.isin(labels, target_labels)
    starts = is_target & np.concatenate([[True], labels[1:] != labels[:-1]])
    if not np.any(starts):
        return None
    return float(np.mean(labels[starts] == goal_label))


#: The quarters of a trial the belief scores are also given for (by control tick).
QUARTERS = 4


def belief_scores(beliefs: np.ndarray, goal: int) -> dict[str, float]:
    """How well the belief that drove the arm knew the goal, averaged over the control ticks.

    A belief is used at every tick of a reach, so it is scored at every tick, not only at the
    end: ``log_p_true_mean`` is the mean of log p(true goal) [nats] (0 is certainty on the goal,
    log(1/G) the uniform prior), ``brier_mean`` the mean Brier score Σ_g (b_g − [g = goal])²
    (0 is certainty on the goal, 2 certainty on another). ``log_p_true_q1`` … ``q4`` and
    ``brier_q1`` … ``q4`` are the same over each quarter of the ticks (the ticks are uniform in
    time, so a quarter of them is a quarter of the trial). NaN for a quarter without ticks.
    """
    beliefs = np.asarray(beliefs, dtype=float)
    truth = np.zeros(beliefs.shape[1])
    truth[goal] = 1.0
    # The estimator keeps every goal above its floor, so log is finite; tiny guards a 0 from
    # elsewhere (a hand-made trace) from becoming −inf.
    log_p = np.log(np.maximum(beliefs[:, goal], np.finfo(float).tiny))
    brier = np.sum((beliefs - truth) ** 2, axis=1)

    def mean(x: np.ndarray) -> float:
        return float(np.mean(x)) if x.size else float("nan")

    scores = {"log_p_true_mean": mean(log_p), "brier_mean": mean(brier)}
    for q, (lp, br) in enumerate(zip(np.array_split(log_p, QUARTERS),
                                     np.array_split(brier, QUARTERS)), start=1):
        scores[f"log_p_true_q{q}"] = mean(lp)
        scores[f"brier_q{q}"] = mean(br)
    return scores


def early_belief_peak(times: np.ndarray, beliefs: np.ndarray, until_s: float = 0.2) -> float:
    """The largest probability any one goal had over the first ``until_s`` of the trial: how
    sure the belief got before there was much to be sure from (NaN without a tick there)."""
    early = np.asarray(times) <= until_s
    return float(np.max(beliefs[early])) if np.any(early) else float("nan")
