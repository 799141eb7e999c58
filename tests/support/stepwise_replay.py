"""Replay's scores computed the slow way, one episode and one sample at a time, as the reference
the vectorised engine (:mod:`drake_sa.evaluation.replay`) is tested against.

Each sample goes through the live system's own per-frame likelihood
(:func:`drake_sa.gaze.likelihood.gaze_log_likelihood`) and filter step
(:func:`drake_sa.gaze.filters.run_filter`); each event and lead is looked up and scored by hand.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from drake_sa.autonomy.belief import normalize_log
from drake_sa.common.confidence import DEFAULT_MIN_CONFIDENCE
from drake_sa.evaluation.replay import DEFAULT_LEADS
from drake_sa.gaze.filters import HmmGoalFilter, KalmanGoalFilter, LastFrameFilter, run_filter
from drake_sa.gaze.likelihood import gaze_log_likelihood
from drake_sa.trackers.episodes import Episode

GoalFilter = KalmanGoalFilter | HmmGoalFilter | LastFrameFilter



@dataclasses.dataclass(frozen=True)
class EventScores:
    """Per event (E,) and lead (L,): credit of the argmax, log p of the goal, 1/candidates and
    the baseline's credit; arrays (E, L) except chance (E,)."""

    correct: np.ndarray
    log_p_true: np.ndarray
    chance: np.ndarray
    baseline: np.ndarray


def make_filter(kind: str, **params: float) -> GoalFilter:
    """A filter by replay's model name with its parameters (None values keep the defaults)."""
    params = {k: v for k, v in params.items() if v is not None}
    if kind == "kalman":
        return KalmanGoalFilter(**params)
    if kind == "hmm":
        return HmmGoalFilter(**params)
    if kind == "none":
        return LastFrameFilter()
    raise ValueError(f"unknown filter {kind!r}; expected kalman, hmm or none")


def smoothed_distributions(episode: Episode, sigma: float, goal_filter: GoalFilter,
                           min_confidence: float = DEFAULT_MIN_CONFIDENCE) -> np.ndarray:
    """The filter's distribution (N, G) over all objects after each gaze sample."""
    num = episode.gaze_t.size
    if num == 0:
        return np.empty((0, len(episode.objects)))
    positions = episode.positions_at(episode.gaze_t)
    observations = [gaze_log_likelihood(episode.gaze_xy[k], positions[k], sigma, None,
                                        float(episode.gaze_confidence[k]),
                                        min_confidence=min_confidence) for k in range(num)]
    dts = np.diff(episode.gaze_t, prepend=episode.gaze_t[0])
    if num > 1:
        dts[0] = float(np.median(np.diff(episode.gaze_t)))  # the first frame counts as one frame
    return run_filter(goal_filter, len(episode.objects), observations, dts)


def _argmax_credit(p: np.ndarray, true: int) -> float:
    """1/k if the goal is among the k (near-)equal maxima of p, else 0."""
    best = np.isclose(p, np.max(p), rtol=1e-9, atol=1e-12)
    return 1.0 / int(best.sum()) if best[true] else 0.0


def score_episode(episode: Episode, sigma: float, goal_filter: GoalFilter,
                  leads: Sequence[float] = DEFAULT_LEADS,
                  min_confidence: float = DEFAULT_MIN_CONFIDENCE) -> EventScores:
    """Scores every event of an episode at every lead time (see the module docstring)."""
    dists = smoothed_distributions(episode, sigma, goal_filter, min_confidence)
    confident = np.flatnonzero((episode.gaze_confidence >= min_confidence)
                               & np.all(np.isfinite(episode.gaze_xy), axis=1))
    shape = (episode.num_events, len(leads))
    correct, log_p, base = np.zeros(shape), np.zeros(shape), np.zeros(shape)
    chance = np.zeros(episode.num_events)
    for e in range(episode.num_events):
        cands = episode.candidates(e)
        true = int(np.flatnonzero(cands == episode.event_object[e])[0])
        chance[e] = 1.0 / cands.size
        for j, lead in enumerate(leads):
            t_q = episode.event_t[e] - lead
            k = int(np.searchsorted(episode.gaze_t, t_q, side="right")) - 1
            p = (dists[k, cands] if k >= 0 else np.ones(cands.size))
            with np.errstate(divide="ignore"):
                log_p_c = normalize_log(np.log(np.maximum(p, 0.0)))
            correct[e, j] = _argmax_credit(log_p_c, true)
            log_p[e, j] = log_p_c[true]
            base[e, j] = _baseline_credit(episode, confident, t_q, cands, true)
    return EventScores(correct, log_p, chance, base)


def _baseline_credit(episode: Episode, confident: np.ndarray, t_q: float, cands: np.ndarray,
                     true: int) -> float:
    """Credit of "the candidate nearest the last confident gaze sample before t_q"."""
    k = int(np.searchsorted(episode.gaze_t[confident], t_q, side="right")) - 1
    positions = episode.positions_at(t_q)[0, cands]
    known = np.all(np.isfinite(positions), axis=1)
    if k < 0 or not np.any(known):
        return 1.0 / cands.size
    d = np.hypot(*(positions - episode.gaze_xy[confident[k]]).T)
    d[~known] = np.inf
    return _argmax_credit(-d, true)


def _lead_key(lead: float) -> str:
    return f"{lead:g}"


def summarize(scores: Sequence[EventScores], leads: Sequence[float]) -> dict:
    """The JSON report: events, leads_s, accuracy, mean_log_p_true, chance, baselines (per lead)."""
    correct = np.concatenate([s.correct for s in scores]).reshape(-1, len(leads))
    log_p = np.concatenate([s.log_p_true for s in scores]).reshape(-1, len(leads))
    base = np.concatenate([s.baseline for s in scores]).reshape(-1, len(leads))
    chance = np.concatenate([s.chance for s in scores])
    n = int(chance.size)

    def per_lead(values: np.ndarray) -> dict[str, float | None]:
        return {_lead_key(L): (float(values[:, j].mean()) if n else None)
                for j, L in enumerate(leads)}

    chance_value = float(chance.mean()) if n else None
    return {"events": n, "leads_s": [float(L) for L in leads], "accuracy": per_lead(correct),
            "mean_log_p_true": per_lead(log_p),
            "chance": {_lead_key(L): chance_value for L in leads},
            "baselines": {"last_gaze_nearest": per_lead(base)}}
