"""From the eyes' state to the tracker's sample: the true gaze ray, then the tracker's noise.

The fixation point and the gaze direction in the head (world camera) frame H, and the eye
tracker's errors on it: a per-trial bias, per-sample noise, low-confidence samples and blinks
(Pupil Core's figures; see :class:`~drake_sa.humans.eye_params.GazeUserParams`).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from drake_sa.common.rotations import rotation_from_rotvec, unit
from drake_sa.common.seeding import random_stream
from drake_sa.humans.eye_params import DEFAULT_PARAMS, GazeLabel, GazeUserParams
from drake_sa.humans.eye_state import GazeState


@dataclasses.dataclass(frozen=True)
class GazeTargets:
    """Where the things the eyes may look at are, in the world frame, now.

    Attributes:
        objects_W: (N, 3) object centres (the goal is one of them).
        end_effector_W: (3,) the gripper.
        robot_W: (M, 3) points on the arm (e.g. the elbow and wrist), M ≥ 1.
        table_center_W: (3,) the centre of the table region the eyes may wander over.
        table_half_extents: (2,) its half sizes along world x and y [m].
    """

    objects_W: np.ndarray
    end_effector_W: np.ndarray
    robot_W: np.ndarray
    table_center_W: np.ndarray
    table_half_extents: np.ndarray


def _target_point(kind: int, index: int, offset, u, targets: GazeTargets,
                  params: GazeUserParams) -> np.ndarray:
    offset = np.asarray(offset)
    if kind in (GazeLabel.GOAL, GazeLabel.OTHER_OBJECT):
        return (np.asarray(targets.objects_W, dtype=float).reshape(-1, 3)[index]
                + params.object_fixation_spread_m * offset)
    if kind == GazeLabel.END_EFFECTOR:
        return (np.asarray(targets.end_effector_W, dtype=float)
                + params.object_fixation_spread_m * offset)
    if kind == GazeLabel.TABLE:
        half = np.asarray(targets.table_half_extents, dtype=float)
        return np.asarray(targets.table_center_W, dtype=float) + np.array(
            [(2.0 * u[0] - 1.0) * half[0], (2.0 * u[1] - 1.0) * half[1], 0.0])
    robot = np.asarray(targets.robot_W, dtype=float).reshape(-1, 3)
    point = robot[min(int(u[2] * len(robot)), len(robot) - 1)]
    return point + params.robot_fixation_spread_m * offset


def fixation_point_W(state: GazeState, targets: GazeTargets,
                     params: GazeUserParams = DEFAULT_PARAMS, previous: bool = False
                     ) -> np.ndarray:
    """The 3D point (3,) the current (or the previous) fixation is on."""
    if previous:
        return _target_point(state.prev_kind, state.prev_index, state.prev_offset, state.prev_u,
                             targets, params)
    return _target_point(state.kind, state.index, state.offset, state.u, targets, params)


def _direction_H(p_W: np.ndarray, X_WH: np.ndarray) -> np.ndarray:
    """Unit direction from H's origin to p_W, in H."""
    X_WH = np.asarray(X_WH, dtype=float)
    return unit((p_W - X_WH[:3, 3]) @ X_WH[:3, :3])


def _slerp(a: np.ndarray, b: np.ndarray, s: float) -> np.ndarray:
    angle = math.acos(min(max(float(a @ b), -1.0), 1.0))
    if angle < 1e-9:
        return b
    return unit((math.sin((1 - s) * angle) * a + math.sin(s * angle) * b) / math.sin(angle))


def true_gaze_direction_H(state: GazeState, targets: GazeTargets, X_WH: np.ndarray,
                          params: GazeUserParams = DEFAULT_PARAMS) -> np.ndarray:
    """Where the eyes really point (3,), unit, head frame, with no tracker error.

    During a saccade the direction turns from the previous fixation point to the new one on a
    minimum-jerk profile (10τ³ − 15τ⁴ + 6τ⁵, τ the fraction of the saccade).
    """
    d = _direction_H(fixation_point_W(state, targets, params), X_WH)
    if not state.in_saccade:
        return d
    d_prev = _direction_H(fixation_point_W(state, targets, params, previous=True), X_WH)
    span = state.saccade_end - state.saccade_start
    tau = min(max((state.t - state.saccade_start) / span, 0.0), 1.0) if span > 0 else 1.0
    return _slerp(d_prev, d, tau * tau * tau * (10.0 + tau * (-15.0 + 6.0 * tau)))


def apply_tracker_offset(state: GazeState, direction_H: np.ndarray) -> np.ndarray:
    """``direction_H`` turned by the trial's constant tracker offset (about the head's x, y)."""
    return rotation_from_rotvec((state.bias_x, state.bias_y, 0.0)) @ direction_H


def _tangent_rotate(d: np.ndarray, a: float, b: float) -> np.ndarray:
    """Unit d turned by the small angles a, b [rad] along two unit tangents e1, e2 of d."""
    x, y, z = (float(c) for c in d)
    # e1 = unit(d × h), h = x̂ unless d is near x̂ (then ŷ); e2 = d × e1.
    if abs(x) < 0.9:
        e1 = (0.0, z, -y)
    else:
        e1 = (-z, 0.0, x)
    norm = math.sqrt(e1[0] * e1[0] + e1[1] * e1[1] + e1[2] * e1[2])
    e1 = (e1[0] / norm, e1[1] / norm, e1[2] / norm)
    e2 = (y * e1[2] - z * e1[1], z * e1[0] - x * e1[2], x * e1[1] - y * e1[0])
    rotvec = (e2[0] * a - e1[0] * b, e2[1] * a - e1[1] * b, e2[2] * a - e1[2] * b)
    return rotation_from_rotvec(rotvec) @ np.array([x, y, z])


def sample_stream(seed: int, frame: int) -> np.random.Generator:
    """The generator for :func:`gaze_sample` at tracker frame ``frame``: ``gaze/sample/<frame>``."""
    return random_stream(seed, f"gaze/sample/{int(frame)}")


def gaze_sample(state: GazeState, targets: GazeTargets, X_WH: np.ndarray,
                rng: np.random.Generator, params: GazeUserParams = DEFAULT_PARAMS
                ) -> tuple[np.ndarray, float, GazeLabel]:
    """What the tracker reports now: (direction_H (3,) unit, confidence, label).

    The true direction (:func:`true_gaze_direction_H`) is turned by the trial's constant offset
    (a rotation about the head's x and y axes, RMS ``tracker_bias_deg``), then by white noise
    along two tangents (RMS total ``tracker_noise_deg``). Confidence is 0 during a blink; else,
    with probability ``low_confidence_share``, uniform in [0, threshold); else uniform in
    [good_confidence_min, 1]. Blink and low-confidence samples get ``low_confidence_noise_deg``
    more error. During a saccade the tracker follows the moving eye with normal confidence
    (Pupil does: it is its fixation detector, not the gaze stream, that drops saccades); the
    label is then SACCADE. ``rng`` always makes the same six draws.
    """
    u = rng.random(2)
    n = rng.standard_normal(4)
    d = true_gaze_direction_H(state, targets, X_WH, params)
    d = apply_tracker_offset(state, d)
    scale = math.radians(params.tracker_noise_deg) / math.sqrt(2.0)
    d = _tangent_rotate(d, float(n[0]) * scale, float(n[1]) * scale)
    low = u[0] < params.low_confidence_share
    if state.blinking:
        confidence = 0.0
    elif low:
        confidence = float(u[1] * params.low_confidence_threshold)
    else:
        confidence = float(params.good_confidence_min + (1.0 - params.good_confidence_min) * u[1])
    if state.blinking or low:
        scale = math.radians(params.low_confidence_noise_deg) / math.sqrt(2.0)
        d = _tangent_rotate(d, float(n[2]) * scale, float(n[3]) * scale)
    return d, confidence, state.label()
