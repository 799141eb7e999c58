"""The hand's collision geometry as support functions, to keep it above the table (pure numpy).

The protection zone of the station (``robot.table_clearance``): the commanded pose of the end
effector E is lifted until the lowest point of the hand's collision shapes is that far above
the table top, as the virtual walls of a Kinova arm's firmware keep the hand out of a region.
Without it a user who drives the hand down presses it into the table until the servo lags
far enough for the following-error guard to restart it (28-373 N in an hour of random use),
and the drag of the fingers along the top winds the wrist's joints past their speed limits.

Each shape is described in E by a centre ``c``, up to three half-extent vectors ``H`` (a box's
half axes, a capsule's or cylinder's half segment), a sphere radius ``r`` (a capsule's, a
sphere's) and a disc (normal ``u``, radius ``d``: a cylinder's end faces). Its support along a
unit direction n is ``c·n + Σ|H_k·n| + r + d·sqrt(1 − (u·n)²)``, exact for each of those shapes.
"""

from __future__ import annotations

import dataclasses

import numpy as np


@dataclasses.dataclass(frozen=True)
class HandHull:
    """N convex collision shapes of the hand, in the end-effector frame E."""

    c_E: np.ndarray   # (N, 3) centres
    H_E: np.ndarray   # (N, 3, 3) half-extent vectors (rows; zero rows unused)
    r: np.ndarray     # (N,) sphere radii
    u_E: np.ndarray   # (N, 3) disc normals (any unit vector where d = 0)
    d: np.ndarray     # (N,) disc radii

    @staticmethod
    def concatenate(parts: list[HandHull]) -> HandHull:
        return HandHull(*(np.concatenate([getattr(p, f.name) for p in parts])
                          for f in dataclasses.fields(HandHull)))


def _posed(R_EG: np.ndarray, p_EG: np.ndarray, H_G: np.ndarray, r: float, u_G: np.ndarray,
           d: float) -> HandHull:
    return HandHull(p_EG[None, :].astype(float), (H_G @ R_EG.T)[None], np.array([r], float),
                    (R_EG @ u_G)[None, :], np.array([d], float))


def box_shape(R_EG: np.ndarray, p_EG: np.ndarray, size: np.ndarray) -> HandHull:
    """A box of full extents ``size`` (3,) at pose (R_EG, p_EG)."""
    return _posed(R_EG, p_EG, np.diag(0.5 * np.asarray(size, float)), 0.0, np.array([0, 0, 1.0]),
                  0.0)


def capsule_shape(R_EG: np.ndarray, p_EG: np.ndarray, radius: float, length: float
                  ) -> HandHull:
    """A capsule along G's z (``length`` between its end spheres' centres)."""
    H_G = np.zeros((3, 3))
    H_G[0, 2] = 0.5 * length
    return _posed(R_EG, p_EG, H_G, radius, np.array([0, 0, 1.0]), 0.0)


def cylinder_shape(R_EG: np.ndarray, p_EG: np.ndarray, radius: float, length: float
                   ) -> HandHull:
    """A cylinder along G's z."""
    H_G = np.zeros((3, 3))
    H_G[0, 2] = 0.5 * length
    return _posed(R_EG, p_EG, H_G, 0.0, np.array([0, 0, 1.0]), radius)


def sphere_shape(p_EG: np.ndarray, radius: float) -> HandHull:
    return _posed(np.eye(3), p_EG, np.zeros((3, 3)), radius, np.array([0, 0, 1.0]), 0.0)


def support(hull: HandHull, n_E: np.ndarray) -> np.ndarray:
    """(..., N) how far each shape reaches from E's origin along each unit direction ``n_E``
    (..., 3), in E."""
    n_E = np.asarray(n_E, float)
    along_u = np.clip(n_E @ hull.u_E.T, -1.0, 1.0)
    return (n_E @ hull.c_E.T + np.abs(np.einsum("nkj,...j->...nk", hull.H_E, n_E)).sum(axis=-1)
            + hull.r + hull.d * np.sqrt(1.0 - along_u ** 2))


def lowest_point_height(hull: HandHull, R_WE: np.ndarray, p_WE: np.ndarray) -> np.ndarray:
    """The world height (...) of the hand's lowest point with E at (R_WE (..., 3, 3), p_WE
    (..., 3))."""
    down_E = -np.asarray(R_WE, float)[..., 2, :]  # the world's −z, in E
    return np.asarray(p_WE, float)[..., 2] - support(hull, down_E).max(axis=-1)


def lift_above(hull: HandHull, R_WE: np.ndarray, p_WE: np.ndarray, z_min: float) -> np.ndarray:
    """``p_WE`` (..., 3) raised just enough that no part of the hand is below ``z_min``."""
    lift = np.maximum(z_min - lowest_point_height(hull, R_WE, p_WE), 0.0)
    p = np.array(p_WE, float)
    p[..., 2] += lift
    return p
