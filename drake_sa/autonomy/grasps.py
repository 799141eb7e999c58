"""Grasp targets generated from an object's primitive shape (pure numpy).

End-effector convention of our JACO model (``j2s7s300_end_effector``): +z points out of the
palm along the approach, +x is the direction the fingers close along, and the frame's origin
sits ``PALM_TO_EE`` ahead of the palm, between the finger tips.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from drake_sa.common.modes import Mode

#: Distance from the palm (the finger joints) to the end-effector origin along +z [m].
PALM_TO_EE = 0.045
#: Gap kept between the palm and the object's surface in a side grasp [m].
PALM_CLEARANCE = 0.01
#: Height of the end-effector origin above the top face in a top grasp [m].
TOP_CLEARANCE = 0.02
#: The pre-grasp stands this far back from a grasp along its approach axis [m] (our choice:
#: about a hand's length, so the fingers clear the object while the hand lines up and turns).
PRE_GRASP_STANDOFF = 0.08


@dataclasses.dataclass(frozen=True)
class ObjectGeometry:
    """An object's main collision primitive, posed in the world.

    ``kind`` is "cylinder" (``size`` = [radius, length]) or "box" (``size`` = [x, y, z] extents);
    the primitive's frame G is at its centre with the cylinder axis along G's z.
    """

    kind: str
    size: np.ndarray
    p_WG: np.ndarray
    R_WG: np.ndarray

    @property
    def footprint_radius(self) -> float:
        """Radius of the circle that covers the object seen from above, when standing upright."""
        if self.kind == "cylinder":
            return float(self.size[0])
        return float(0.5 * np.hypot(self.size[0], self.size[1]))

    @property
    def top_z(self) -> float:
        """Height of the highest point of the upright object [m]."""
        half_height = 0.5 * (self.size[1] if self.kind == "cylinder" else self.size[2])
        return float(self.p_WG[2] + half_height)


def pre_grasp_positions(p_WT: np.ndarray, R_WT: np.ndarray,
                        standoff: float = PRE_GRASP_STANDOFF) -> np.ndarray:
    """Positions (T,3) ``standoff`` back from each target along its approach axis (its +z)."""
    return p_WT - standoff * R_WT[..., :, 2]


def _frames(z_E: np.ndarray, x_E: np.ndarray) -> np.ndarray:
    """Rotation matrices (N,3,3) whose columns are x_E, z_E × x_E, z_E (rows of inputs (N,3))."""
    y_E = np.cross(z_E, x_E)
    return np.stack([x_E, y_E, z_E], axis=-1)


def side_grasps(geometry: ObjectGeometry, count: int) -> tuple[np.ndarray, np.ndarray]:
    """Horizontal approaches from ``count`` yaws around an upright cylinder, at half height.

    The palm stops ``PALM_CLEARANCE`` from the surface; the fingers close horizontally.
    """
    radius = geometry.size[0] if geometry.kind == "cylinder" else 0.5 * min(geometry.size[:2])
    yaw = 2 * np.pi * np.arange(count) / count
    approach = np.stack([np.cos(yaw), np.sin(yaw), np.zeros(count)], axis=1)
    closing = np.stack([-np.sin(yaw), np.cos(yaw), np.zeros(count)], axis=1)
    standoff = radius + PALM_CLEARANCE - PALM_TO_EE
    p_WT = geometry.p_WG - standoff * approach
    return p_WT, _frames(approach, closing)


def top_grasps(geometry: ObjectGeometry, count: int) -> tuple[np.ndarray, np.ndarray]:
    """Approaches from above.

    A box is taken across its shorter horizontal side, from either end (2 targets). A wide,
    short cylinder (a bowl) is taken by its rim at ``count`` points around it, the fingers
    closing across the rim.
    """
    down = np.array([0.0, 0.0, -1.0])
    if geometry.kind == "box":
        short_axis = 0 if geometry.size[0] <= geometry.size[1] else 1
        x_G = geometry.R_WG[:, short_axis]
        closing = np.stack([x_G, -x_G])
        p_WT = np.tile([*geometry.p_WG[:2], geometry.top_z + TOP_CLEARANCE], (2, 1))
    else:
        yaw = 2 * np.pi * np.arange(count) / count
        closing = np.stack([np.cos(yaw), np.sin(yaw), np.zeros(count)], axis=1)
        rim = geometry.p_WG[:2] + geometry.size[0] * closing[:, :2]
        p_WT = np.column_stack([rim, np.full(count, geometry.top_z + TOP_CLEARANCE)])
    return p_WT, _frames(np.tile(down, (len(closing), 1)), closing)


class GraspKind(Mode):
    """How a goal may be grasped."""

    #: From the object's shape (:func:`grasp_kind`).
    AUTO = "auto"
    #: Around an upright object.
    SIDE = "side"
    #: From above.
    TOP = "top"


def grasp_kind(geometry: ObjectGeometry) -> GraspKind:
    """The grasp an "auto" goal gets: side for a tall cylinder, top for a box or a bowl."""
    if geometry.kind == "cylinder" and geometry.size[1] >= geometry.size[0] * 1.5:
        return GraspKind.SIDE
    return GraspKind.TOP


def grasp_targets(geometry: ObjectGeometry, kind: GraspKind | str,
                  count: int) -> tuple[np.ndarray, np.ndarray]:
    """Grasp target poses (p_WT (T,3), R_WT (T,3,3)) of the given kind."""
    kind = GraspKind.parse(kind, "grasp kind")
    kind = grasp_kind(geometry) if kind == GraspKind.AUTO else kind
    return side_grasps(geometry, count) if kind == GraspKind.SIDE else top_grasps(geometry, count)


class CrowdedLayout(ValueError):
    """One draw of a layout ran out of room (earlier objects left no place for a later one);
    another draw may well fit."""


def sample_layout(rng: np.random.Generator, radii: np.ndarray, region_min: np.ndarray,
                  region_max: np.ndarray, min_gap: float, max_tries: int = 1000
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Non-overlapping xy positions (N,2) and yaws (N,) for upright objects of footprint ``radii``.

    Each object's footprint circle stays inside the region and ``min_gap`` away from the others
    (rejection sampling, objects placed largest first). Raises ValueError when an object cannot
    fit the region at all, and :class:`CrowdedLayout` when this draw found no room for one.
    """
    radii = np.asarray(radii, dtype=float)
    lo, hi = np.asarray(region_min, float), np.asarray(region_max, float)
    xy = np.full((len(radii), 2), np.nan)
    for i in np.argsort(-radii, kind="stable"):
        lo_i, hi_i = lo + radii[i], hi - radii[i]
        if np.any(lo_i > hi_i):
            raise ValueError(f"an object of footprint radius {radii[i]:.3f} m does not fit "
                             f"in the layout region {lo.tolist()}..{hi.tolist()}")
        placed = ~np.isnan(xy[:, 0])
        for _ in range(max_tries):
            candidate = rng.uniform(lo_i, hi_i)
            gaps = np.linalg.norm(xy[placed] - candidate, axis=1) - radii[placed] - radii[i]
            if np.all(gaps >= min_gap):
                xy[i] = candidate
                break
        else:
            raise CrowdedLayout(f"could not place {len(radii)} objects {min_gap} m apart in "
                                f"the layout region after {max_tries} tries each")
    yaw = rng.uniform(-np.pi, np.pi, len(radii))
    return xy, yaw




#: The hand's wrist (link 7 of our JACO model: a cylinder of radius 4.0 cm from 4.4 to 16.1 cm
#: behind the end-effector origin, on its approach axis) as a box in the end-effector frame E,
#: [min corner, max corner] [m], rounded out to the millimetre (tests/sim/test_scene.py measures
#: it on the URDF). The wrist is what decides whether the hand can get into a grasp: the open
#: fingers, spread 15 cm across, brush past a neighbour and shove it aside, but a neighbour
#: standing where the wrist must be is pushed ahead of the hand and jams it.
WRIST_BOX_E = np.array([[-0.041, -0.041, -0.161], [0.041, 0.041, -0.044]])
#: The open fingers (their joints at 0, where the hand holds them), one box per finger around
#: its two collision capsules, in E [m], rounded out to the millimetre (tests/sim/test_scene.py
#: measures them on the URDF). Coming down onto a grasp from above, a finger that lands on a
#: neighbour's top stops the hand: a cup's rim grasp beside a taller jar left the hand hanging on
#: the jar 2-3 cm above its grasp for the rest of the trial, with or without assistance. From the
#: side, a finger brushing past a neighbour shoves it aside, so there the wrist alone counts.
FINGER_BOXES_E = np.array([[[0.022, -0.007, -0.055], [0.079, 0.015, 0.033]],
                           [[-0.066, 0.013, -0.055], [-0.018, 0.056, 0.033]],
                           [[-0.066, -0.056, -0.055], [-0.018, -0.013, 0.033]]])


def box_circle_gap(p_C: np.ndarray, axes: np.ndarray, half: np.ndarray, p_O: np.ndarray,
                    radius: float) -> float:
    """Distance between a rectangle (centre, unit axes as columns (2, 2), half sides) and a
    circle, negative (minus the depth of the centre inside, minus the radius) when they
    overlap."""
    local = np.abs(axes.T @ (p_O - p_C))
    outside = np.linalg.norm(np.maximum(local - half, 0.0))
    return float(outside if outside > 0.0 else -np.min(half - local)) - radius


def box_box_gap(p_C: np.ndarray, axes: np.ndarray, half: np.ndarray, p_O: np.ndarray,
                 axes_O: np.ndarray, half_O: np.ndarray) -> float:
    """The separating-axis gap of two rectangles: the largest gap between their projections on
    any of their four side normals, positive exactly when they are apart (then at most their
    distance)."""
    gaps = [abs(u @ (p_O - p_C)) - half @ np.abs(axes.T @ u) - half_O @ np.abs(axes_O.T @ u)
            for u in np.concatenate([axes, axes_O], axis=1).T]
    return float(max(gaps))


def way_in_clearances(p_WT: np.ndarray, R_WT: np.ndarray, obstacles: list[ObjectGeometry],
                      standoff: float = PRE_GRASP_STANDOFF,
                      box_E: np.ndarray = WRIST_BOX_E) -> np.ndarray:
    """How far (T, N) the wrist passes from each upright obstacle on its way into each grasp.

    The way in is the last stretch the simulated user and the oracle take (and a person would):
    lined up at the pre-grasp, ``standoff`` back along the approach axis, then straight in.
    ``box_E`` ([min corner, max corner] in E) swept along E's z over that stretch is a box
    again. An upright obstacle is a prism over its footprint (a cylinder's circle, a box's
    rectangle) between its bottom and its top, so the box, which has one axis vertical, is apart
    from it exactly when their footprints are apart or their height intervals are: the clearance
    is the larger of the two gaps. Positive: the wrist passes clear by at least that much;
    negative: it would run into the obstacle.

    Each target frame must have one axis vertical (side and top grasps do); raises ValueError
    otherwise. The caller leaves out the grasped object itself, which the fingers close around.
    """
    p_WT, R_WT = np.atleast_2d(p_WT), np.reshape(R_WT, (-1, 3, 3))
    lo_E, hi_E = np.array(box_E[0], float), np.array(box_E[1], float)
    lo_E[2] -= standoff  # swept back to the pre-grasp
    centre_E, half_E = 0.5 * (lo_E + hi_E), 0.5 * (hi_E - lo_E)
    clearances = np.empty((len(p_WT), len(obstacles)))
    for t, (p_T, R_T) in enumerate(zip(p_WT, R_WT)):
        vertical = np.flatnonzero(np.isclose(np.abs(R_T[2]), 1.0, atol=1e-9))
        if vertical.size != 1:
            raise ValueError(f"target {t}: none of its frame's axes is vertical")
        k = vertical[0]
        across = [i for i in range(3) if i != k]
        p_WC = p_T + R_T @ centre_E
        axes, half = R_T[:2, across], half_E[across]
        for n, obstacle in enumerate(obstacles):
            half_height = 0.5 * (obstacle.size[1] if obstacle.kind == "cylinder"
                                 else obstacle.size[2])
            height_gap = max(p_WC[2] - half_E[k] - obstacle.top_z,
                             obstacle.p_WG[2] - half_height - (p_WC[2] + half_E[k]))
            if obstacle.kind == "cylinder":
                footprint_gap = box_circle_gap(p_WC[:2], axes, half, obstacle.p_WG[:2],
                                                float(obstacle.size[0]))
            else:
                footprint_gap = box_box_gap(p_WC[:2], axes, half, obstacle.p_WG[:2],
                                             obstacle.R_WG[:2, :2], 0.5 * obstacle.size[:2])
            clearances[t, n] = max(footprint_gap, height_gap)
    return clearances


def hand_way_in_clearances(p_WT: np.ndarray, R_WT: np.ndarray, obstacles: list[ObjectGeometry],
                           standoff: float = PRE_GRASP_STANDOFF) -> np.ndarray:
    """How far (T, N) the hand passes from each obstacle on its way into each grasp: the
    wrist's :func:`way_in_clearances`, and for a grasp approached from above (E's z down) the
    smallest of it and each open finger's (``FINGER_BOXES_E``)."""
    p_WT, R_WT = np.atleast_2d(p_WT), np.reshape(R_WT, (-1, 3, 3))
    clearances = way_in_clearances(p_WT, R_WT, obstacles, standoff)
    from_above = R_WT[:, 2, 2] < -0.5
    if obstacles and np.any(from_above):
        for box_E in FINGER_BOXES_E:
            fingers = way_in_clearances(p_WT[from_above], R_WT[from_above], obstacles, standoff,
                                        box_E)
            clearances[from_above] = np.minimum(clearances[from_above], fingers)
    return clearances
