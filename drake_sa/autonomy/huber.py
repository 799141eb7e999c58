"""Huber cost-to-go, one-step cost, Q-values and assistance actions for shared autonomy.

Pure numpy, no Drake types. This is the per-target model of Javdani et al. (2015) as used by their
reference code ("ada_assistance_policy", ``HuberAssistancePolicy``); docs/model.md lists its constants.

Conventions (shared by every caller):

* A pose is ``(p, R)``: position ``p`` (3,) and rotation matrix ``R`` (3, 3), in the world frame.
* Targets are stacked over all goals: ``p_WT`` (T, 3), ``R_WT`` (T, 3, 3), and ``goal_of_target``
  (T,) with integers in ``[0, G)``. Every function is vectorised over the T axis.
* A twist is (6,) in Drake's SpatialVelocity order ``[wx, wy, wz, vx, vy, vz]`` (angular first),
  expressed in the world frame, with the angular velocity taken about the end-effector origin.
  (The reference code orders its twists translation first.)
* Rotations and twists follow :mod:`drake_sa.common.rotations`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from drake_sa.common.rotations import apply_twist, axis_angle


@dataclass(frozen=True)
class HuberParams:
    """Constants of the Huber cost; the defaults are the reference's.

    Translation value V_t(d) = c/(2 delta) d^2 + k d for d <= delta, else (c + k) d - c delta / 2.
    Rotation value   V_r(theta) has the same form with (c_r, delta_r, k_r) and weight w_r.
    The robot's action is -grad V divided by the action costs R_t (translation), R_r (rotation).
    """

    c: float = 2.25  #: translation linear multiplier [1/m]: slope beyond delta is c + k
    delta: float = 0.07  #: translation switch distance [m]; quadratic inside
    k: float = 0.2  #: translation constant slope [1/m]
    c_r: float = 0.20  #: rotation linear multiplier [1/rad]: slope beyond delta_r is c_r + k_r
    delta_r: float = math.pi / 32.0  #: rotation switch angle [rad]
    k_r: float = 0.01  #: rotation constant slope [1/rad]
    w_r: float = 0.07  #: weight of the rotation value relative to translation
    R_t: float = 40.0  #: robot translation action cost
    R_r: float = 0.05  #: robot rotation action cost
    dt_la: float = 0.1  #: look-ahead [s] for the one-step cost and the user's next pose
    ramp_dist: float = 0.02  #: below this distance [m] the translation action ramps to zero
    ramp_angle: float = math.pi / 12.0  #: below this angle [rad] the rotation action ramps to zero

    def __post_init__(self) -> None:
        positive = ("delta", "delta_r", "R_t", "R_r", "dt_la", "ramp_dist", "ramp_angle")
        for name in positive:
            if not getattr(self, name) > 0.0:
                raise ValueError(f"HuberParams.{name} must be > 0, got {getattr(self, name)}")

    @classmethod
    def fix_magnitude(cls) -> HuberParams:
        """The reference's constants when the assisted twist is rescaled to the user's speed.

        Only the Huber shape and R_t change (§2.5); the look-ahead and jitter ramps stay the same.
        """
        return cls(c=1.55, delta=0.11, k=0.2, c_r=0.20, delta_r=math.pi / 72.0, k_r=0.3,
                   w_r=0.20, R_t=14.0, R_r=0.05)


#: The reference's constants for assistance that is always on.
REFERENCE_PARAMS = HuberParams()
#: The reference's constants for the fix-magnitude variant.
FIX_MAGNITUDE_PARAMS = HuberParams.fix_magnitude()


# --------------------------------------------------------------------------------------------
# Scalar Huber shape (elementwise)
# --------------------------------------------------------------------------------------------

def huber_value(d: np.ndarray, c: float, delta: float, k: float) -> np.ndarray:
    """Huber cost-to-go, elementwise: c/(2δ)·d² + k·d if d ≤ δ, else (c + k)·d − c·δ/2.

    Value and slope are both continuous at d = δ (value c·δ/2 + k·δ, slope c + k).
    """
    d = np.asarray(d, dtype=float)
    quadratic = 0.5 * (c / delta) * d * d + k * d
    linear = (c + k) * d - 0.5 * c * delta
    return np.where(d <= delta, quadratic, linear)


def huber_slope(d: np.ndarray, c: float, delta: float, k: float) -> np.ndarray:
    """Derivative of :func:`huber_value` in d: (c/δ)·d + k if d ≤ δ, else c + k."""
    d = np.asarray(d, dtype=float)
    return np.where(d <= delta, (c / delta) * d + k, c + k)


def jitter_ramp(d: np.ndarray, limit: float) -> np.ndarray:
    """The reference's anti-jitter factor min(d/limit, 1): 1 beyond limit, linear to 0 at 0."""
    return np.minimum(np.asarray(d, dtype=float) / limit, 1.0)


# --------------------------------------------------------------------------------------------
# Per-target value, cost, Q, action (vectorised over targets)
# --------------------------------------------------------------------------------------------

def _target_errors(p: np.ndarray, R: np.ndarray, p_WT: np.ndarray, R_WT: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Offsets p − p_T (T, 3), distances d (T,), world rotation-error axes (T, 3), angles θ (T,).

    The rotation error is R_T·Rᵀ, the world-frame rotation that carries R onto R_T; its axis is the
    direction of an angular velocity that reduces θ.
    """
    offset = np.asarray(p, dtype=float)[None, :] - np.asarray(p_WT, dtype=float).reshape(-1, 3)
    distance = np.linalg.norm(offset, axis=-1)
    R_err = np.asarray(R_WT, dtype=float).reshape(-1, 3, 3) @ np.asarray(R, dtype=float).T
    axis, angle = axis_angle(R_err)
    return offset, distance, axis, angle


def target_distances(p: np.ndarray, R: np.ndarray, p_WT: np.ndarray, R_WT: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Distances d = |p − p_T| (T,) and angles θ ∈ [0, π] of Rᵀ R_T (T,) to every target."""
    _, distance, _, angle = _target_errors(p, R, p_WT, R_WT)
    return distance, angle


def _value_from_distances(d: np.ndarray, theta: np.ndarray, params: HuberParams) -> np.ndarray:
    """V = V_t(d) + w_r·V_r(θ)."""
    return (huber_value(d, params.c, params.delta, params.k)
            + params.w_r * huber_value(theta, params.c_r, params.delta_r, params.k_r))


def huber_value_to_targets(p: np.ndarray, R: np.ndarray, p_WT: np.ndarray, R_WT: np.ndarray,
                           params: HuberParams = REFERENCE_PARAMS) -> np.ndarray:
    """Cost-to-go V(x) = V_t(d) + w_r·V_r(θ) to every target, shape (T,)."""
    d, theta = target_distances(p, R, p_WT, R_WT)
    return _value_from_distances(d, theta, params)


def huber_step_cost(p: np.ndarray, R: np.ndarray, p_WT: np.ndarray, R_WT: np.ndarray,
                    params: HuberParams = REFERENCE_PARAMS) -> np.ndarray:
    """One-step cost C(x) at the current pose, shape (T,).

    C = dt_la·(slope_t(d) + w_r·slope_r(θ)): dt_la·(c + k) beyond δ, dt_la·((c/δ)·d + k) inside,
    and the same for rotation times w_r. That is, the cost of one look-ahead step is the value's
    slope times dt_la, as in the reference.
    """
    return _step_cost_from_distances(*target_distances(p, R, p_WT, R_WT), params)


def _step_cost_from_distances(d: np.ndarray, theta: np.ndarray,
                              params: HuberParams) -> np.ndarray:
    slope = (huber_slope(d, params.c, params.delta, params.k)
             + params.w_r * huber_slope(theta, params.c_r, params.delta_r, params.k_r))
    return params.dt_la * slope


def q_values(p: np.ndarray, R: np.ndarray, twist: np.ndarray, p_WT: np.ndarray,
             R_WT: np.ndarray, params: HuberParams = REFERENCE_PARAMS) -> np.ndarray:
    """Q(x, u) = C(x) + V(x′) per target (T,), x′ = pose after the user twist u for dt_la."""
    p_next, R_next = apply_twist(p, R, twist, params.dt_la)
    return (huber_step_cost(p, R, p_WT, R_WT, params)
            + huber_value_to_targets(p_next, R_next, p_WT, R_WT, params))


def assistance_actions(p: np.ndarray, R: np.ndarray, p_WT: np.ndarray, R_WT: np.ndarray,
                       params: HuberParams = REFERENCE_PARAMS,
                       user_twist: np.ndarray | None = None) -> np.ndarray:
    """Robot twist a = −∇V/R toward every target, shape (T, 6) as [ω, v].

    Translation: v = −slope_t(d)·(p − p_T)/d · min(d/ramp_dist, 1) / R_t, i.e. (c + k)/R_t toward
    the target beyond δ and (k + (c/δ)·d)/R_t inside.
    Rotation: ω = w_r·slope_r(θ)·n · min(θ/ramp_angle, 1) / R_r, with n the unit axis of the
    world-frame error rotation R_T·Rᵀ (short way round), so the EE turns toward R_T.

    The min(·/limit, 1) factors are the reference's anti-jitter ramps (2 cm, π/12): they multiply
    the gradient, so inside the ramp the magnitude is the Huber slope times a linear factor; both
    ramps act inside the quadratic zone for translation (2 cm < δ) but straddle δ_r for rotation
    (π/12 > π/32). At d = 0 or θ = 0 the corresponding part is exactly zero (the reference divides
    by zero there).

    The reference evaluates this gradient at the look-ahead pose x′ (after the user's twist for
    dt_la): pass ``user_twist`` to do the same, or leave it None to use (p, R) as given.
    """
    if user_twist is not None:
        p, R = apply_twist(p, R, user_twist, params.dt_la)
    return _actions_from_errors(*_target_errors(p, R, p_WT, R_WT), params)


def _actions_from_errors(offset: np.ndarray, d: np.ndarray, axis: np.ndarray,
                         theta: np.ndarray, params: HuberParams) -> np.ndarray:
    safe_d = np.where(d > 0.0, d, 1.0)
    toward = np.where((d > 0.0)[:, None], -offset / safe_d[:, None], 0.0)
    speed = (huber_slope(d, params.c, params.delta, params.k)
             * jitter_ramp(d, params.ramp_dist) / params.R_t)
    rate = (params.w_r * huber_slope(theta, params.c_r, params.delta_r, params.k_r)
            * jitter_ramp(theta, params.ramp_angle) / params.R_r)
    return np.concatenate([rate[:, None] * axis, speed[:, None] * toward], axis=1)


def evaluate_targets(p: np.ndarray, R: np.ndarray, user_twist: np.ndarray, p_WT: np.ndarray,
                     R_WT: np.ndarray, params: HuberParams = REFERENCE_PARAMS
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """V(x), Q(x, u), Q(x, 0) and the actions at x′ for every target, in two error passes.

    The same numbers as huber_value_to_targets, q_values (with u and with 0) and
    assistance_actions(..., user_twist=u), for the per-tick hot path: Q(x, 0) = C(x) + V(x)
    needs no look-ahead, and V(x′) and the actions share the errors at x′.
    """
    _, d, _, theta = _target_errors(p, R, p_WT, R_WT)
    V = _value_from_distances(d, theta, params)
    C = _step_cost_from_distances(d, theta, params)
    errors_next = _target_errors(*apply_twist(p, R, user_twist, params.dt_la), p_WT, R_WT)
    Q = C + _value_from_distances(errors_next[1], errors_next[3], params)
    return V, Q, C + V, _actions_from_errors(*errors_next, params)


# --------------------------------------------------------------------------------------------
# Aggregation over each goal's targets
# --------------------------------------------------------------------------------------------

def goal_min(values: np.ndarray, goal_of_target: np.ndarray, num_goals: int) -> np.ndarray:
    """min over each goal's targets, shape (G,); +inf for a goal without targets."""
    out = np.full(num_goals, np.inf)
    np.minimum.at(out, np.asarray(goal_of_target, dtype=int), np.asarray(values, dtype=float))
    return out


def goal_argmin(values: np.ndarray, goal_of_target: np.ndarray, num_goals: int) -> np.ndarray:
    """Index (into the T axis) of each goal's minimising target, shape (G,); −1 if it has none.

    Ties go to the lowest target index, like np.argmin in the reference. The reference picks
    this target from V at the current pose x and then uses *that* target's Q(x, u) and action
    (at x′); a goal's Q is therefore not min_t Q_t. Pass V(x) here to reproduce it.
    """
    values = np.asarray(values, dtype=float)
    goals = np.asarray(goal_of_target, dtype=int)
    order = np.lexsort((values, goals))  # by goal, then value; stable, so ties keep index order
    sorted_goals = goals[order]
    is_first = np.ones(order.size, dtype=bool)
    is_first[1:] = sorted_goals[1:] != sorted_goals[:-1]
    out = np.full(num_goals, -1, dtype=int)
    out[sorted_goals[is_first]] = order[is_first]
    return out


def goal_softmin(values: np.ndarray, goal_of_target: np.ndarray, num_goals: int,
                 temperature: float = 1.0) -> np.ndarray:
    """Soft-min −τ·log Σ_{t∈g} exp(−V_t/τ) per goal, shape (G,); +inf for a goal without targets.

    Shifted by the goal's hard min for stability. It is ≤ the hard min (by at most τ·log|T_g|)
    and tends to it as τ → 0.
    """
    values = np.asarray(values, dtype=float)
    goals = np.asarray(goal_of_target, dtype=int)
    lowest = goal_min(values, goals, num_goals)
    total = np.zeros(num_goals)
    np.add.at(total, goals, np.exp(-(values - lowest[goals]) / temperature))
    has_targets = total > 0.0
    log_total = np.log(np.where(has_targets, total, 1.0))
    return np.where(has_targets, lowest - temperature * log_total, np.inf)


def softmin_target_weights(values: np.ndarray, goal_of_target: np.ndarray, num_goals: int,
                           temperature: float = 1.0) -> np.ndarray:
    """Per-target weights exp(−(V_t − softmin_g)/τ), shape (T,), summing to 1 within each goal.

    These are the derivative of the soft-min in each V_t, so Σ_t w_t·a_t per goal is the action
    that goes with the soft-min value.
    """
    values = np.asarray(values, dtype=float)
    goals = np.asarray(goal_of_target, dtype=int)
    soft = goal_softmin(values, goals, num_goals, temperature)
    return np.exp(-(values - soft[goals]) / temperature)
