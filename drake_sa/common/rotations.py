"""Rotations and twists as numpy arrays (no Drake types), vectorised over leading axes.

A twist is a (6,) array in Drake's SpatialVelocity order [ωx, ωy, ωz, vx, vy, vz], expressed in
the world frame, with the angular velocity about the moving frame's origin.
"""

from __future__ import annotations

import math

import numpy as np


def axis_angle(M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit axis (..., 3) and angle (...,) in [0, π] of rotations M; the axis is 0 at angle 0.

    The angle is atan2(|s|, c) with s = sin θ·n from the skew part and c = cos θ from the trace,
    which is accurate at 0 and at π (unlike arccos of the trace). Near π the skew part vanishes,
    so there the axis comes from the symmetric part, M + Mᵀ − (tr M − 1)·I = 2(1 − cos θ)·n nᵀ:
    its largest column, normalised, with its sign taken from s.
    """
    M = np.asarray(M, dtype=float)
    s = 0.5 * np.stack([M[..., 2, 1] - M[..., 1, 2],
                        M[..., 0, 2] - M[..., 2, 0],
                        M[..., 1, 0] - M[..., 0, 1]], axis=-1)
    c = 0.5 * (np.trace(M, axis1=-2, axis2=-1) - 1.0)
    sin_angle = np.linalg.norm(s, axis=-1)
    angle = np.arctan2(sin_angle, c)
    safe = np.where(sin_angle > 0.0, sin_angle, 1.0)
    axis = s / safe[..., None]
    near_pi = (c < 0.0) & (sin_angle < 1e-6)
    if np.any(near_pi):
        S = M[near_pi] + np.swapaxes(M[near_pi], -1, -2)
        S = S - (2.0 * c[near_pi])[:, None, None] * np.eye(3)
        column = np.take_along_axis(
            S, np.argmax(np.linalg.norm(S, axis=-2), axis=-1)[:, None, None], axis=-1)[..., 0]
        n = column / np.linalg.norm(column, axis=-1, keepdims=True)
        sign = np.where(np.sum(n * s[near_pi], axis=-1) < 0.0, -1.0, 1.0)
        axis[near_pi] = sign[:, None] * n
    return np.where((sin_angle > 0.0)[..., None] | near_pi[..., None], axis, 0.0), angle


def rotation_angle(R_a: np.ndarray, R_b: np.ndarray) -> np.ndarray:
    """Angle θ ∈ [0, π] of R_aᵀ R_b (broadcasts over leading axes).

    Computed as 2·atan2(|q_xyz|, q_w) of the relative quaternion, which is accurate at 0 and π and
    needs no clipping of an arccos argument.
    """
    R_a = np.asarray(R_a, dtype=float)
    R_b = np.asarray(R_b, dtype=float)
    return axis_angle(np.swapaxes(R_a, -1, -2) @ R_b)[1]


def skew(v: np.ndarray) -> np.ndarray:
    """[v]×, the cross-product matrix of v (..., 3) → (..., 3, 3): [v]×·w = v × w."""
    v = np.asarray(v, dtype=float)
    K = np.zeros(v.shape + (3,))
    K[..., 0, 1], K[..., 0, 2] = -v[..., 2], v[..., 1]
    K[..., 1, 0], K[..., 1, 2] = v[..., 2], -v[..., 0]
    K[..., 2, 0], K[..., 2, 1] = -v[..., 1], v[..., 0]
    return K


def rotation_from_rotvec(phi: np.ndarray) -> np.ndarray:
    """Rodrigues: exp([φ]×) = I + (sin θ/θ)·[φ]× + ((1 − cos θ)/θ²)·[φ]×², θ = |φ|.

    Vectorised: φ (..., 3) → (..., 3, 3). The second coefficient is written ½·(sin(θ/2)/(θ/2))²,
    so both are exact at θ = 0 (1 and ½) and accurate near it.
    """
    phi = np.asarray(phi, dtype=float)
    angle = np.sqrt(np.sum(phi * phi, axis=-1))
    nonzero = angle > 0.0
    safe = np.where(nonzero, angle, 1.0)
    a = np.where(nonzero, np.sin(safe) / safe, 1.0)[..., None, None]
    half = np.where(nonzero, np.sin(0.5 * safe) / (0.5 * safe), 1.0)[..., None, None]
    K = skew(phi)
    return np.eye(3) + a * K + 0.5 * half * half * (K @ K)


def unit(v: np.ndarray) -> np.ndarray:
    """v / |v| for one 3-vector (no checks: the callers know v is not zero)."""
    return v / math.sqrt(float(v @ v))


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a × b of two 3-vectors (np.cross is ~20× slower on one pair)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


def apply_twist(p: np.ndarray, R: np.ndarray, twist: np.ndarray,
                dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Pose after applying the world-frame twist [ω, v] for dt: (p + v·dt, exp([ω]× dt)·R)."""
    twist = np.asarray(twist, dtype=float)
    p_next = np.asarray(p, dtype=float) + twist[3:] * dt
    R_next = rotation_from_rotvec(twist[:3] * dt) @ np.asarray(R, dtype=float)
    return p_next, R_next
