"""Smoothing per-frame gaze distributions over time into p(g | η0→t): a Kalman and an HMM filter.

Single frames vary wildly (people glance at obstacles, the gripper, other objects), so the paper
smooths them "with a smoothing function like a Kalman filter" (Admoni & Srinivasa 2016). Two filters:

- :class:`KalmanGoalFilter`: the paper's suggestion, one scalar random-walk Kalman filter per goal
  on the per-frame probabilities.
- :class:`HmmGoalFilter`: a discrete Bayes (HMM forward) filter over the goal, with a goal-switch
  hazard as its transition model and a tempered frame likelihood as its observation model.

- :class:`LastFrameFilter`: no smoothing, the last frame with evidence (the reference the
  others are scored against).

Each is a frozen dataclass of parameters with pure methods ``initial_state(G)``,
``step(state, observation, dt) -> state`` and ``distribution(state) -> (G,)``. The observation is
the (G,) normalised log distribution returned by :func:`drake_sa.gaze.likelihood.gaze_log_likelihood`,
or ``None`` for a frame without evidence (prediction only). All parameters are explicit fields, so a
fit can optimise them, and every rate is per second, so that to first order the result does not
depend on the frame rate. The default values are our choices: the paper gives none.

The arithmetic of a step is in small functions vectorised over leading batch axes
(:func:`kalman_gain_step`, :func:`kalman_mean_step`, :func:`kalman_distribution`,
:func:`hmm_step`), so that a live system stepping one frame and the replay of a recorded episode,
all its samples and episodes at once, run the same formulas. For a whole time axis the linear
recurrences also come blocked (:func:`affine_scan`, :func:`kalman_gains`): ~2√T Python steps
instead of T, the same sums in another order (equal to rounding).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np

from drake_sa.common.modes import Mode


class FilterKind(Mode):
    """The smoothing of per-frame gaze distributions over time."""

    #: The paper's: a Kalman filter per goal probability (:class:`KalmanGoalFilter`).
    KALMAN = "kalman"
    #: A discrete Bayes (HMM forward) filter with a goal-switch hazard (:class:`HmmGoalFilter`).
    HMM = "hmm"
    #: Soft dwell votes forgotten at two time scales (:mod:`drake_sa.gaze.attention`), fitted on
    #: real people's grasps.
    ATTENTION = "attention"
    #: No smoothing: the last frame with evidence (:class:`LastFrameFilter`).
    LAST_FRAME = "last_frame"
    #: A Bayes filter with each fixation as evidence, per-object fixation rates relative to
    #: elsewhere (:mod:`drake_sa.gaze.fixation_bayes`).
    FIXATION_BAYES = "fixation_bayes"
    #: The share of the attention votes so far, no forgetting (aggregate gaze, IROS 2021):
    #: :func:`drake_sa.gaze.attention.aggregate_params`.
    AGGREGATE = "aggregate"


#: The filters on the attention model's votes, at its fitted σ by default.
VOTE_FILTERS = (FilterKind.ATTENTION, FilterKind.FIXATION_BAYES, FilterKind.AGGREGATE)


def _check_dt(dt: float) -> None:
    if not (np.isfinite(dt) and dt >= 0.0):
        raise ValueError(f"dt must be finite and >= 0, got {dt}")


def _check_observation(observation: np.ndarray, num_goals: int) -> np.ndarray:
    observation = np.asarray(observation, dtype=float)
    if observation.shape != (num_goals,):
        raise ValueError(f"observation must have shape ({num_goals},), got {observation.shape}")
    return observation


# ---------------------------------------------------------------------------------------------
# Kalman filter (the paper's smoothing)
# ---------------------------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class KalmanState:
    """Per-goal posterior means m (G,) and variances P (G,) of the filtered probabilities."""

    mean: np.ndarray
    variance: np.ndarray


@dataclasses.dataclass(frozen=True)
class KalmanGoalFilter:
    """One scalar random-walk Kalman filter per goal on the per-frame probabilities y_i = p(g_i | I_t).

    Model, per goal i (continuous time, sampled every dt):
        x_i(t + dt) = x_i(t) + w,  w ~ N(0, Q),  Q = q·dt          (random walk, q per second)
        y_i        = x_i + v,      v ~ N(0, R),  R = r/dt          (frame measurement)
    Predict: P ← P + Q. Update (if the frame has evidence): k = P/(P + R), m ← m + k·(y − m),
    P ← (1 − k)·P. A frame without evidence (None) only predicts: the variance grows, the mean stays.
    Output: max(m, ε) normalised to sum 1.

    r is a noise *density* [prob²·s]: a frame of length dt has variance r/dt (30·r at 30 Hz). This
    is what makes the filter frame-rate independent: twice the frames per second, each twice as
    noisy, carry the same information per second. (With a fixed per-frame variance, the tracking
    time constant would shrink as √dt.) In the continuous limit (Kalman–Bucy) the steady-state
    posterior variance is √(q·r) and a constant observation is tracked as a first-order lag with
    time constant τ = √(r/q).

    Defaults (ours): r = 0.003 (per-frame standard deviation √(30·0.003) = 0.30 at 30 Hz, the order
    of the frame-to-frame scatter of p(g_i | I_t) ∈ [0, 1]) and q = 0.005 /s, giving
    τ = √(0.003/0.005) = 0.775 s (the discrete steady-state gain at 30 Hz is k = 0.0421, so a
    constant observation is approached as (1 − k)^n, time constant −dt/ln(1 − k) = 0.775 s; at
    60 Hz k = 0.0213, again 0.775 s). ε = 0.01 so that gaze alone never vetoes a goal in
    the product fusion. The initial variance defaults to the steady-state √(q·r), so the filter
    tracks with the same time constant from its first frame.

    All goals share the same variance sequence (it does not depend on the data), so with means that
    start at 1/G and observations that sum to 1 the means always sum to 1 and stay in [0, 1].
    """

    q: float = 0.005
    r: float = 0.003
    epsilon: float = 0.01
    initial_variance: float | None = None

    def __post_init__(self) -> None:
        if not (self.q > 0.0 and self.r > 0.0):
            raise ValueError(f"q and r must be positive, got q={self.q}, r={self.r}")
        if not self.epsilon >= 0.0:
            raise ValueError(f"epsilon must be >= 0, got {self.epsilon}")
        if self.initial_variance is not None and not self.initial_variance > 0.0:
            raise ValueError(f"initial_variance must be positive, got {self.initial_variance}")

    @property
    def time_constant(self) -> float:
        """τ = √(r/q) [s], the continuous-limit time constant of tracking a constant observation."""
        return math.sqrt(self.r / self.q)

    def initial_state(self, num_goals: int) -> KalmanState:
        """Means 1/G, variances ``initial_variance`` (default √(q·r), the steady state)."""
        p0 = math.sqrt(self.q * self.r) if self.initial_variance is None else self.initial_variance
        return KalmanState(np.full(num_goals, 1.0 / num_goals), np.full(num_goals, p0))

    def step(self, state: KalmanState, observation: np.ndarray | None, dt: float) -> KalmanState:
        """Predict over dt (P ← P + q·dt), then update with y = exp(observation) unless it is None."""
        _check_dt(dt)
        mean = state.mean
        y = mean if observation is None else np.exp(_check_observation(observation, mean.size))
        gain, variance = kalman_gain_step(state.variance, dt, observation is not None, self.q,
                                          self.r)
        return KalmanState(np.array(kalman_mean_step(mean, gain, y), dtype=float),
                           np.array(variance, dtype=float))

    def distribution(self, state: KalmanState) -> np.ndarray:
        """p(g | η0→t) = max(m, ε) / Σ max(m, ε)."""
        return kalman_distribution(state.mean, self.epsilon)


def kalman_gain_step(variance: np.ndarray, dt: np.ndarray | float, evidence: np.ndarray | bool,
                     q: float, r: float) -> tuple[np.ndarray, np.ndarray]:
    """One step of the variance, (gain, variance after), elementwise over any shape.

    Predict P ← P + q·dt; with evidence (and dt > 0: R = r/dt is infinite at dt = 0) the gain is
    k = P/(P + R) and P ← (1 − k)·P; without, k = 0, so the same formulas leave P predicted only.
    """
    variance = variance + q * dt
    dt = np.asarray(dt, dtype=float)
    update = np.asarray(evidence) & (dt > 0.0)
    gain = np.where(update, variance / (variance + r / np.where(dt > 0.0, dt, 1.0)), 0.0)
    return gain, (1.0 - gain) * variance


def kalman_mean_step(mean: np.ndarray, gain: np.ndarray, y: np.ndarray) -> np.ndarray:
    """m ← m + k·(y − m) (..., G); ``gain`` broadcasts against the means (a gain of 0 keeps m)."""
    return mean + gain * (y - mean)


def kalman_distribution(mean: np.ndarray, epsilon: float, exists: np.ndarray | None = None,
                        ) -> np.ndarray:
    """p (..., G) = max(m, ε)/Σ max(m, ε) over the goals that exist (``exists``, default all; 0
    elsewhere); uniform over them where the sum is not positive (only with ε = 0)."""
    clipped = np.maximum(mean, epsilon)
    chosen = np.ones(clipped.shape, dtype=bool) if exists is None else np.broadcast_to(
        exists, clipped.shape)
    clipped = clipped if exists is None else np.where(chosen, clipped, 0.0)
    total = clipped.sum(axis=-1, keepdims=True)
    uniform = chosen / chosen.sum(axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(total > 0.0, clipped / total, uniform)


def kalman_gains(dt: np.ndarray, evidence: np.ndarray, variance: np.ndarray, q: float, r: float,
                 blocked: bool) -> tuple[np.ndarray, np.ndarray]:
    """The Kalman gains (B, T) along a time axis and the variance after it, from ``variance`` (B,).

    The variance does not depend on the observations, only on dt and which samples are evidence,
    so a whole axis is computed before the means. Stepwise, :func:`kalman_gain_step` per sample.
    Blocked, each sample is a Möbius map of the variance, v ← v·R/(v + R) after the predict; each
    block's maps are composed (2×2 matrices, rescaled as they go) to carry the variance to the
    next block's start, and each block then steps from its own start with the stepwise formulas.
    """
    num_b, num_t = dt.shape
    if not blocked:
        gains = np.empty((num_b, num_t))
        for k in range(num_t):
            gains[:, k], variance = kalman_gain_step(variance, dt[:, k], evidence[:, k], q, r)
        return gains, variance
    blocks, steps = _block_shape(num_t)
    dt_b = _pad_blocks(dt, blocks, steps, 0.0)
    ok_b = _pad_blocks(evidence, blocks, steps, False)
    m = np.broadcast_to(np.eye(2), (num_b, blocks, 2, 2)).copy()
    for k in range(steps):
        h = dt_b[:, :, k]
        update = ok_b[:, :, k] & (h > 0.0)
        noise = r / np.where(h > 0.0, h, 1.0)
        step = np.zeros((num_b, blocks, 2, 2))        # [[1, q·dt], [0, 1]], then the update
        step[..., 0, 0] = np.where(update, noise, 1.0)
        step[..., 0, 1] = np.where(update, noise, 1.0) * q * h
        step[..., 1, 0] = np.where(update, 1.0, 0.0)
        step[..., 1, 1] = np.where(update, q * h + noise, 1.0)
        m = step @ m
        m = m / np.max(np.abs(m), axis=(-2, -1), keepdims=True)
    starts = np.empty((num_b, blocks))
    for b in range(blocks):
        starts[:, b] = variance
        variance = ((m[:, b, 0, 0] * variance + m[:, b, 0, 1])
                    / (m[:, b, 1, 0] * variance + m[:, b, 1, 1]))
    v = starts
    gains = np.empty((num_b, blocks, steps))
    for k in range(steps):
        gains[:, :, k], v = kalman_gain_step(v, dt_b[:, :, k], ok_b[:, :, k], q, r)
    return gains.reshape(num_b, -1)[:, :num_t], variance


def kalman_means(gains: np.ndarray, y: np.ndarray, mean: np.ndarray, blocked: bool,
                 ) -> tuple[np.ndarray, np.ndarray]:
    """The means (B, T, G) after each sample from ``mean`` (B, G), given the gains (B, T) and the
    frames' probabilities y (B, T, G); and the last. Blocked: m ← (1 − k)·m + k·y is affine."""
    if blocked:
        return affine_scan(1.0 - gains, gains[..., None] * y, mean, True)
    means = np.empty(y.shape)
    for k in range(y.shape[1]):
        mean = kalman_mean_step(mean, gains[:, k, None], y[:, k])
        means[:, k] = mean
    return means, mean


# ---------------------------------------------------------------------------------------------
# HMM forward filter
# ---------------------------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class HmmGoalFilter:
    """Discrete Bayes (HMM forward) filter over the goal, on probabilities b (G,).

    Predict: the goal switches at ``hazard_rate`` [1/s] to one drawn uniformly,
        b ← e^(−λ·dt)·b + (1 − e^(−λ·dt))/G            (as belief.switch_hazard)
    so with no evidence b relaxes to uniform exactly as 1/G + (b0 − 1/G)·e^(−λ·t).
    Update (a frame with evidence, log p(g | I_t) = ℓ):
        b ← normalise(b · exp(ℓ)^(w·dt))                 (in log space)
    where w = ``likelihood_weight`` is the weight per second of evidence. Consecutive 30 Hz frames
    are far from independent (one fixation lasts ~10 frames and the tracker error is correlated),
    so each frame is tempered; making the exponent w·dt makes 30 Hz and 60 Hz give the same
    evidence per second. Finally a floor (belief.cap_and_floor's, without its cap), so no goal is
    ever ruled out and the belief can recover after a switch. The floor must be ≤ 1/G. The
    arithmetic of a step is :func:`hmm_step`.

    Defaults (ours), for a reference scene of 4 objects where the fixated one is at the gaze point
    and the three others are each 10° away (10 cm apart at ~57 cm) with σ = 2.5°, so each other
    object is at d = 4σ and a frame's log-likelihood ratio fixated : other is 4:
      - w = 1.0 /s: one second of steady fixation adds w·1 s·4 = 4 nats of log odds against each
        other object; from uniform, p = e⁴/(e⁴ + 3) = 0.948 without the hazard, and 0.90 after 1 s at
        30 Hz with the hazard below (0.906; 0.95 at σ = 2° and 0.86 at σ = 3°, where d = 5σ and
        3.33σ; 0.96 at d = 6σ).
        The default scene's objects are ≥ 0.2 m apart, so the margin is usually larger.
      - hazard_rate λ = 0.25 /s: a goal switch about once every 4 s (the length of a phase of a
        trial); without evidence (blinks, gaze on the robot) the deviation from uniform halves in
        ln 2/λ = 2.8 s, so a 300 ms blink loses ~7% of it.
      - floor = 0.01: gaze alone never vetoes a goal in the product fusion.
    Under endless constant evidence the hazard balances the evidence at a fixed point below 1
    (0.957 in the reference scene), so the hazard also acts as a soft cap.
    """

    hazard_rate: float = 0.25
    likelihood_weight: float = 1.0
    floor: float = 0.01

    def __post_init__(self) -> None:
        if not self.hazard_rate >= 0.0:
            raise ValueError(f"hazard_rate must be >= 0, got {self.hazard_rate}")
        if not self.likelihood_weight >= 0.0:
            raise ValueError(f"likelihood_weight must be >= 0, got {self.likelihood_weight}")
        if not 0.0 <= self.floor <= 1.0:
            raise ValueError(f"floor must be in [0, 1], got {self.floor}")

    def initial_state(self, num_goals: int) -> np.ndarray:
        """The uniform belief 1/G."""
        return np.full(num_goals, 1.0 / num_goals)

    def step(self, state: np.ndarray, observation: np.ndarray | None, dt: float) -> np.ndarray:
        """Predict with the switch hazard over dt, then update with exponent w·dt unless None."""
        _check_dt(dt)
        b = np.asarray(state, dtype=float)
        if not self.floor <= 1.0 / b.size:
            raise ValueError(f"floor must be in [0, 1/G] = [0, {1.0 / b.size}], got {self.floor}")
        keep = math.exp(-self.hazard_rate * dt)
        evidence = 0.0
        if observation is not None and self.likelihood_weight * dt > 0.0:
            evidence = hmm_evidence(_check_observation(observation, b.size), dt,
                                    self.likelihood_weight)
        return hmm_step(b, keep, (1.0 - keep) / b.size, evidence, self.floor)

    def distribution(self, state: np.ndarray) -> np.ndarray:
        """p(g | η0→t) = b (the state is the belief)."""
        return np.array(state, dtype=float)


def hmm_evidence(log_lik: np.ndarray, dt: np.ndarray | float, likelihood_weight: float,
                 usable: np.ndarray | bool = True, exists: np.ndarray | None = None,
                 ) -> np.ndarray:
    """The tempered log-likelihood w·dt·ℓ (..., G) of frames ℓ (..., G) of duration dt (...,):
    0 for a frame that is not evidence (``usable`` (...,) False, or w·dt = 0) and for a goal
    that does not exist (``exists``, default all), whose ℓ is −inf."""
    exponent = likelihood_weight * np.asarray(dt, dtype=float)
    weight = np.where(np.asarray(usable) & (exponent > 0.0), exponent, 0.0)
    return weight[..., None] * (log_lik if exists is None else np.where(exists, log_lik, 0.0))


def hmm_step(belief: np.ndarray, keep: np.ndarray | float, reset: np.ndarray | float,
             evidence: np.ndarray | float, floor: float, exists: np.ndarray | None = None,
             ) -> np.ndarray:
    """One HMM step on beliefs (..., G): the switch hazard b ← keep·b + reset (keep = e^(−λ·dt),
    reset = (1 − keep)/G), the tempered evidence b ← normalise(b·e^evidence) (0: none), then
    the floor b ← floor + (1 − G·floor)·(b − floor)₊/Σ(b − floor)₊ (uniform if nothing is above
    it). Goals that do not exist (``exists`` False, default none) stay at 0 and are not counted
    in G. A zero belief is log 0 = −inf, kept as such."""
    b = keep * belief + reset
    with np.errstate(divide="ignore", invalid="ignore"):
        log_b = np.log(b) + evidence
        if exists is not None:
            log_b = np.where(exists, log_b, -np.inf)
        b = np.exp(log_b - log_b.max(axis=-1, keepdims=True))
        b = b / b.sum(axis=-1, keepdims=True)
        if floor > 0.0:
            count = b.shape[-1] if exists is None else exists.sum(axis=-1, keepdims=True)
            above = np.maximum(b - floor, 0.0)
            if exists is not None:
                above = np.where(exists, above, 0.0)
            total = above.sum(axis=-1, keepdims=True)
            b = np.where(total > 0.0, floor + (1.0 - count * floor) * above / total, 1.0 / count)
            if exists is not None:
                b = np.where(exists, b, 0.0)
    return b


# ---------------------------------------------------------------------------------------------
# No smoothing
# ---------------------------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class LastFrameFilter:
    """The distribution of the last frame with evidence (uniform before any): what a filter's
    smoothing is measured against. The state is that frame's log distribution."""

    def initial_state(self, num_goals: int) -> np.ndarray:
        """log 1/G for each goal."""
        return np.full(num_goals, -math.log(num_goals))

    def step(self, state: np.ndarray, observation: np.ndarray | None, dt: float) -> np.ndarray:
        """The new frame's log distribution, or the old one for a frame without evidence."""
        _check_dt(dt)
        if observation is None:
            return np.array(state, dtype=float)
        return _check_observation(observation, np.size(state)).copy()

    def distribution(self, state: np.ndarray) -> np.ndarray:
        """exp of the state."""
        return np.exp(state)


def last_evidence_index(evidence: np.ndarray) -> np.ndarray:
    """Per sample (..., T), the index of the last sample at or before it that is evidence
    (``evidence`` (..., T) bool), −1 before the first: the last-frame filter without stepping."""
    index = np.arange(evidence.shape[-1])
    return np.maximum.accumulate(np.where(evidence, index, -1), axis=-1)


# ---------------------------------------------------------------------------------------------
# Linear recurrences along a time axis
# ---------------------------------------------------------------------------------------------

def _block_shape(num_t: int) -> tuple[int, int]:
    """(blocks, steps per block) for num_t samples: both about √num_t."""
    steps = math.isqrt(max(num_t - 1, 0)) + 1
    return -(-num_t // steps), steps


def _pad_blocks(values: np.ndarray, blocks: int, steps: int, fill: float) -> np.ndarray:
    """(B, T, ...) → (B, blocks, steps, ...), padded at the end with ``fill``."""
    pad = [(0, 0), (0, blocks * steps - values.shape[1])] + [(0, 0)] * (values.ndim - 2)
    padded = np.pad(values, pad, constant_values=fill)
    return padded.reshape((values.shape[0], blocks, steps) + values.shape[2:])


def affine_scan(keep: np.ndarray, add: np.ndarray, x: np.ndarray, blocked: bool,
                ) -> tuple[np.ndarray, np.ndarray]:
    """x_k = x_(k−1)·keep_k + add_k along axis 1, from x (B, G): (every x_k (B, T, G), the last).

    ``keep`` (B, T) applies to every column of x. Stepwise, one sample at a time; blocked, the
    axis is cut into ~√T blocks stepped side by side from 0, each carrying the product of its
    keeps, and joined by their carries: ~2√T Python steps instead of T, the same sums in another
    order.
    """
    num_b, num_t = keep.shape
    if not blocked:
        out = np.empty(add.shape)
        for k in range(num_t):
            x = x * keep[:, k, None] + add[:, k]
            out[:, k] = x
        return out, x
    blocks, steps = _block_shape(num_t)
    keep_b = _pad_blocks(keep, blocks, steps, 1.0)             # padding: the identity step
    add_b = _pad_blocks(add, blocks, steps, 0.0)
    local = np.zeros((num_b, blocks) + x.shape[1:])              # each block from 0 ...
    factor = np.ones((num_b, blocks))                            # ... and what its carry gets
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
    return full.reshape((num_b, blocks * steps) + x.shape[1:])[:, :num_t], x


# ---------------------------------------------------------------------------------------------
# Running a filter over a sequence
# ---------------------------------------------------------------------------------------------

def run_filter(goal_filter: KalmanGoalFilter | HmmGoalFilter | LastFrameFilter, num_goals: int,
               observations: Sequence[np.ndarray | None], dts: float | Sequence[float]) -> np.ndarray:
    """Distributions (T, G) after each of the T steps, from ``initial_state(num_goals)``.

    ``dts`` is one dt for every step or a sequence of T (the time since the previous frame).
    """
    dts = np.broadcast_to(np.asarray(dts, dtype=float), (len(observations),))
    state = goal_filter.initial_state(num_goals)
    out = np.empty((len(observations), num_goals))
    for k, (observation, dt) in enumerate(zip(observations, dts)):
        state = goal_filter.step(state, observation, float(dt))
        out[k] = goal_filter.distribution(state)
    return out
