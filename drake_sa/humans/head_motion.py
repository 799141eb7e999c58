"""The user's head: seated beside the robot, looking at the table, moving a little (pure numpy).

The head frame H is the world camera's (+z forward, +x right, +y down); its pose is a base pose
looking at the table plus small seeded sinusoidal motion.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from drake_sa.common.rotations import cross, rotation_from_rotvec, unit
from drake_sa.common.seeding import random_stream
from drake_sa.humans.eye_params import DEFAULT_PARAMS, GazeUserParams


def look_at(eye, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """X_WC (4×4) of a camera at ``eye`` looking at ``target``: +z forward, +x right, +y down
    (Drake's RgbdSensor convention), with the image's up as close to ``up`` as possible."""
    eye = np.asarray(eye, dtype=float)
    z = unit(np.asarray(target, dtype=float) - eye)
    x = cross(z, np.asarray(up, dtype=float))
    if math.sqrt(float(x @ x)) < 1e-9:
        raise ValueError("look_at: the view direction is parallel to up")
    x = unit(x)
    y = cross(z, x)
    X = np.eye(4)
    X[:3, :3] = np.column_stack([x, y, z])
    X[:3, 3] = eye
    return X


def base_head_pose(params: GazeUserParams = DEFAULT_PARAMS) -> np.ndarray:
    """The head (world camera) at rest: at ``head_position_W`` looking at ``head_target_W``."""
    return _base_head_pose(tuple(params.head_position_W), tuple(params.head_target_W)).copy()


@functools.lru_cache(maxsize=16)
def _base_head_pose(position, target) -> np.ndarray:
    return look_at(position, target)


@functools.lru_cache(maxsize=128)
def _head_sinusoids(seed: int, num: int, min_period: float, max_period: float):
    """(6, num) frequencies [Hz], phases [rad] and weights (each row sums to 1) from
    ``gaze/head``: rows are the rotation vector (x, y, z) then the translation (x, y, z)."""
    rng = random_stream(seed, "gaze/head")
    frequency = 1.0 / rng.uniform(min_period, max_period, (6, num))
    phase = rng.uniform(0.0, 2.0 * math.pi, (6, num))
    weight = rng.uniform(0.5, 1.0, (6, num))
    return frequency, phase, weight / weight.sum(axis=1, keepdims=True)


def head_motion(t: float, params: GazeUserParams = DEFAULT_PARAMS, seed: int = 0
                ) -> tuple[np.ndarray, np.ndarray]:
    """(rotation vector [rad], translation [m]) of the head about its rest pose, head frame."""
    frequency, phase, weight = _head_sinusoids(seed, params.head_num_sinusoids,
                                               params.head_min_period_s,
                                               params.head_max_period_s)
    m = np.sum(weight * np.sin(2.0 * math.pi * frequency * t + phase), axis=1)  # in [−1, 1]
    return (m[:3] * math.radians(params.head_rotation_amplitude_deg),
            m[3:] * params.head_translation_amplitude_m)


def head_pose(t: float, params: GazeUserParams = DEFAULT_PARAMS,
              base_X_WH: np.ndarray | None = None, seed: int = 0) -> np.ndarray:
    """X_WH (4×4) at time t: the rest pose (default :func:`base_head_pose`) moved by
    :func:`head_motion` in the head frame. A deterministic function of (t, seed)."""
    base = (_base_head_pose(tuple(params.head_position_W), tuple(params.head_target_W))
            if base_X_WH is None else np.asarray(base_X_WH, dtype=float))
    rotvec, translation = head_motion(t, params, seed)
    X_BH = np.eye(4)
    X_BH[:3, :3] = rotation_from_rotvec(rotvec)
    X_BH[:3, 3] = translation
    return base @ X_BH
