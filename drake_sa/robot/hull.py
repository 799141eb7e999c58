"""The arm's collision geometry as support functions, to keep it above the table (pure numpy).

The protection zone of the station (``robot.table_clearance``), as the virtual walls of a
Kinova arm's firmware keep its hand out of a region, here over the whole arm:

* the hand: the commanded pose of the end effector E is lifted until the lowest point of the
  hand's collision shapes is that far above the table top (:func:`lift_above`), and so are
  grasps that would put the open fingers into it;
* the links between shoulder and wrist: the commanded twist loses the part that would take a
  link's lowest point down faster than it can stop at that height (:func:`limit_descent`).

Without it a user who drives the arm down presses it into the table until the servo lags far
enough for the following-error guard to restart it (150-640 N in random use, the hand and the
elbow), and the contact, sliding and letting go, winds joints past their speed limits.

Each shape is described in its frame by a centre ``c``, up to three half-extent vectors ``H``
(a box's half axes, a capsule's or cylinder's half segment), a sphere radius ``r`` (a capsule's,
a sphere's) and a disc (normal ``u``, radius ``d``: a cylinder's end faces). Its support along a
unit direction n is ``c·n + Σ|H_k·n| + r + d·sqrt(1 − (u·n)²)``, exact for each of those shapes.
"""

from __future__ import annotations

import dataclasses

import numpy as np


@dataclasses.dataclass(frozen=True)
class Hull:
    """N convex collision shapes, in one frame."""

    c: np.ndarray   # (N, 3) centres
    H: np.ndarray   # (N, 3, 3) half-extent vectors (rows; zero rows unused)
    r: np.ndarray   # (N,) sphere radii
    u: np.ndarray   # (N, 3) disc normals (any unit vector where d = 0)
    d: np.ndarray   # (N,) disc radii

    @staticmethod
    def concatenate(parts: list[Hull]) -> Hull:
        return Hull(*(np.concatenate([getattr(p, f.name) for p in parts])
                      for f in dataclasses.fields(Hull)))


def _posed(R_FG: np.ndarray, p_FG: np.ndarray, H_G: np.ndarray, r: float, u_G: np.ndarray,
           d: float) -> Hull:
    return Hull(np.asarray(p_FG, float)[None, :], (H_G @ R_FG.T)[None], np.array([r], float),
                (R_FG @ u_G)[None, :], np.array([d], float))


_Z = np.array([0.0, 0.0, 1.0])


def box_shape(R_FG: np.ndarray, p_FG: np.ndarray, size: np.ndarray) -> Hull:
    """A box of full extents ``size`` (3,) at pose (R_FG, p_FG) in frame F."""
    return _posed(R_FG, p_FG, np.diag(0.5 * np.asarray(size, float)), 0.0, _Z, 0.0)


def capsule_shape(R_FG: np.ndarray, p_FG: np.ndarray, radius: float, length: float) -> Hull:
    """A capsule along G's z (``length`` between its end spheres' centres)."""
    H_G = np.zeros((3, 3))
    H_G[0, 2] = 0.5 * length
    return _posed(R_FG, p_FG, H_G, radius, _Z, 0.0)


def cylinder_shape(R_FG: np.ndarray, p_FG: np.ndarray, radius: float, length: float) -> Hull:
    """A cylinder along G's z."""
    H_G = np.zeros((3, 3))
    H_G[0, 2] = 0.5 * length
    return _posed(R_FG, p_FG, H_G, 0.0, _Z, radius)


def sphere_shape(p_FG: np.ndarray, radius: float) -> Hull:
    return _posed(np.eye(3), p_FG, np.zeros((3, 3)), radius, _Z, 0.0)


def support(hull: Hull, n: np.ndarray) -> np.ndarray:
    """(..., N) how far each shape reaches from the frame's origin along each unit direction
    ``n`` (..., 3)."""
    n = np.asarray(n, float)
    along_u = np.clip(n @ hull.u.T, -1.0, 1.0)
    return (n @ hull.c.T + np.abs(np.einsum("nkj,...j->...nk", hull.H, n)).sum(axis=-1)
            + hull.r + hull.d * np.sqrt(1.0 - along_u ** 2))


def support_point(hull: Hull, n: np.ndarray) -> np.ndarray:
    """(3,) the point of the hull that reaches furthest along the unit direction ``n`` (3,)."""
    n = np.asarray(n, float)
    i = int(np.argmax(support(hull, n)))
    H = hull.H[i]
    radial = n - (hull.u[i] @ n) * hull.u[i]
    norm = np.linalg.norm(radial)
    disc = hull.d[i] * radial / norm if norm > 1e-12 else np.zeros(3)
    return hull.c[i] + np.sign(H @ n) @ H + hull.r[i] * n + disc


def lowest_point_height(hull: Hull, R_WF: np.ndarray, p_WF: np.ndarray) -> np.ndarray:
    """The world height (...) of the hull's lowest point with its frame F at (R_WF (..., 3, 3),
    p_WF (..., 3))."""
    down_F = -np.asarray(R_WF, float)[..., 2, :]  # the world's −z, in F
    return np.asarray(p_WF, float)[..., 2] - support(hull, down_F).max(axis=-1)


def lift_above(hull: Hull, R_WF: np.ndarray, p_WF: np.ndarray, z_min: float) -> np.ndarray:
    """``p_WF`` (..., 3) raised just enough that no part of the hull is below ``z_min``."""
    lift = np.maximum(z_min - lowest_point_height(hull, R_WF, p_WF), 0.0)
    p = np.array(p_WF, float)
    p[..., 2] += lift
    return p


def limit_descent(V: np.ndarray, G: np.ndarray, lower: np.ndarray) -> np.ndarray:
    """The twist ``V`` (6,) changed as little as possible so that ``G @ V >= lower``.

    Row k of G (K, 6) maps the commanded twist to the vertical velocity of a point of the arm
    (its part that the twist does not drive, such as a null-space motion, is in ``lower``).
    Each violated bound is projected out in turn, twice (a pass can undo an earlier one a
    little where the rows are far from orthogonal).
    """
    V = np.array(V, float)
    for _ in range(2):
        for g, b in zip(G, np.asarray(lower, float)):
            slack, norm2 = g @ V - b, g @ g
            if slack < 0.0 and norm2 > 1e-12:
                V -= slack / norm2 * g
    return V
