"""Smoothing per-frame gaze distributions over time into p(g | η0→t): a Kalman and an HMM filter.

Single frames vary wildly (people glance at obstacles, the gripper, other objects), so the paper
smooths them "with a smoothing function like a Kalman filter" (Admoni & Srinivasa 2016). Two filters:

- :class:`KalmanGoalFilter`: the paper's suggestion, one scalar random-walk Kalman filter per goal
  on the per-frame probabilities.
- :class:`HmmGoalFilter`: a discrete Bayes (HMM forward) filter over the goal, with a goal-switch
  hazard as its transition model and a tempered frame likelihood as its observation model.

Both are a frozen dataclass of parameters with pure methods ``initial_state(G)``,
``step(state, observation, dt) -> state`` and ``distribution(state) -> (G,)``. The observation is
the (G,) normalised log distribution returned by :func:`drake_sa.gaze.likelihood.gaze_log_likelihood`,
or ``None`` for a frame without evidence (prediction only). All parameters are explicit fields, so a
fit can optimise them, and every rate is per second, so that to first order the result does not
depend on the frame rate. The default values are our choices: the paper gives none.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Sequence

import numpy as np

from drake_sa.autonomy.belief import cap_and_floor, normalize_log, switch_hazard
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
        variance = state.variance + self.q * dt
        mean = state.mean
        if observation is not None:
            y = np.exp(_check_observation(observation, mean.size))
            if dt > 0.0:  # R = r/dt is infinite at dt = 0: no update
                gain = variance / (variance + self.r / dt)
                mean = mean + gain * (y - mean)
                variance = (1.0 - gain) * variance
        return KalmanState(np.array(mean, dtype=float), np.array(variance, dtype=float))

    def distribution(self, state: KalmanState) -> np.ndarray:
        """p(g | η0→t) = max(m, ε) / Σ max(m, ε)."""
        clipped = np.maximum(state.mean, self.epsilon)
        total = np.sum(clipped)
        if not total > 0.0:  # only with ε = 0 and every mean ≤ 0
            return np.full(state.mean.size, 1.0 / state.mean.size)
        return clipped / total


# ---------------------------------------------------------------------------------------------
# HMM forward filter
# ---------------------------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class HmmGoalFilter:
    """Discrete Bayes (HMM forward) filter over the goal, on probabilities b (G,).

    Predict: the goal switches at ``hazard_rate`` [1/s] to one drawn uniformly,
        b ← e^(−λ·dt)·b + (1 − e^(−λ·dt))/G            (belief.switch_hazard)
    so with no evidence b relaxes to uniform exactly as 1/G + (b0 − 1/G)·e^(−λ·t).
    Update (a frame with evidence, log p(g | I_t) = ℓ):
        b ← normalise(b · exp(ℓ)^(w·dt))                 (in log space)
    where w = ``likelihood_weight`` is the weight per second of evidence. Consecutive 30 Hz frames
    are far from independent (one fixation lasts ~10 frames and the tracker error is correlated),
    so each frame is tempered; making the exponent w·dt makes 30 Hz and 60 Hz give the same
    evidence per second. Finally a floor: b ← cap_and_floor(b, cap=1, floor) (belief.cap_and_floor;
    no cap), so no goal is ever ruled out and the belief can recover after a switch. The floor must
    be ≤ 1/G.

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
        b = switch_hazard(np.asarray(state, dtype=float), self.hazard_rate, dt)
        if observation is not None:
            log_lik = _check_observation(observation, b.size)
            exponent = self.likelihood_weight * dt
            if exponent > 0.0:
                with np.errstate(divide="ignore"):  # a zero entry of b is log 0 = −inf, kept as such
                    b = np.exp(normalize_log(np.log(b) + exponent * log_lik))
        return cap_and_floor(b, cap=1.0, floor=self.floor)

    def distribution(self, state: np.ndarray) -> np.ndarray:
        """p(g | η0→t) = b (the state is the belief)."""
        return np.array(state, dtype=float)


# ---------------------------------------------------------------------------------------------
# Running a filter over a sequence
# ---------------------------------------------------------------------------------------------

def run_filter(goal_filter: KalmanGoalFilter | HmmGoalFilter, num_goals: int,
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
