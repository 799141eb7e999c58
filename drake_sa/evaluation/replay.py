"""Scoring gaze goal models on recorded episodes (:mod:`drake_sa.trackers.episodes`).

Two paths compute the same numbers for the Kalman, HMM and last-frame models:

- :func:`score_episode`, one episode step by step through the live system's own per-frame
  likelihood (:func:`drake_sa.gaze.likelihood.gaze_log_likelihood`) and filters
  (:mod:`drake_sa.gaze.filters`) — the reference;
- the vectorised engine (:func:`prepare`, :func:`predict`), every episode at once, which also
  runs the attention model (:mod:`drake_sa.gaze.attention`), the baselines
  (:func:`predict_baseline`: last_gaze_nearest, most_dwelled), maximum-likelihood fits
  (:func:`fit_model`), leave-one-participant-out cross-validation (:func:`cross_validate`),
  bootstrap intervals over participants (:func:`bootstrap_means`) and calibration
  (:func:`reliability`). ``drake-sa replay`` uses it.

For every event (t, goal, candidates) and lead L, a model's prediction is its distribution after
the last gaze sample at or before t − L (uniform before the first; the attention model's dwell
also decays to t − L), restricted to the event's candidates and renormalised. Object positions
for a sample or a query at time τ are those just before τ (τ − 1 µs; an object's first row counts
from its own time), so an object grasped at t — unknown from t on — is still where it was at
lead 0. Scores per lead: accuracy (argmax; a k-way tie at the top that includes the goal counts
1/k), the mean log p of the goal, chance (the mean of 1/candidates), ECE of the top probability.

Long episodes: the engine holds (E, T, G) distances (T the longest episode's samples) and walks
time in chunks, keeping each model's state only at the queries' samples, so a 2,000,000-sample
episode with a few objects needs ~250 MB; past SEQUENTIAL_MAX_T samples the linear recurrences
(attention, Kalman) run in blocks side by side, ~2√T Python steps rather than T (equal to the
stepwise ones to rounding); up to it, the arithmetic is the stepwise one, bit for bit. The HMM
(its probability floor is not linear) and :func:`score_episode` step through every sample.
:func:`evidence_counts` and :func:`queries_without_gaze` count what carries no evidence
(``drake-sa replay`` leaves episodes without any out and reports both counts).

Fitting maximises Σ log p_true over the chosen events and all leads with a Nelder–Mead simplex in
log parameters (numpy): σ and, for ``kalman``, q (τ = √(r/q); r stays fixed, only q/r matters);
for ``hmm`` the hazard rate (w stays fixed: the update depends on w/σ only); for ``attention`` σ,
ρ, τ_fast, τ_slow, κ and α.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections.abc import Callable, Mapping, Sequence

import numpy as np

from drake_sa.autonomy.belief import normalize_log
from drake_sa.common.confidence import DEFAULT_MIN_CONFIDENCE
from drake_sa.gaze.attention import AttentionFilter, AttentionParams, AttentionState, default_params
from drake_sa.gaze.filters import HmmGoalFilter, KalmanGoalFilter, run_filter
from drake_sa.gaze.likelihood import DEFAULT_SIGMA_DEG, gaze_log_likelihood, sigma_pixels
from drake_sa.trackers.episodes import Episode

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


# ---------------------------------------------------------------------------------------------
# The vectorised engine: every episode at once (scoring, baselines, fitting, cross-validation)
# ---------------------------------------------------------------------------------------------

MODELS = ("attention", "kalman", "hmm", "none")
BASELINES = ("last_gaze_nearest", "most_dwelled")
#: Positions for a query at t_q are looked up at t_q − LOOKUP_EPS_S: an object grasped at t is
#: "in the hand" (unknown) from t on, so at lead 0 it must be seen where it was just before.
LOOKUP_EPS_S = 1e-6
#: most_dwelled: the window [s], the radius in σ of the unit's default, the prior dwell [s].
DWELL_WINDOW_S = 5.0
DWELL_RADIUS_SIGMAS = 2.0
#: Grids of the baselines' one calibration parameter each (fitted on the training events).
NEAREST_SCALES = np.geomspace(0.5, 20.0, 41)     # × the unit's default σ
DWELL_PRIORS_S = np.geomspace(1e-3, 3.0, 41)


@dataclasses.dataclass(frozen=True)
class Prepared:
    """Episodes padded to T samples and G objects, and their Q = events × leads queries.

    Per episode (E,): name, participant, units, sigma (episode.json's, else the unit's
    default), default sigma of the unit; exists (E, G). Per sample (E, T[, G]): dist to each
    object's centre (NaN: unknown or padding), ok (confident evidence), dt (s; the first sample
    counts as one median interval; 0 on padding). Per query (Q,): episode, event, lead index,
    sample (the last sample at or before t_q, −1: none), age t_q − t(sample), candidates (Q, G),
    true (object index), near_dist (Q, G) distance from the last confident sample to each
    candidate (inf: unknown or none), dwell (Q, G) seconds of confident samples within the dwell
    radius of each candidate (nearest) in the last DWELL_WINDOW_S.
    """

    names: tuple[str, ...]
    participants: tuple[str, ...]
    units: tuple[str, ...]
    sigma: np.ndarray
    unit_sigma: np.ndarray
    exists: np.ndarray
    dist: np.ndarray
    ok: np.ndarray
    dt: np.ndarray
    leads: np.ndarray
    q_episode: np.ndarray
    q_event: np.ndarray
    q_lead: np.ndarray
    q_sample: np.ndarray
    q_age: np.ndarray
    candidates: np.ndarray
    true: np.ndarray
    near_dist: np.ndarray
    dwell: np.ndarray

    @property
    def num_queries(self) -> int:
        """Q."""
        return int(self.q_episode.size)


def _sample_durations(t: np.ndarray) -> np.ndarray:
    dt = np.diff(t, prepend=t[0]) if t.size else t.copy()
    if t.size > 1:
        dt[0] = float(np.median(np.diff(t)))
    return dt


def _distances(ep: Episode, out: np.ndarray, rows: int = 1 << 18) -> None:
    """Fills ``out`` (N, G) with the distance from each gaze sample to each object's centre just
    before it (an object's first row counts at its own time); one object and ``rows`` samples
    at a time, so a long episode never holds (N, G, 2) positions."""
    for a in range(0, ep.gaze_t.size, rows):
        t, xy = ep.gaze_t[a:a + rows], ep.gaze_xy[a:a + rows]
        for g in range(len(ep.objects)):
            before, at = ep.position_of(g, t - LOOKUP_EPS_S), ep.position_of(g, t)
            where = np.where(np.isfinite(before), before, at)
            out[a:a + rows, g] = np.linalg.norm(where - xy, axis=-1)


def prepare(episodes: Sequence[Episode], leads: Sequence[float] = DEFAULT_LEADS,
            min_confidence: float = DEFAULT_MIN_CONFIDENCE,
            sigmas: Sequence[float] | None = None) -> Prepared:
    """The :class:`Prepared` arrays of the episodes (σ per episode: ``sigmas``, else episode.json's,
    else the unit's default)."""
    leads = np.asarray(leads, dtype=float)
    num_e = len(episodes)
    num_t = max([ep.gaze_t.size for ep in episodes] + [1])
    num_g = max(len(ep.objects) for ep in episodes)
    dist = np.full((num_e, num_t, num_g), np.nan)
    ok = np.zeros((num_e, num_t), dtype=bool)
    dt = np.zeros((num_e, num_t))
    exists = np.zeros((num_e, num_g), dtype=bool)
    q: dict[str, list] = {k: [] for k in ("episode", "event", "lead", "sample", "age", "cands",
                                          "true", "near", "dwell")}
    for e, ep in enumerate(episodes):
        n, g = ep.gaze_t.size, len(ep.objects)
        exists[e, :g] = True
        unit_sigma = DEFAULT_SIGMA[ep.units]
        dt[e, :n] = _sample_durations(ep.gaze_t)
        durations = dt[e, :n]                    # once: the dwell windows below take slices
        good = np.flatnonzero((ep.gaze_confidence >= min_confidence)
                              & np.all(np.isfinite(ep.gaze_xy), axis=1))
        if n:
            _distances(ep, dist[e, :n, :g])
            ok[e, good] = np.any(np.isfinite(dist[e, :n, :g]), axis=1)[good]
        t_good = ep.gaze_t[good]
        for k in range(ep.num_events):
            cands = np.zeros(num_g, dtype=bool)
            cands[ep.candidates(k)] = True
            t_q = ep.event_t[k] - leads
            positions = ep.positions_at(t_q - LOOKUP_EPS_S)                       # (L, g, 2)
            for j, tq in enumerate(t_q):
                s = int(np.searchsorted(ep.gaze_t, tq, side="right")) - 1
                q["episode"].append(e), q["event"].append(k), q["lead"].append(j)
                q["sample"].append(s), q["age"].append(tq - ep.gaze_t[s] if s >= 0 else 0.0)
                q["cands"].append(cands), q["true"].append(int(ep.event_object[k]))
                near = np.full(num_g, np.inf)
                dwell = np.zeros(num_g)
                last = int(np.searchsorted(t_good, tq, side="right"))
                where = np.where(cands[:g, None], positions[j], np.nan)
                if last > 0:
                    d_last = np.linalg.norm(where - ep.gaze_xy[good[last - 1]], axis=-1)
                    near[:g] = np.where(np.isfinite(d_last), d_last, np.inf)
                    first = int(np.searchsorted(t_good, tq - DWELL_WINDOW_S, side="right"))
                    window = good[first:last]
                    if window.size:
                        d_win = np.linalg.norm(where[None] - ep.gaze_xy[window][:, None], axis=-1)
                        d_win = np.where(np.isfinite(d_win), d_win, np.inf)
                        nearest = np.argmin(d_win, axis=1)
                        close = d_win[np.arange(window.size), nearest] <= (
                            DWELL_RADIUS_SIGMAS * unit_sigma)
                        weight = np.minimum(durations[window], 0.1)
                        np.add.at(dwell, nearest[close], weight[close])
                q["near"].append(near), q["dwell"].append(dwell)
    sig = np.array([float(s) for s in sigmas] if sigmas is not None else
                   [ep.sigma if ep.sigma is not None else DEFAULT_SIGMA[ep.units] for ep in episodes])
    return Prepared(
        names=tuple(ep.name for ep in episodes), participants=tuple(ep.participant for ep in episodes),
        units=tuple(ep.units for ep in episodes), sigma=sig,
        unit_sigma=np.array([DEFAULT_SIGMA[ep.units] for ep in episodes]), exists=exists,
        dist=dist, ok=ok, dt=dt, leads=leads,
        q_episode=np.asarray(q["episode"], dtype=np.int64), q_event=np.asarray(q["event"], dtype=np.int64),
        q_lead=np.asarray(q["lead"], dtype=np.int64), q_sample=np.asarray(q["sample"], dtype=np.int64),
        q_age=np.asarray(q["age"], dtype=float), candidates=np.asarray(q["cands"]).reshape(-1, num_g),
        true=np.asarray(q["true"], dtype=np.int64), near_dist=np.asarray(q["near"]).reshape(-1, num_g),
        dwell=np.asarray(q["dwell"]).reshape(-1, num_g))


def evidence_counts(prep: Prepared) -> np.ndarray:
    """Per episode (E,), its samples that carry evidence: a position, confidence at or above the
    threshold, an object with a known position, and a duration (a lone sample has none). An
    episode with none has no usable gaze: every model gives it its prior (chance)."""
    return np.sum(prep.ok & (prep.dt > 0.0), axis=1)


def queries_without_gaze(prep: Prepared) -> int:
    """Queries (event × lead) with no sample of evidence at or before t − L: every model can
    only give its prior there (uniform over the candidates)."""
    evidence = np.cumsum(prep.ok & (prep.dt > 0.0), axis=1)
    s = np.maximum(prep.q_sample, 0)
    return int(np.sum((prep.q_sample < 0) | (evidence[prep.q_episode, s] == 0)))


# The time axis -------------------------------------------------------------------------------
#
# The filters are recurrences over each episode's samples. The engine walks the (padded) time
# axis in chunks of at most CHUNK_ELEMENTS values per (E, chunk, G) array, keeping only each
# query's sample, so its memory beyond Prepared's own arrays does not grow with the longest
# episode. Up to SEQUENTIAL_MAX_T samples it steps one sample at a time across all episodes (the
# arithmetic of the step-by-step filters, unchanged); beyond, the linear recurrences (attention's
# dwell, the Kalman mean and variance) cut each chunk into ~√chunk blocks stepped side by side
# and joined by their carries, ~2√T Python steps instead of T: the same sums in another order,
# equal to rounding. The HMM's probability floor is not linear, so it always steps.

CHUNK_ELEMENTS = 1 << 20
SEQUENTIAL_MAX_T = 1 << 15


def _chunks(prep: Prepared) -> list[tuple[int, int]]:
    num_e, num_t, num_g = prep.dist.shape
    size = max(1, CHUNK_ELEMENTS // max(1, num_e * num_g))
    return [(a, min(num_t, a + size)) for a in range(0, num_t, size)]


def _blocked(prep: Prepared) -> bool:
    return prep.dist.shape[1] > SEQUENTIAL_MAX_T


def _at_queries(prep: Prepared, start: int, stop: int, values: np.ndarray,
                out: np.ndarray) -> None:
    """Copies ``values`` (E, stop − start, ...) at the queries whose sample is in the chunk."""
    rows = np.flatnonzero((prep.q_sample >= start) & (prep.q_sample < stop))
    out[rows] = values[prep.q_episode[rows], prep.q_sample[rows] - start]


def _block_shape(num_c: int) -> tuple[int, int]:
    """(blocks, steps per block) for a chunk of num_c samples: both about √num_c."""
    steps = math.isqrt(max(num_c - 1, 0)) + 1
    return -(-num_c // steps), steps


def _pad_blocks(values: np.ndarray, blocks: int, steps: int, fill: float) -> np.ndarray:
    """(E, C, ...) → (E, blocks, steps, ...), padded at the end with ``fill``."""
    pad = [(0, 0), (0, blocks * steps - values.shape[1])] + [(0, 0)] * (values.ndim - 2)
    padded = np.pad(values, pad, constant_values=fill)
    return padded.reshape((values.shape[0], blocks, steps) + values.shape[2:])


def _affine_recurrence(keep: np.ndarray, add: np.ndarray, x: np.ndarray, blocked: bool,
                       ) -> tuple[np.ndarray, np.ndarray]:
    """x_k = x_(k−1)·keep_k + add_k along axis 1, from x (E, G): (every x_k (E, C, G), the
    last). ``keep`` (E, C) applies to every column of x."""
    num_e, num_c = keep.shape
    if not blocked:
        out = np.empty(add.shape)
        for k in range(num_c):
            x = x * keep[:, k, None] + add[:, k]
            out[:, k] = x
        return out, x
    blocks, steps = _block_shape(num_c)
    keep_b = _pad_blocks(keep, blocks, steps, 1.0)             # padding: the identity step
    add_b = _pad_blocks(add, blocks, steps, 0.0)
    local = np.zeros((num_e, blocks) + x.shape[1:])              # each block from 0 ...
    factor = np.ones((num_e, blocks))                            # ... and what its carry gets
    local_all, factor_all = np.empty(add_b.shape), np.empty(keep_b.shape)
    for k in range(steps):
        local = local * keep_b[:, :, k, None] + add_b[:, :, k]
        factor = factor * keep_b[:, :, k]
        local_all[:, :, k], factor_all[:, :, k] = local, factor
    carries = np.empty_like(local)
    for b in range(blocks):
        carries[:, b] = x
        x = x * factor[:, b, None] + local[:, b]
    full = factor_all[..., None] * carries[:, :, None] + local_all
    return full.reshape((num_e, blocks * steps) + x.shape[1:])[:, :num_c], x


def _frame_log_likelihood(dist: np.ndarray, exists: np.ndarray, sigma: np.ndarray) -> np.ndarray:
    """(E, C, G) normalised −d/σ over each episode's objects (unknown: the least likely known,
    as gaze_log_likelihood's least_visible); −inf on padding objects."""
    u = -dist / sigma[:, None, None]
    known = np.isfinite(u)
    stand_in = np.min(np.where(known, u, np.inf), axis=-1, keepdims=True)
    u = np.where(known, u, np.where(np.isfinite(stand_in), stand_in, 0.0))
    u = np.where(exists[:, None, :], u, -np.inf)
    peak = np.max(u, axis=-1, keepdims=True)
    return u - peak - np.log(np.sum(np.exp(u - peak), axis=-1, keepdims=True))


def _kalman_gains(prep: Prepared, f: KalmanGoalFilter, start: int, stop: int, var: np.ndarray,
                  blocked: bool) -> tuple[np.ndarray, np.ndarray]:
    """The Kalman gains (E, C) of a chunk and the variance after it, from ``var`` (E,).

    The variance does not depend on the objects: per sample v ← v + q·dt, then with evidence
    v ← v·R/(v + R), R = r/dt, a Möbius map. Blocked, each block's maps are composed (2×2
    matrices, rescaled as they go) to carry the variance to the next block's start; each block
    then steps from its own start with the stepwise formulas.
    """
    dt, ok = prep.dt[:, start:stop], prep.ok[:, start:stop]
    num_e, num_c = dt.shape
    if not blocked:
        gains = np.empty((num_e, num_c))
        for k in range(num_c):
            var = var + f.q * dt[:, k]
            update = ok[:, k] & (dt[:, k] > 0.0)
            gains[:, k] = np.where(update, var / (var + f.r / np.where(dt[:, k] > 0.0, dt[:, k],
                                                                         1.0)), 0.0)
            var = (1.0 - gains[:, k]) * var
        return gains, var
    blocks, steps = _block_shape(num_c)
    dt_b, ok_b = _pad_blocks(dt, blocks, steps, 0.0), _pad_blocks(ok, blocks, steps, False)
    m = np.broadcast_to(np.eye(2), (num_e, blocks, 2, 2)).copy()
    for k in range(steps):
        h = dt_b[:, :, k]
        update = ok_b[:, :, k] & (h > 0.0)
        r = f.r / np.where(h > 0.0, h, 1.0)
        step = np.zeros((num_e, blocks, 2, 2))        # [[1, q·dt], [0, 1]], then the update
        step[..., 0, 0] = np.where(update, r, 1.0)
        step[..., 0, 1] = np.where(update, r, 1.0) * f.q * h
        step[..., 1, 0] = np.where(update, 1.0, 0.0)
        step[..., 1, 1] = np.where(update, f.q * h + r, 1.0)
        m = step @ m
        m = m / np.max(np.abs(m), axis=(-2, -1), keepdims=True)
    starts = np.empty((num_e, blocks))
    for b in range(blocks):
        starts[:, b] = var
        var = (m[:, b, 0, 0] * var + m[:, b, 0, 1]) / (m[:, b, 1, 0] * var + m[:, b, 1, 1])
    v = starts
    gains = np.empty((num_e, blocks, steps))
    for k in range(steps):
        h = dt_b[:, :, k]
        v = v + f.q * h
        update = ok_b[:, :, k] & (h > 0.0)
        gains[:, :, k] = np.where(update, v / (v + f.r / np.where(h > 0.0, h, 1.0)), 0.0)
        v = (1.0 - gains[:, :, k]) * v
    return gains.reshape(num_e, -1)[:, :num_c], var


def _run_kalman(prep: Prepared, sigma: np.ndarray, f: KalmanGoalFilter) -> np.ndarray:
    """KalmanGoalFilter over every episode at once: the distribution (Q, G) at each query's
    sample."""
    count = prep.exists.sum(axis=1, keepdims=True)
    mean = prep.exists / count
    p0 = math.sqrt(f.q * f.r) if f.initial_variance is None else f.initial_variance
    var = np.full(prep.exists.shape[0], p0)
    at = np.empty(prep.candidates.shape)
    blocked = _blocked(prep)
    for start, stop in _chunks(prep):
        y = np.exp(_frame_log_likelihood(prep.dist[:, start:stop], prep.exists, sigma))
        gains, var = _kalman_gains(prep, f, start, stop, var, blocked)
        if blocked:
            means, mean = _affine_recurrence(1.0 - gains, gains[..., None] * y, mean, True)
        else:
            means = np.empty(y.shape)
            for k in range(y.shape[1]):
                mean = mean + gains[:, k, None] * (y[:, k] - mean)
                means[:, k] = mean
        _at_queries(prep, start, stop, means, at)
    clipped = np.where(prep.exists[prep.q_episode], np.maximum(at, f.epsilon), 0.0)
    return clipped / clipped.sum(axis=1, keepdims=True)


def _run_hmm(prep: Prepared, sigma: np.ndarray, f: HmmGoalFilter) -> np.ndarray:
    """HmmGoalFilter over every episode at once, one sample at a time (its floor is not linear):
    the distribution (Q, G) at each query's sample. What does not depend on the belief (the
    forgetting, the evidence) is computed per chunk; the steps keep the filter's arithmetic."""
    count = prep.exists.sum(axis=1, keepdims=True)
    b = prep.exists / count
    at = np.empty(prep.candidates.shape)
    for start, stop in _chunks(prep):
        log_lik = _frame_log_likelihood(prep.dist[:, start:stop], prep.exists, sigma)
        dt, ok = prep.dt[:, start:stop], prep.ok[:, start:stop]
        keep = np.exp(-f.hazard_rate * dt)[..., None]
        reset = (1.0 - keep) * prep.exists[:, None] / count[:, None]
        exponent = f.likelihood_weight * dt
        evidence = np.where(ok & (exponent > 0.0), exponent, 0.0)[..., None] * np.where(
            prep.exists[:, None], log_lik, 0.0)
        del log_lik
        out = np.empty(evidence.shape)
        # Without padding objects the masks select everything: skipping them changes nothing
        padded, share, even = not np.all(prep.exists), 1.0 - count * f.floor, 1.0 / count
        with np.errstate(divide="ignore", invalid="ignore"):
            for k in range(evidence.shape[1]):
                b = keep[:, k] * b + reset[:, k]
                log_b = np.log(b) + evidence[:, k]
                if padded:
                    log_b = np.where(prep.exists, log_b, -np.inf)
                b = np.exp(log_b - log_b.max(axis=1, keepdims=True))
                b = b / b.sum(axis=1, keepdims=True)
                if f.floor > 0.0:
                    above = np.maximum(b - f.floor, 0.0)
                    if padded:
                        above = np.where(prep.exists, above, 0.0)
                    total = above.sum(axis=1, keepdims=True)
                    b = np.where(total > 0.0, f.floor + share * above / total, even)
                    if padded:
                        b = np.where(prep.exists, b, 0.0)
                out[:, k] = b
        _at_queries(prep, start, stop, out, at)
    return at


def _run_last_frame(prep: Prepared, sigma: np.ndarray) -> np.ndarray:
    """The last frame with evidence (uniform before any) at each query's sample (Q, G): a
    running maximum of the evidence samples' indices, no stepping."""
    num_t = prep.dist.shape[1]
    last_ok = np.maximum.accumulate(np.where(prep.ok, np.arange(num_t), -1), axis=1)
    e = prep.q_episode
    frame = last_ok[e, np.maximum(prep.q_sample, 0)]
    log_lik = _frame_log_likelihood(prep.dist[e, np.maximum(frame, 0)][:, None],
                                    prep.exists[e], sigma[e])[:, 0]
    uniform = prep.exists[e] / prep.exists[e].sum(axis=1, keepdims=True)
    return np.where((frame >= 0)[:, None], np.exp(log_lik), uniform)


def _run_attention(prep: Prepared, params: AttentionParams, sigma: np.ndarray) -> np.ndarray:
    """AttentionFilter over every episode at once, decayed to each query time: n (Q, G)."""
    p = dataclasses.replace(params, sigma=1.0)
    filt = AttentionFilter(p)
    state = filt.initial_state(prep.exists.shape)
    fast = np.zeros(prep.candidates.shape)
    slow = np.zeros(prep.candidates.shape)
    blocked = _blocked(prep)
    for start, stop in _chunks(prep):
        dt = prep.dt[:, start:stop]
        scaled = prep.dist[:, start:stop] / sigma[:, None, None]
        weighted = filt.weighted_votes(scaled, dt, prep.ok[:, start:stop])   # the chunk's votes
        fasts, fast_end = _affine_recurrence(np.exp(-dt / p.tau_fast_s), weighted, state.fast,
                                             blocked)
        _at_queries(prep, start, stop, fasts, fast)
        del fasts
        slows, slow_end = _affine_recurrence(np.exp(-dt / p.tau_slow_s), weighted, state.slow,
                                             blocked)
        _at_queries(prep, start, stop, slows, slow)
        state = AttentionState(fast_end, slow_end)
    none = (prep.q_sample < 0)[:, None]
    q_state = AttentionState(np.where(none, 0.0, fast), np.where(none, 0.0, slow))
    return filt.dwell(filt.decay(q_state, prep.q_age))


def _restrict(prep: Prepared, p: np.ndarray) -> np.ndarray:
    """Probabilities (Q, G) renormalised over each query's candidates (uniform if no mass)."""
    p = np.where(prep.candidates, np.maximum(p, 0.0), 0.0)
    total = p.sum(axis=1, keepdims=True)
    uniform = prep.candidates / prep.candidates.sum(axis=1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(total > 0.0, p / total, uniform)


def predict(prep: Prepared, model: str, params: Mapping) -> np.ndarray:
    """p(goal) over the candidates (Q, G) of a model with its parameters (:func:`model_params`).

    ``params["sigma"]`` scales with each episode's unit: σ_e = params["sigma"] · (unit default
    of episode e) / (unit default of params["units"]); None: each episode's own σ (prepare's).
    """
    if params.get("sigma") is None:
        sigma = prep.sigma
    else:
        sigma = float(params["sigma"]) * prep.unit_sigma / DEFAULT_SIGMA[params.get("units", "cm")]
    if model == "attention":
        fields = {k: float(params[k]) for k in ("elsewhere_ratio", "tau_fast_s", "tau_slow_s",
                                                 "kappa_slow", "alpha_s")}
        n = _run_attention(prep, AttentionParams(sigma=1.0, **fields), sigma)
        return _restrict(prep, n + fields["alpha_s"])
    if model == "kalman":
        f = KalmanGoalFilter(q=float(params["q"]), r=float(params.get("r", 0.003)))
        dists = _run_kalman(prep, sigma, f)
    elif model == "hmm":
        f = HmmGoalFilter(hazard_rate=float(params["hazard_rate"]),
                          likelihood_weight=float(params.get("likelihood_weight", 1.0)),
                          floor=float(params.get("floor", 0.01)))
        dists = _run_hmm(prep, sigma, f)
    elif model == "none":
        dists = _run_last_frame(prep, sigma)
    else:
        raise ValueError(f"unknown model {model!r}; expected one of {MODELS}")
    p = np.where((prep.q_sample < 0)[:, None], 1.0, dists)
    return _restrict(prep, p)


def predict_baseline(prep: Prepared, name: str, scale: float) -> np.ndarray:
    """A baseline's p(goal) (Q, G): last_gaze_nearest, softmax(−d/(scale·σ_unit)) of the
    distance from the last confident sample (uniform without one); most_dwelled,
    (dwell + scale)/Σ(dwell + scale) over the candidates."""
    if name == "last_gaze_nearest":
        d = prep.near_dist / (scale * prep.unit_sigma[prep.q_episode])[:, None]
        finite = np.isfinite(d) & prep.candidates
        worst = np.max(np.where(finite, d, -np.inf), axis=1, keepdims=True)
        d = np.where(finite, d, np.where(np.isfinite(worst), worst, 0.0))
        u = np.where(prep.candidates, -(d - np.min(d, axis=1, keepdims=True)), -np.inf)
        return _restrict(prep, np.exp(u))
    if name == "most_dwelled":
        return _restrict(prep, prep.dwell + scale)
    raise ValueError(f"unknown baseline {name!r}; expected one of {BASELINES}")


def query_scores(prep: Prepared, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(credit of the argmax (Q,), log p of the true goal (Q,)); a k-way tie at the top that
    includes the goal earns 1/k."""
    masked = np.where(prep.candidates, p, -np.inf)
    best = np.isclose(masked, np.max(masked, axis=1, keepdims=True), rtol=1e-9, atol=1e-12)
    rows = np.arange(prep.num_queries)
    credit = best[rows, prep.true] / best.sum(axis=1)
    with np.errstate(divide="ignore"):
        return credit.astype(float), np.log(p[rows, prep.true])


# Parameters and fitting ----------------------------------------------------------------------

def model_params(model: str, units: str = "cm") -> dict[str, float | str]:
    """A model's starting parameters: attention, the package's fitted ones (σ in cm, scaled to
    ``units``); the others, their filters' defaults with the unit's default σ."""
    if model == "attention":
        p = default_params()
        out: dict = {k: v for k, v in dataclasses.asdict(p).items() if k != "max_vote_s"}
        out["sigma"] = p.sigma * DEFAULT_SIGMA[units] / DEFAULT_SIGMA["cm"]
    elif model == "kalman":
        f = KalmanGoalFilter()
        out = {"sigma": DEFAULT_SIGMA[units], "q": f.q, "r": f.r}
    elif model == "hmm":
        f = HmmGoalFilter()
        out = {"sigma": DEFAULT_SIGMA[units], "hazard_rate": f.hazard_rate,
               "likelihood_weight": f.likelihood_weight, "floor": f.floor}
    elif model == "none":
        out = {"sigma": DEFAULT_SIGMA[units]}
    else:
        raise ValueError(f"unknown model {model!r}; expected one of {MODELS}")
    out["units"] = units
    return out


#: The parameters each model's fit moves (in logs); the others stay as given.
FIT_KEYS = {"attention": ("sigma", "elsewhere_ratio", "tau_fast_s", "tau_slow_s", "kappa_slow",
                          "alpha_s"),
            "kalman": ("sigma", "q"), "hmm": ("sigma", "hazard_rate"), "none": ("sigma",)}


def fit_model(prep: Prepared, model: str, start: Mapping, train: np.ndarray | None = None,
              iterations: int = 300, step: float = 0.3) -> tuple[dict, float]:
    """Maximum likelihood: the parameters maximising Σ log p_true over the ``train`` queries
    (bool (Q,), default all), by Nelder–Mead in log parameters from ``start``; (params, Σ)."""
    train = np.ones(prep.num_queries, dtype=bool) if train is None else train
    keys = FIT_KEYS[model]

    def unpack(x: np.ndarray) -> dict:
        return {**start, **{k: math.exp(v) for k, v in zip(keys, x)}}

    def loss(x: np.ndarray) -> float:
        if np.any(np.abs(x) > 30):
            return math.inf
        _, log_p = query_scores(prep, predict(prep, model, unpack(x)))
        value = -float(np.sum(log_p[train]))
        return value if np.isfinite(value) else math.inf

    x, value = nelder_mead(loss, np.log([float(start[k]) for k in keys]), step=step,
                           iterations=iterations, tol=1e-6)
    return unpack(x), -value


def fit_baseline(prep: Prepared, name: str, train: np.ndarray | None = None) -> float:
    """The baseline's calibration parameter maximising Σ log p_true over ``train`` (a grid)."""
    train = np.ones(prep.num_queries, dtype=bool) if train is None else train
    grid = NEAREST_SCALES if name == "last_gaze_nearest" else DWELL_PRIORS_S
    totals = [float(np.sum(query_scores(prep, predict_baseline(prep, name, s))[1][train]))
              for s in grid]
    return float(grid[int(np.argmax(totals))])


# Cross-validation, intervals, calibration ----------------------------------------------------

def participant_folds(prep: Prepared) -> list[tuple[str, np.ndarray]]:
    """Leave one participant out: per participant (sorted), the mask (Q,) of its queries."""
    ids = np.array(prep.participants)[prep.q_episode]
    return [(pid, ids == pid) for pid in sorted(set(prep.participants))]


def cross_validate(prep: Prepared, model: str, start: Mapping, iterations: int = 300,
                   step: float = 0.3) -> tuple[dict[str, np.ndarray], list[dict]]:
    """Leave-one-participant-out predictions (Q, G) of the model and of each baseline, each fold
    fitted on the other participants from ``start`` (Nelder–Mead's first step ``step`` in log
    parameters; small when ``start`` is already a fit on all of them); and per fold
    {participant, model params, baseline params}."""
    out = {name: np.zeros(prep.candidates.shape) for name in (model,) + BASELINES}
    folds = []
    for pid, test in participant_folds(prep):
        params, _ = fit_model(prep, model, start, ~test, iterations, step)
        out[model][test] = predict(prep, model, params)[test]
        record = {"participant": pid, "params": params}
        for name in BASELINES:
            scale = fit_baseline(prep, name, ~test)
            out[name][test] = predict_baseline(prep, name, scale)[test]
            record[name] = scale
        folds.append(record)
        _log.info("fold %s: %s", pid, ", ".join(f"{k} {v:.4g}" for k, v in params.items()
                                                 if isinstance(v, float)))
    return out, folds


def bootstrap_means(values: np.ndarray, groups: np.ndarray, draws: int = 2000, seed: int = 0,
                    level: float = 0.95) -> tuple[float, float, float]:
    """(mean, lower, upper): the pooled mean of ``values`` (n,) and its percentile interval when
    whole groups (participants) are resampled with replacement. One group: the interval is NaN."""
    values = np.asarray(values, dtype=float)
    ids, index = np.unique(groups, return_inverse=True)
    sums = np.bincount(index, weights=values, minlength=ids.size)
    counts = np.bincount(index, minlength=ids.size).astype(float)
    mean = float(sums.sum() / counts.sum())
    if ids.size < 2:
        return mean, math.nan, math.nan
    rng = np.random.default_rng(seed)
    picks = rng.integers(ids.size, size=(draws, ids.size))
    weight = np.stack([np.bincount(row, minlength=ids.size) for row in picks])
    with np.errstate(invalid="ignore", divide="ignore"):
        stats = (weight @ sums) / (weight @ counts)
    lo, hi = np.nanpercentile(stats, [50 * (1 - level), 50 * (1 + level)])
    return mean, float(lo), float(hi)


def reliability(p: np.ndarray, credit: np.ndarray, bins: int = 10,
                ) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """Expected calibration error of the top probability, and per equal-width bin of it: the
    mean top probability, the accuracy (argmax credit) and the count (NaN for an empty bin)."""
    top = np.max(p, axis=1)
    which = np.minimum((top * bins).astype(int), bins - 1)
    counts = np.bincount(which, minlength=bins).astype(float)
    with np.errstate(invalid="ignore", divide="ignore"):
        confidence = np.bincount(which, weights=top, minlength=bins) / counts
        accuracy = np.bincount(which, weights=credit, minlength=bins) / counts
    gap = np.where(counts > 0, np.abs(accuracy - confidence), 0.0)
    ece = float(np.sum(counts * gap) / max(counts.sum(), 1.0))
    return ece, confidence, accuracy, counts


def report_for(prep: Prepared, predictions: Mapping[str, np.ndarray], draws: int = 2000,
               seed: int = 0) -> dict:
    """Per model and lead: accuracy and mean log p_true with bootstrap intervals over
    participants, ECE and the reliability bins; and chance per lead."""
    groups = np.array(prep.participants)[prep.q_episode]
    chance = 1.0 / prep.candidates.sum(axis=1)
    out: dict = {"events": int(np.sum(prep.q_lead == 0)), "leads_s": [float(v) for v in prep.leads],
                 "participants": len(set(prep.participants)),
                 "chance": {_lead_key(L): float(chance[prep.q_lead == j].mean())
                            for j, L in enumerate(prep.leads)}, "models": {}}
    for name, p in predictions.items():
        credit, log_p = query_scores(prep, p)
        per: dict = {"accuracy": {}, "accuracy_ci": {}, "mean_log_p_true": {},
                     "mean_log_p_true_ci": {}, "ece": {}, "reliability": {}}
        for j, L in enumerate(prep.leads):
            m, key = prep.q_lead == j, _lead_key(L)
            a = bootstrap_means(credit[m], groups[m], draws, seed)
            lp = bootstrap_means(log_p[m], groups[m], draws, seed)
            ece, conf, acc, counts = reliability(p[m], credit[m])
            per["accuracy"][key], per["accuracy_ci"][key] = a[0], [a[1], a[2]]
            per["mean_log_p_true"][key], per["mean_log_p_true_ci"][key] = lp[0], [lp[1], lp[2]]
            per["ece"][key] = ece
            per["reliability"][key] = {"confidence": _nan_to_none(conf),
                                       "accuracy": _nan_to_none(acc),
                                       "count": counts.astype(int).tolist()}
        out["models"][name] = per
    return out


def _nan_to_none(values: np.ndarray) -> list:
    return [None if not np.isfinite(v) else float(v) for v in values]


def per_event_rows(prep: Prepared, objects: Sequence[Sequence[str]], p: np.ndarray) -> list[list]:
    """Rows (episode, event, lead, true, predicted, p_true) of every query."""
    credit, log_p = query_scores(prep, p)
    best = np.argmax(np.where(prep.candidates, p, -np.inf), axis=1)
    rows = []
    for q in range(prep.num_queries):
        names = objects[prep.q_episode[q]]
        rows.append([prep.names[prep.q_episode[q]], int(prep.q_event[q]),
                     float(prep.leads[prep.q_lead[q]]), names[prep.true[q]], names[best[q]],
                     float(np.exp(log_p[q]))])
    return rows
