"""Scoring gaze goal models on recorded episodes (:mod:`drake_sa.trackers.episodes`).

Every episode at once (:func:`prepare`, :func:`predict`): the gaze models of
:mod:`drake_sa.gaze` — the attention model (:mod:`drake_sa.gaze.attention`), the Kalman and HMM
filters and the last frame (:mod:`drake_sa.gaze.filters`) on the per-frame likelihood
(:func:`drake_sa.gaze.likelihood.frame_log_likelihood`), the same functions the live system
steps — and the baselines (:func:`predict_baseline`: last_gaze_nearest, most_dwelled), scored
(:func:`query_scores`, :func:`report_for`, calibration by :func:`reliability`). Fitting and
cross-validation are in :mod:`drake_sa.evaluation.fitting`. ``drake-sa replay`` uses both.

For every event (t, goal, candidates) and lead L, a model's prediction is its distribution after
the last gaze sample at or before t − L (uniform before the first; the attention model's dwell
also decays to t − L), restricted to the event's candidates and renormalised. Object positions
for a sample or a query at time τ are those just before τ (τ − 1 µs; an object's first row counts
from its own time), so an object grasped at t — unknown from t on — is still where it was at
lead 0. Scores per lead: accuracy (argmax; a k-way tie at the top that includes the goal counts
1/k), the mean log p of the goal, chance (the mean of 1/candidates), ECE of the top probability.

The belief drives the arm at every moment of a reach, not only at the leads, so ``prepare`` can
also add over-time queries (``over_time_step``): every step back from each grasp to the start of
its interval (the previous grasp; the episode's first gaze sample for the first grasp), tagged
with lead index :data:`OVER_TIME` and their phase (elapsed share of the interval). They come
after every lead query, and every query's prediction is its own, so the lead queries' results
are those without them, bit for bit. :func:`over_time_report` scores them: per event the mean
over its queries (log p of the goal, Brier score, accuracy), then the mean over events (each
event once, however long its interval), also by quarter of the phase; ECE over all of them; and
how sure the belief got in the first :data:`EARLY_S` of an interval (the early peak).

Long episodes: the engine holds (E, T, G) distances (T the longest episode's samples) and walks
time in chunks, keeping each model's state only at the queries' samples, so a 2,000,000-sample
episode with a few objects needs ~250 MB (~300 MB with over-time queries every 0.1 s); past
SEQUENTIAL_MAX_T samples the linear recurrences (attention, Kalman) run blocked
(:func:`drake_sa.gaze.filters.affine_scan`), ~2√T Python steps rather than T (equal to the
stepwise ones to rounding); up to it, the arithmetic is the stepwise one, bit for bit. The HMM (its probability floor is not linear) steps through every sample.
:func:`evidence_counts` and :func:`queries_without_gaze` count what carries no evidence
(``drake-sa replay`` leaves episodes without any out and reports both counts).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence

import numpy as np

from drake_sa.common.confidence import DEFAULT_MIN_CONFIDENCE
from drake_sa.errors import ReplayError
from drake_sa.evaluation.statistics import bootstrap_means
from drake_sa.gaze.attention import (
    AttentionFilter,
    AttentionParams,
    AttentionState,
    aggregate_params,
    default_params,
)
from drake_sa.gaze.filters import (
    HmmGoalFilter,
    KalmanGoalFilter,
    affine_scan,
    hmm_evidence,
    hmm_step,
    kalman_distribution,
    kalman_gains,
    kalman_means,
    last_evidence_index,
)
from drake_sa.gaze.fixation_bayes import (
    FixationBayesFilter,
    FixationBayesParams,
    fixation_evidence,
)
from drake_sa.gaze.likelihood import DEFAULT_SIGMA_DEG, frame_log_likelihood, sigma_pixels
from drake_sa.trackers.episodes import Episode

DEFAULT_LEADS = (0.0, 0.25, 0.5, 1.0, 2.0)
#: ``drake-sa replay``'s spacing of the over-time queries [s].
DEFAULT_OVER_TIME_STEP_S = 0.1
#: The lead index (q_lead) of an over-time query.
OVER_TIME = -1
#: Over-time scores are also given per quarter of the interval (by phase).
QUARTERS = 4
#: The early peak: the top probability over the first EARLY_S of each interval [s].
EARLY_S = 0.2
#: Over-time query times and the early window are compared within this much of a step or a
#: second, so that 1.0 − 8 × 0.1 (0.19999999999999996) still reaches a start at 0.2.
TIME_TOLERANCE = 1e-9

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


# ---------------------------------------------------------------------------------------------
# The engine: every episode at once
# ---------------------------------------------------------------------------------------------

MODELS = ("attention", "kalman", "hmm", "none", "fixation_bayes", "aggregate")
#: The fixation_bayes parameters a model record holds (σ besides).
FIXATION_BAYES_KEYS = ("elsewhere_ratio", "goal_rate", "other_rate", "weight", "fixation_s",
                       "hazard_rate", "floor")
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
#: Over-time dwell: at most this many gaze samples' distances at once (a block of queries).
DWELL_BLOCK_ROWS = 1 << 15


@dataclasses.dataclass(frozen=True)
class Prepared:
    """Episodes padded to T samples and G objects, and their Q queries: events × leads, then
    the over-time ones.

    Per episode (E,): name, participant, units, sigma (episode.json's, else the unit's
    default), default sigma of the unit; exists (E, G). Per sample (E, T[, G]): dist to each
    object's centre (NaN: unknown or padding), ok (confident evidence), dt (s; the first sample
    counts as one median interval; 0 on padding). Per query (Q,): episode, event, lead index,
    sample (the last sample at or before t_q, −1: none), age t_q − t(sample), candidates (Q, G),
    true (object index), near_dist (Q, G) distance from the last confident sample to each
    candidate (inf: unknown or none), dwell (Q, G) seconds of confident samples within the dwell
    radius of each candidate (nearest) in the last DWELL_WINDOW_S. Over-time queries (q_lead
    OVER_TIME, after every lead query) have q_elapsed, t_q − the interval's start [s], and
    q_phase, that over the interval's length (1 for an interval of length 0); both NaN for the
    lead queries. over_time_step: their spacing (0: none).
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
    q_elapsed: np.ndarray
    q_phase: np.ndarray
    over_time_step: float

    @property
    def num_queries(self) -> int:
        """Q."""
        return int(self.q_episode.size)

    @property
    def lead_queries(self) -> np.ndarray:
        """(Q,) bool: the queries at the leads."""
        return self.q_lead >= 0

    @property
    def over_time_queries(self) -> np.ndarray:
        """(Q,) bool: the over-time queries."""
        return self.q_lead == OVER_TIME

    def select(self, rows: np.ndarray) -> Prepared:
        """The same episodes with only the queries ``rows`` (indices or a bool mask), in their
        order: a fit that scores some queries predicts only those (each query's prediction is
        its own, so they come out the same)."""
        fields = ("q_episode", "q_event", "q_lead", "q_sample", "q_age", "candidates", "true",
                  "near_dist", "dwell", "q_elapsed", "q_phase")
        return dataclasses.replace(self, **{f: getattr(self, f)[rows] for f in fields})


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


def over_time_times(event_t: np.ndarray, first_t: float, step: float,
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One episode's over-time query times: t = grasp − k·step for k = 0, 1, … while t is at or
    after the interval's start (the previous grasp; ``first_t``, the first gaze sample, for the
    first grasp), within TIME_TOLERANCE of a step, and never before the start (1.0 − 8 × 0.1
    is 0.2 here, not 0.19999999999999996, which would precede a first sample at 0.2). A grasp
    before its start has none. (event index, t, interval start), ascending in time per event."""
    event_t = np.asarray(event_t, dtype=float)
    starts = np.concatenate([[first_t], event_t[:-1]])
    length = event_t - starts
    steps = np.floor(np.maximum(length, 0.0) / step + TIME_TOLERANCE)  # -1e308 / step: -inf
    count = np.where(length >= 0.0, steps + 1, 0).astype(np.int64)
    event = np.repeat(np.arange(event_t.size), count)
    first_of_event = np.repeat(np.cumsum(count) - count, count)
    k = np.repeat(count - 1, count) - (np.arange(event.size) - first_of_event)   # descending
    return event, np.maximum(event_t[event] - k * step, starts[event]), starts[event]


def _over_time_dwell(ep: Episode, good: np.ndarray, durations: np.ndarray, where: np.ndarray,
                     first: np.ndarray, last: np.ndarray, radius: float) -> np.ndarray:
    """most_dwelled's dwell (n, g) for queries ascending in time with candidate positions
    ``where`` (n, g, 2) (NaN: not a candidate or unknown) and windows good[first:last]: the lead
    queries' sum, by prefix sums over runs of queries that share ``where`` (an interval's, when
    its objects stand still), at most DWELL_BLOCK_ROWS samples at a time, so it costs about one
    pass over the gaze rather than one window per query. Equal to the per-query sums to
    rounding."""
    n, g = where.shape[:2]
    dwell = np.zeros((n, g))
    if n == 0:  # every grasp before its interval's start: np.split would give one empty run
        return dwell
    same = np.all((where[1:] == where[:-1]) | (np.isnan(where[1:]) & np.isnan(where[:-1])),
                  axis=(1, 2))
    runs = np.split(np.arange(n), np.flatnonzero(~same) + 1)
    for run in runs:
        a, stop = int(run[0]), int(run[-1]) + 1
        while a < stop:
            lo = int(first[a])
            b = a + max(1, int(np.searchsorted(last[a:stop], lo + DWELL_BLOCK_ROWS, side="right")))
            hi = int(last[b - 1])
            window = good[lo:hi]
            d = np.linalg.norm(where[a][None] - ep.gaze_xy[window][:, None], axis=-1)
            d = np.where(np.isfinite(d), d, np.inf)
            nearest = np.argmin(d, axis=1)
            close = d[np.arange(window.size), nearest] <= radius
            votes = np.zeros((window.size + 1, g))
            votes[np.arange(window.size) + 1, nearest] = np.where(
                close, np.minimum(durations[window], 0.1), 0.0)
            cum = np.cumsum(votes, axis=0)
            dwell[a:b] = cum[last[a:b] - lo] - cum[first[a:b] - lo]
            a = b
    return dwell


#: The most over-time queries one episode may ask for: 100 hours of grasps at the default 0.1 s.
#: An event time far from the gaze (1e7 s, a clock in ms or ns) would otherwise allocate
#: arrays of billions of queries, or overflow their count.
MAX_OVER_TIME_QUERIES = 3_600_000


def _check_over_time_count(ep: Episode, step: float) -> None:
    """Raises ReplayError if ``ep``'s over-time queries every
    ``step`` s would exceed MAX_OVER_TIME_QUERIES, naming the event that asks for most."""
    starts = np.concatenate([[float(ep.gaze_t[0])], ep.event_t[:-1]])
    with np.errstate(over="ignore", invalid="ignore"):
        length = np.maximum(ep.event_t - starts, 0.0)
        total = float(np.sum(length / step))
    if not total <= MAX_OVER_TIME_QUERIES:  # also NaN
        k = int(np.argmax(length))
        after = "the event before it" if k else "the first gaze sample"
        raise ReplayError(f"episode {ep.name}: events.csv: event {k + 1} (t = {ep.event_t[k]:g} "
                          f"s) is {length[k]:g} s after {after}: over-time queries every "
                          f"{step:g} s would number {total:.3g} (at most "
                          f"{MAX_OVER_TIME_QUERIES:,}); are the times in seconds? "
                          "(--over-time-step 0: none)")


def _over_time_queries(ep: Episode, e: int, step: float, cands_of: np.ndarray, good: np.ndarray,
                       durations: np.ndarray, unit_sigma: float) -> dict[str, np.ndarray]:
    """Episode ``e``'s over-time queries, the arrays of :class:`Prepared` for them, vectorised
    over the queries (the lead queries' definitions); ``cands_of`` (events, G) its events'
    candidates."""
    if not ep.gaze_t.size or not ep.num_events:
        return {}
    g, num_g = len(ep.objects), cands_of.shape[1]
    _check_over_time_count(ep, step)
    event, t_q, start = over_time_times(ep.event_t, float(ep.gaze_t[0]), step)
    length = ep.event_t[event] - start
    elapsed = t_q - start
    cands = cands_of[event]
    s = np.searchsorted(ep.gaze_t, t_q, side="right") - 1
    t_good = ep.gaze_t[good]
    last = np.searchsorted(t_good, t_q, side="right")
    first = np.searchsorted(t_good, t_q - DWELL_WINDOW_S, side="right")
    # just before t_q, an object's first row from its own time (the interval's start is often
    # the first gaze sample, where an episode's fixed objects begin)
    before, at = ep.positions_at(t_q - LOOKUP_EPS_S), ep.positions_at(t_q)
    where = np.where(cands[:, :g, None], np.where(np.isfinite(before), before, at), np.nan)
    near = np.full((t_q.size, num_g), np.inf)
    dwell = np.zeros((t_q.size, num_g))
    if good.size:
        d_last = np.linalg.norm(where - ep.gaze_xy[good[np.maximum(last - 1, 0)]][:, None],
                                axis=-1)
        near[:, :g] = np.where((last > 0)[:, None] & np.isfinite(d_last), d_last, np.inf)
        dwell[:, :g] = _over_time_dwell(ep, good, durations, where, first, last,
                                        DWELL_RADIUS_SIGMAS * unit_sigma)
    return {"episode": np.full(t_q.size, e), "event": event, "lead": np.full(t_q.size, OVER_TIME),
            "sample": s, "age": np.where(s >= 0, t_q - ep.gaze_t[np.maximum(s, 0)], 0.0),
            "cands": cands, "true": ep.event_object[event], "near": near, "dwell": dwell,
            "elapsed": elapsed,
            "phase": np.divide(elapsed, length, out=np.ones(t_q.size), where=length > 0.0)}


def prepare(episodes: Sequence[Episode], leads: Sequence[float] = DEFAULT_LEADS,
            min_confidence: float = DEFAULT_MIN_CONFIDENCE,
            sigmas: Sequence[float] | None = None, over_time_step: float = 0.0) -> Prepared:
    """The :class:`Prepared` arrays of the episodes (σ per episode: ``sigmas``, else episode.json's,
    else the unit's default), with over-time queries every ``over_time_step`` seconds (0: none;
    ``drake-sa replay`` asks for DEFAULT_OVER_TIME_STEP_S)."""
    if not (np.isfinite(over_time_step) and over_time_step >= 0.0):
        raise ValueError(f"over_time_step must be >= 0 seconds, got {over_time_step}")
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
    over_time: list[dict[str, np.ndarray]] = []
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
        cands_of = np.zeros((ep.num_events, num_g), dtype=bool)
        for k in range(ep.num_events):
            cands = cands_of[k]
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
        if over_time_step > 0.0:
            over_time.append(_over_time_queries(ep, e, over_time_step, cands_of, good, durations,
                                                unit_sigma))
    num_leads = len(q["episode"])
    extra = {k: np.concatenate([ot[k] for ot in over_time if ot] or [np.empty(0)])
             for k in ("episode", "event", "lead", "sample", "age", "true", "elapsed", "phase")}
    for k in ("cands", "near", "dwell"):
        extra[k] = np.concatenate([ot[k] for ot in over_time if ot]
                                  or [np.empty((0, num_g), dtype=bool if k == "cands" else float)])

    def column(key: str, dtype: type) -> np.ndarray:
        return np.concatenate([np.asarray(q[key], dtype=dtype), extra[key].astype(dtype)])

    def table(key: str) -> np.ndarray:
        return np.concatenate([np.asarray(q[key]).reshape(-1, num_g), extra[key]])
    sig = np.array([float(s) for s in sigmas] if sigmas is not None else
                   [ep.sigma if ep.sigma is not None else DEFAULT_SIGMA[ep.units] for ep in episodes])
    return Prepared(
        names=tuple(ep.name for ep in episodes), participants=tuple(ep.participant for ep in episodes),
        units=tuple(ep.units for ep in episodes), sigma=sig,
        unit_sigma=np.array([DEFAULT_SIGMA[ep.units] for ep in episodes]), exists=exists,
        dist=dist, ok=ok, dt=dt, leads=leads,
        q_episode=column("episode", np.int64), q_event=column("event", np.int64),
        q_lead=column("lead", np.int64), q_sample=column("sample", np.int64),
        q_age=column("age", float), candidates=table("cands"), true=column("true", np.int64),
        near_dist=table("near"), dwell=table("dwell"),
        q_elapsed=np.concatenate([np.full(num_leads, np.nan), extra["elapsed"]]),
        q_phase=np.concatenate([np.full(num_leads, np.nan), extra["phase"]]),
        over_time_step=float(over_time_step))


def evidence_counts(prep: Prepared) -> np.ndarray:
    """Per episode (E,), its samples that carry evidence: a position, confidence at or above the
    threshold, an object with a known position, and a duration (a lone sample has none). An
    episode with none has no usable gaze: every model gives it its prior (chance)."""
    return np.sum(prep.ok & (prep.dt > 0.0), axis=1)


def queries_without_gaze(prep: Prepared, over_time: bool = False) -> int:
    """Queries (event × lead; with ``over_time``, the over-time ones) with no sample of evidence
    at or before the query time: every model can only give its prior there (uniform over the
    candidates)."""
    evidence = np.cumsum(prep.ok & (prep.dt > 0.0), axis=1)
    s = np.maximum(prep.q_sample, 0)
    none = (prep.q_sample < 0) | (evidence[prep.q_episode, s] == 0)
    return int(np.sum(none & (prep.over_time_queries if over_time else prep.lead_queries)))


# The time axis -------------------------------------------------------------------------------
#
# The filters are recurrences over each episode's samples. The engine walks the (padded) time
# axis in chunks of at most CHUNK_ELEMENTS values per (E, chunk, G) array, keeping only each
# query's sample, so its memory beyond Prepared's own arrays does not grow with the longest
# episode. Up to SEQUENTIAL_MAX_T samples it steps one sample at a time across all episodes (the
# arithmetic of the step-by-step filters, unchanged); beyond, the linear recurrences (attention's
# dwell, the Kalman mean and variance) run blocked (drake_sa.gaze.filters), ~2√T Python steps
# instead of T: the same sums in another order, equal to rounding. The HMM's probability floor
# is not linear, so it always steps.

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



def _frames(prep: Prepared, start: int, stop: int, sigma: np.ndarray) -> np.ndarray:
    """The frames' normalised log-likelihood (E, C, G) of a chunk (−inf on padding objects)."""
    return frame_log_likelihood(prep.dist[:, start:stop], sigma[:, None, None],
                                prep.exists[:, None, :])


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
        y = np.exp(_frames(prep, start, stop, sigma))
        gains, var = kalman_gains(prep.dt[:, start:stop], prep.ok[:, start:stop], var, f.q, f.r,
                                  blocked)
        means, mean = kalman_means(gains, y, mean, blocked)
        _at_queries(prep, start, stop, means, at)
    return kalman_distribution(at, f.epsilon, prep.exists[prep.q_episode])


def _run_forward_filter(prep: Prepared, hazard_rate: float, floor: float,
                        chunk_evidence: Callable[[int, int, np.ndarray], np.ndarray]) -> np.ndarray:
    """An HMM forward filter (:func:`drake_sa.gaze.filters.hmm_step`) over every episode at once,
    one sample at a time (its floor is not linear): the belief (Q, G) at each query's sample.
    What does not depend on the belief (the forgetting, the evidence: ``chunk_evidence(start,
    stop, dt)``, (E, C, G)) is computed per chunk; the steps are the filter's own."""
    count = prep.exists.sum(axis=1, keepdims=True)
    b = prep.exists / count
    at = np.empty(prep.candidates.shape)
    # Without padding objects the masks select everything: skipping them changes nothing
    exists = None if np.all(prep.exists) else prep.exists
    for start, stop in _chunks(prep):
        dt = prep.dt[:, start:stop]
        keep = np.exp(-hazard_rate * dt)[..., None]
        reset = (1.0 - keep) * prep.exists[:, None] / count[:, None]
        evidence = chunk_evidence(start, stop, dt)
        out = np.empty(evidence.shape)
        for k in range(evidence.shape[1]):
            b = hmm_step(b, keep[:, k], reset[:, k], evidence[:, k], floor, exists)
            out[:, k] = b
        _at_queries(prep, start, stop, out, at)
    return at


def _run_hmm(prep: Prepared, sigma: np.ndarray, f: HmmGoalFilter) -> np.ndarray:
    """HmmGoalFilter over every episode at once: the distribution (Q, G) at each query's
    sample, on the tempered frame likelihood."""
    return _run_forward_filter(prep, f.hazard_rate, f.floor, lambda start, stop, dt: hmm_evidence(
        _frames(prep, start, stop, sigma), dt, f.likelihood_weight, prep.ok[:, start:stop],
        prep.exists[:, None]))


def _run_last_frame(prep: Prepared, sigma: np.ndarray) -> np.ndarray:
    """The last frame with evidence (uniform before any) at each query's sample (Q, G), no
    stepping."""
    e = prep.q_episode
    frame = last_evidence_index(prep.ok)[e, np.maximum(prep.q_sample, 0)]
    log_lik = frame_log_likelihood(prep.dist[e, np.maximum(frame, 0)], sigma[e, None],
                                   prep.exists[e])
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
        fasts, fast_end = affine_scan(np.exp(-dt / p.tau_fast_s), weighted, state.fast, blocked)
        _at_queries(prep, start, stop, fasts, fast)
        del fasts
        slows, slow_end = affine_scan(np.exp(-dt / p.tau_slow_s), weighted, state.slow, blocked)
        _at_queries(prep, start, stop, slows, slow)
        state = AttentionState(fast_end, slow_end)
    none = (prep.q_sample < 0)[:, None]
    q_state = AttentionState(np.where(none, 0.0, fast), np.where(none, 0.0, slow))
    return filt.dwell(filt.decay(q_state, prep.q_age))


def _run_fixation_bayes(prep: Prepared, params: FixationBayesParams,
                        sigma: np.ndarray) -> np.ndarray:
    """FixationBayesFilter over every episode at once: the belief (Q, G) at each query's sample,
    on the responsibilities' fixation evidence."""
    p = dataclasses.replace(params, sigma=1.0)
    f = FixationBayesFilter(p)

    def evidence(start: int, stop: int, dt: np.ndarray) -> np.ndarray:
        r = f.responsibilities(prep.dist[:, start:stop] / sigma[:, None, None])
        return np.where(prep.exists[:, None], fixation_evidence(r, dt, p, prep.ok[:, start:stop]),
                        0.0)

    return _run_forward_filter(prep, p.hazard_rate, p.floor, evidence)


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
    if model in ("attention", "aggregate"):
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
    elif model == "fixation_bayes":
        fields = {k: float(params[k]) for k in FIXATION_BAYES_KEYS}
        dists = _run_fixation_bayes(prep, FixationBayesParams(sigma=1.0, **fields), sigma)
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


# Parameters -------------------------------------------------------------------------------

def model_params(model: str, units: str = "cm") -> dict[str, float | str]:
    """A model's starting parameters: attention, the package's fitted ones (σ in cm, scaled to
    ``units``); the others, their filters' defaults with the unit's default σ."""
    if model in ("attention", "aggregate"):
        p = default_params() if model == "attention" else aggregate_params()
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
    elif model == "fixation_bayes":
        # The attention model's fitted σ and ρ (its votes), the filter's own defaults.
        attention = default_params()
        f = FixationBayesParams(sigma=attention.sigma, elsewhere_ratio=attention.elsewhere_ratio)
        out = {k: getattr(f, k) for k in FIXATION_BAYES_KEYS}
        out["sigma"] = attention.sigma * DEFAULT_SIGMA[units] / DEFAULT_SIGMA["cm"]
    else:
        raise ValueError(f"unknown model {model!r}; expected one of {MODELS}")
    out["units"] = units
    return out




# Calibration and reports ---------------------------------------------------------------------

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


def _lead_key(lead: float) -> str:
    return f"{lead:g}"


def _bins(conf: np.ndarray, acc: np.ndarray, counts: np.ndarray) -> dict:
    return {"confidence": _nan_to_none(conf), "accuracy": _nan_to_none(acc),
            "count": counts.astype(int).tolist()}


def over_time_events(prep: Prepared) -> tuple[np.ndarray, np.ndarray]:
    """The over-time queries' rows (n,) and, per row, its event's index among the events that
    have any (0 … m − 1, in query order), the unit every over-time figure averages within first."""
    rows = np.flatnonzero(prep.over_time_queries)
    key = prep.q_episode[rows] * (int(prep.q_event.max(initial=0)) + 1) + prep.q_event[rows]
    return rows, np.unique(key, return_inverse=True)[1].reshape(-1)


def event_means(event: np.ndarray, values: np.ndarray, num_events: int) -> np.ndarray:
    """The mean of ``values`` (n,) within each event (NaN for an event without any): each event
    then counts once, however long its interval."""
    counts = np.bincount(event, minlength=num_events)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.bincount(event, weights=values, minlength=num_events) / counts


def brier_scores(prep: Prepared, p: np.ndarray) -> np.ndarray:
    """Brier score per query (Q,), Σ over its candidates of (p_g − [g = true])²: 0 is certainty
    on the goal, 2 certainty on another, 1 − 1/n the uniform belief over n candidates."""
    truth = np.zeros(p.shape)
    truth[np.arange(prep.num_queries), prep.true] = 1.0
    return np.sum(np.where(prep.candidates, (p - truth) ** 2, 0.0), axis=1)


def quarters(phase: np.ndarray) -> np.ndarray:
    """The quarter (0 … QUARTERS − 1) of each phase in [0, 1], within TIME_TOLERANCE (a query
    a quarter of the way in by decimal arithmetic, 0.4 s into 0.2–1.0 s, is in the second even
    though 1.0 − 6 × 0.1 rounds below 0.4); the grasp itself (1) is in the last."""
    return np.minimum(np.floor(phase * QUARTERS + TIME_TOLERANCE).astype(np.int64), QUARTERS - 1)


def early_peaks(prep: Prepared, p: np.ndarray, rows: np.ndarray, event: np.ndarray,
                num_events: int) -> np.ndarray:
    """Per event, the largest probability of any candidate at the over-time queries in the first
    EARLY_S of its interval, the start included (NaN without one: a step over EARLY_S can miss
    the window): how sure the belief got before there was much to be sure from."""
    early = prep.q_elapsed[rows] <= EARLY_S + TIME_TOLERANCE
    peak = np.full(num_events, -np.inf)
    np.maximum.at(peak, event[early], np.max(p[rows[early]], axis=1))
    return np.where(np.isfinite(peak), peak, np.nan)


def over_time_report(prep: Prepared, p: np.ndarray, credit: np.ndarray, log_p: np.ndarray,
                     draws: int = 2000, seed: int = 0) -> dict:
    """One model's scores over time: the mean over events of each event's mean over its
    over-time queries of log p(true), Brier score and accuracy (argmax credit), each with its
    bootstrap interval over participants, overall and per quarter of the phase; ECE and the
    reliability bins over all over-time queries (and per quarter); the early peak's mean and
    90th percentile over events."""
    rows, event = over_time_events(prep)
    num_events = int(event.max(initial=-1)) + 1
    groups = np.array(prep.participants)[prep.q_episode[rows]]
    event_groups = np.empty(num_events, dtype=groups.dtype)
    event_groups[event] = groups
    brier = brier_scores(prep, p)
    quarter = quarters(prep.q_phase[rows])
    scores = {"log_p_true": log_p[rows], "brier": brier[rows], "accuracy": credit[rows]}
    out: dict = {}

    def summarise(which: np.ndarray) -> dict:
        figures = {}
        for name, values in scores.items():
            means = event_means(event[which], values[which], num_events)
            has = np.isfinite(means)
            est, lo, hi = (bootstrap_means(means[has], event_groups[has], draws, seed)
                           if np.any(has) else (math.nan, math.nan, math.nan))
            figures[name], figures[f"{name}_ci"] = est, [lo, hi]
        ece, conf, acc, counts = reliability(p[rows[which]], credit[rows[which]])
        figures["ece"] = ece if np.any(which) else math.nan
        figures["reliability"] = _bins(conf, acc, counts)
        return figures

    out.update(summarise(np.ones(rows.size, dtype=bool)))
    out["by_quarter"] = [summarise(quarter == k) for k in range(QUARTERS)]
    peaks = early_peaks(prep, p, rows, event, num_events)
    peaks = peaks[np.isfinite(peaks)]
    out["early_peak_mean"] = float(np.mean(peaks)) if peaks.size else math.nan
    out["early_peak_p90"] = float(np.percentile(peaks, 90)) if peaks.size else math.nan
    return out


def report_for(prep: Prepared, predictions: Mapping[str, np.ndarray], draws: int = 2000,
               seed: int = 0) -> dict:
    """Per model and lead: accuracy and mean log p_true with bootstrap intervals over
    participants, ECE and the reliability bins; and chance per lead. With over-time queries,
    per model ``over_time`` (:func:`over_time_report`), and a top-level ``over_time`` with the
    step, the counts and chance (the uniform belief's accuracy, log p and Brier, per event then
    over events)."""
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
            per["reliability"][key] = _bins(conf, acc, counts)
        if np.any(prep.over_time_queries):
            per["over_time"] = over_time_report(prep, p, credit, log_p, draws, seed)
        out["models"][name] = per
    if np.any(prep.over_time_queries):
        rows, event = over_time_events(prep)
        num_events = int(event.max()) + 1
        n = prep.candidates[rows].sum(axis=1)
        out["over_time"] = {
            "step_s": prep.over_time_step, "queries": int(rows.size), "events": num_events,
            "queries_without_gaze": queries_without_gaze(prep, over_time=True),
            "chance": {"accuracy": float(np.mean(event_means(event, 1.0 / n, num_events))),
                       "log_p_true": float(np.mean(event_means(event, -np.log(n), num_events))),
                       "brier": float(np.mean(event_means(event, 1.0 - 1.0 / n, num_events)))}}
    return out


def _nan_to_none(values: np.ndarray) -> list:
    return [None if not np.isfinite(v) else float(v) for v in values]


def per_event_rows(prep: Prepared, objects: Sequence[Sequence[str]], p: np.ndarray) -> list[list]:
    """Rows (episode, event, lead, true, predicted, p_true) of every lead query (the over-time
    ones are ten times as many and scored in the report)."""
    credit, log_p = query_scores(prep, p)
    best = np.argmax(np.where(prep.candidates, p, -np.inf), axis=1)
    rows = []
    for q in np.flatnonzero(prep.lead_queries):
        names = objects[prep.q_episode[q]]
        rows.append([prep.names[prep.q_episode[q]], int(prep.q_event[q]),
                     float(prep.leads[prep.q_lead[q]]), names[prep.true[q]], names[best[q]],
                     float(np.exp(log_p[q]))])
    return rows
