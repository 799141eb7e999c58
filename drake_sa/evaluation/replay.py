"""Scoring the gaze goal predictor on recorded episodes (:mod:`drake_sa.trackers.episodes`).

For each episode the recorded gaze goes through the same per-frame likelihood as the live system
(:func:`drake_sa.gaze.likelihood.gaze_log_likelihood`, σ in the episode's units) and the same
smoothing (:mod:`drake_sa.gaze.filters`, or ``none``: the last frame with evidence). For every event
(t, goal, candidates) and lead time L, the prediction is the smoothed distribution after the last
gaze sample at or before t − L (uniform before the first), restricted to the event's candidates and
renormalised. Scores per lead: accuracy (the share of events whose argmax is the goal; a tie among
k maxima that includes the goal counts 1/k), the mean log p of the goal, chance (the mean of
1/candidates) and a baseline (the candidate nearest the last confident gaze sample before t − L,
with positions at t − L; 1/candidates when there is none).

``--fit`` maximises Σ log p_true over all events and leads of the given episodes, in log
parameters with a Nelder–Mead simplex in numpy: σ and, for ``kalman``, the time constant
τ = √(r/q) (only the ratio q/r changes the output, so r stays fixed); for ``hmm``, the hazard rate
(the likelihood weight w stays fixed, as the update depends on w/σ only).
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections.abc import Callable, Sequence

import numpy as np

from drake_sa.autonomy.belief import normalize_log
from drake_sa.trackers.episodes import Episode
from drake_sa.gaze.filters import HmmGoalFilter, KalmanGoalFilter, run_filter
from drake_sa.trackers.pupil import DEFAULT_MIN_CONFIDENCE
from drake_sa.gaze.likelihood import (DEFAULT_SIGMA_DEG,
                                      gaze_log_likelihood, sigma_pixels)

_log = logging.getLogger(__name__)

DEFAULT_LEADS = (0.0, 0.25, 0.5, 1.0, 2.0)

#: Pupil Core's default 1280×720 world camera (Pupil Labs' calibration): fx ≈ 829, fy ≈ 800.
PUPIL_WORLD_K = np.array([[829.0, 0.0, 640.0], [0.0, 800.0, 360.0], [0.0, 0.0, 1.0]])

#: Default σ per unit (ours): 2.5° of visual angle (DEFAULT_SIGMA_DEG) in each unit — in pixels of
#: Pupil's default world camera (35.6 px); as a share of its 1280 px width (0.028); and in length at
#: a ~57 cm viewing distance, where 1° ≈ 1 cm (2.5 cm).
DEFAULT_SIGMA = {
    "px": sigma_pixels(DEFAULT_SIGMA_DEG, PUPIL_WORLD_K),
    "normalized": sigma_pixels(DEFAULT_SIGMA_DEG, PUPIL_WORLD_K) / 1280.0,
    "m": 0.025,
    "cm": 2.5,
}

FILTERS = ("kalman", "hmm", "none")


@dataclasses.dataclass(frozen=True)
class LastFrameFilter:
    """No smoothing: the distribution is the last frame with evidence (uniform before any)."""

    def initial_state(self, num_goals: int) -> np.ndarray:
        """log 1/G for each goal."""
        return np.full(num_goals, -math.log(num_goals))

    def step(self, state: np.ndarray, observation: np.ndarray | None, dt: float) -> np.ndarray:
        """The new frame's log distribution, or the old one for a frame without evidence."""
        return state if observation is None else np.asarray(observation, dtype=float)

    def distribution(self, state: np.ndarray) -> np.ndarray:
        """exp of the state."""
        return np.exp(state)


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
    """A filter by name with its parameters (None values keep the defaults)."""
    params = {k: v for k, v in params.items() if v is not None}
    if kind == "kalman":
        return KalmanGoalFilter(**params)
    if kind == "hmm":
        return HmmGoalFilter(**params)
    if kind == "none":
        return LastFrameFilter()
    raise ValueError(f"unknown filter {kind!r}; expected one of {FILTERS}")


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


# ---------------------------------------------------------------------------------------------
# Aggregation and fitting
# ---------------------------------------------------------------------------------------------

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


def nelder_mead(f: Callable[[np.ndarray], float], x0: np.ndarray, step: float = 0.5,
                iterations: int = 120, tol: float = 1e-4) -> tuple[np.ndarray, float]:
    """Minimises f from x0 with the Nelder–Mead simplex (standard coefficients); (x, f(x))."""
    x0 = np.asarray(x0, dtype=float)
    simplex = [x0] + [x0 + step * np.eye(x0.size)[i] for i in range(x0.size)]
    values = [f(x) for x in simplex]
    for _ in range(iterations):
        order = np.argsort(values)
        simplex, values = [simplex[i] for i in order], [values[i] for i in order]
        if abs(values[-1] - values[0]) <= tol * (1.0 + abs(values[0])):
            break
        centroid = np.mean(simplex[:-1], axis=0)
        reflected = centroid + (centroid - simplex[-1])
        f_r = f(reflected)
        if f_r < values[0]:
            expanded = centroid + 2.0 * (centroid - simplex[-1])
            f_e = f(expanded)
            simplex[-1], values[-1] = (expanded, f_e) if f_e < f_r else (reflected, f_r)
        elif f_r < values[-2]:
            simplex[-1], values[-1] = reflected, f_r
        else:
            contracted = centroid + 0.5 * (simplex[-1] - centroid)
            f_c = f(contracted)
            if f_c < values[-1]:
                simplex[-1], values[-1] = contracted, f_c
            else:  # shrink toward the best
                simplex = [simplex[0]] + [simplex[0] + 0.5 * (x - simplex[0]) for x in simplex[1:]]
                values = [values[0]] + [f(x) for x in simplex[1:]]
    best = int(np.argmin(values))
    return simplex[best], float(values[best])


def _filter_from_log_params(kind: str, base: GoalFilter, log_params: np.ndarray) -> GoalFilter:
    if kind == "kalman":  # τ = √(r/q) → q = r/τ²
        tau = math.exp(log_params[0])
        return dataclasses.replace(base, q=base.r / tau**2)
    if kind == "hmm":
        return dataclasses.replace(base, hazard_rate=math.exp(log_params[0]))
    return base


def _filter_log_params(kind: str, goal_filter: GoalFilter) -> list[float]:
    if kind == "kalman":
        return [math.log(goal_filter.time_constant)]
    if kind == "hmm":
        return [math.log(max(goal_filter.hazard_rate, 1e-3))]
    return []


def fit(episodes: Sequence[Episode], kind: str, goal_filter: GoalFilter, sigma0: float,
        leads: Sequence[float], min_confidence: float = DEFAULT_MIN_CONFIDENCE,
        ) -> tuple[float, GoalFilter, float]:
    """Maximum-likelihood σ (and filter parameters): (σ, filter, Σ log p_true at the optimum)."""

    def loss(x: np.ndarray) -> float:
        if np.any(np.abs(x) > 30):
            return math.inf
        f = _filter_from_log_params(kind, goal_filter, x[1:])
        total = sum(float(score_episode(ep, math.exp(x[0]), f, leads, min_confidence)
                          .log_p_true.sum()) for ep in episodes)
        return -total

    x0 = np.array([math.log(sigma0)] + _filter_log_params(kind, goal_filter))
    x, value = nelder_mead(loss, x0)
    _log.info("fit: sigma %.4g, log-likelihood %.4g", math.exp(x[0]), -value)
    return math.exp(x[0]), _filter_from_log_params(kind, goal_filter, x[1:]), -value


def filter_params(goal_filter: GoalFilter) -> dict[str, float]:
    """The filter's parameters as a dict (for the report)."""
    out = {k: v for k, v in dataclasses.asdict(goal_filter).items() if v is not None}
    if isinstance(goal_filter, KalmanGoalFilter):
        out["time_constant"] = goal_filter.time_constant
    return out
