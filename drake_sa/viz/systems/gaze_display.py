"""Draws the user's gaze in Meshcat: the world camera's frustum, the gaze ray, the fixation,
and each object tinted by its gaze probability."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import Cylinder, Meshcat, Rgba, Sphere
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import Context, EventStatus, LeafSystem

from drake_sa.viz.display_math import (
    arrow_rotation,
    belief_color,
    checked_goal_markers,
    srgb_to_linear,
)

#: The frustum outline drawn at the head frame H (camera convention: +z forward, +x right,
#: +y down): a pyramid FRUSTUM_DEPTH deep whose far face spans ±FRUSTUM_HALF_SIZE (4:3).
FRUSTUM_DEPTH = 0.08
FRUSTUM_HALF_SIZE = (0.04, 0.03)
FRUSTUM_COLOR = Rgba(0.15, 0.15, 0.15, 1.0)
RAY_RADIUS = 0.002
RAY_COLOR = Rgba(1.0, 0.85, 0.10, 0.8)
FIXATION_RADIUS = 0.012
FIXATION_COLOR = Rgba(1.0, 0.85, 0.10, 1.0)
#: The tint on each object: a flat disc of this radius [m] and thickness, just above its top.
TINT_RADIUS = 0.055
TINT_THICKNESS = 0.004
TINT_GAP = 0.003
#: The tint's opacity at probability 0 and 1 (linear in between): a faint disc at 0 still
#: shows the object is a goal; at 1 the colour is strong but the object still shows through.
MIN_OPACITY, MAX_OPACITY = 0.15, 0.75

# A ray shorter than this has no meaningful direction: hidden, like a missing fixation.
_MIN_LENGTH = 1e-6
# Scales are never exactly zero: a singular matrix makes three.js compute NaN normals.
_MIN_SCALE = 1e-3


def tint_opacity(probability: float) -> float:
    """The tint's opacity for a probability: MIN_OPACITY at 0 to MAX_OPACITY at 1 (clipped;
    NaN as 0)."""
    p = float(probability)
    p = min(max(p, 0.0), 1.0) if np.isfinite(p) else 0.0
    return MIN_OPACITY + (MAX_OPACITY - MIN_OPACITY) * p


def _frustum_segments() -> tuple[np.ndarray, np.ndarray]:
    """The frustum's 8 edges in H as (start, end), each 3×8: 4 from the apex, 4 around the far
    face."""
    hx, hy = FRUSTUM_HALF_SIZE
    corners = np.array([[hx, hy, FRUSTUM_DEPTH], [-hx, hy, FRUSTUM_DEPTH],
                        [-hx, -hy, FRUSTUM_DEPTH], [hx, -hy, FRUSTUM_DEPTH]]).T
    start = np.hstack([np.zeros((3, 4)), corners])
    end = np.hstack([corners, np.roll(corners, -1, axis=1)])
    return np.asfortranarray(start), np.asfortranarray(end)


class GazeDisplay(LeafSystem):
    """Shows where the user looks: camera frustum, gaze ray and fixation, and per-object tints.

    At the head pose a dark wireframe pyramid opens along the world camera's +z (its view
    direction). A thin yellow cylinder runs from the head frame's origin to the 3D fixation
    point, which is marked by a small yellow sphere; both are hidden while there is no
    fixation (any NaN coordinate). On each object's top lies a translucent disc whose colour
    (display_math.belief_color: grey-blue → red) and opacity (MIN_OPACITY → MAX_OPACITY)
    follow the object's gaze probability.

    .. pydrake_system::

        name: GazeDisplay
        input_ports:
        - X_WH
        - p_W_fixation
        - gaze_distribution

    ``X_WH`` (abstract RigidTransform) is the head's (world camera's) pose, camera convention;
    ``p_W_fixation`` (3) is the fixation point in the world, NaN when there is none;
    ``gaze_distribution`` (G) holds the goals' gaze probabilities (the per-frame distribution
    or the smoothed belief: the caller chooses). ``p_WO`` (G, 3) are the object tops.

    Like BeliefDisplay, it publishes every ``period``, at initialization and on a forced
    publish, passing the context time as ``time_in_recording`` so that it animates in a
    Meshcat recording too. Everything lives under ``/drake/{prefix}``: ``head`` (at X_WH, with
    the ``frustum`` lines), ``ray`` (at the head's origin, +z toward the fixation; its child
    ``shaft`` is scaled to the length), ``fixation`` and ``objects/{goal}/disc``.
    """

    def __init__(self, meshcat: Meshcat, goal_names: Sequence[str], p_WO: np.ndarray,
                 period: float = 1.0 / 30.0, prefix: str = "gaze"):
        super().__init__()
        self._meshcat = meshcat
        self._names, self._p_WO = checked_goal_markers(goal_names, p_WO)
        if not period > 0:
            raise ValueError(f"period must be positive, got {period}")
        self._prefix = prefix.strip("/")

        self._X_WH_input = self.DeclareAbstractInputPort(
            "X_WH", AbstractValue.Make(RigidTransform()))
        self._p_W_fixation_input = self.DeclareVectorInputPort("p_W_fixation", 3)
        self._gaze_distribution_input = self.DeclareVectorInputPort(
            "gaze_distribution", len(self._names))
        self.DeclareInitializationPublishEvent(self._initialize)
        self.DeclarePeriodicPublishEvent(period, 0.0, self._draw)
        self.DeclareForcedPublishEvent(self._draw)
        self._set_objects()

    # --- Meshcat paths -----------------------------------------------------------------------
    # As in BeliefDisplay, a transform and a scale never share a node: SetTransform overwrites
    # the scale of its node.

    def head_path(self) -> str:
        """The node at X_WH; its child ``frustum`` holds the lines."""
        return f"{self._prefix}/head"

    def ray_path(self) -> str:
        """The ray's node: at the head's origin, +z toward the fixation."""
        return f"{self._prefix}/ray"

    def ray_shaft_path(self) -> str:
        """The node whose ``scale`` [1, 1, length] stretches the unit-length cylinder."""
        return f"{self.ray_path()}/shaft"

    def fixation_path(self) -> str:
        return f"{self._prefix}/fixation"

    def tint_path(self, goal: int) -> str:
        """The disc on ``goal``'s top (its mesh is ``{tint_path}/<object>``)."""
        return f"{self._prefix}/objects/{self._names[goal]}/disc"

    # --- drawing -----------------------------------------------------------------------------

    def _set_objects(self) -> None:
        mc = self._meshcat
        start, end = _frustum_segments()
        mc.SetLineSegments(f"{self.head_path()}/frustum", start, end, 2.0, FRUSTUM_COLOR)
        cylinder = f"{self.ray_shaft_path()}/cylinder"
        mc.SetObject(cylinder, Cylinder(RAY_RADIUS, 1.0), RAY_COLOR)
        mc.SetTransform(cylinder, RigidTransform([0.0, 0.0, 0.5]))
        mc.SetObject(f"{self.fixation_path()}/sphere", Sphere(FIXATION_RADIUS), FIXATION_COLOR)
        for path in (self.ray_path(), self.fixation_path()):
            mc.SetProperty(path, "visible", False)
        for i in range(len(self._names)):
            # A translucent initial colour makes Meshcat mark the material transparent, which
            # the opacity set later needs.
            rgba = Rgba(*belief_color(0.0)[:3], tint_opacity(0.0))
            mc.SetObject(self.tint_path(i), Cylinder(TINT_RADIUS, TINT_THICKNESS), rgba)
            mc.SetTransform(self.tint_path(i), RigidTransform(
                self._p_WO[i] + [0.0, 0.0, TINT_GAP + TINT_THICKNESS / 2]))

    def _initialize(self, context: Context) -> EventStatus:
        # The scene may have been cleared since construction (Meshcat.Delete() between trials).
        if not self._meshcat.HasPath(self.tint_path(0)):
            self._set_objects()
        return self._draw(context)

    def _draw(self, context: Context) -> EventStatus:
        t = context.get_time()
        X_WH = self._X_WH_input.Eval(context)
        self._meshcat.SetTransform(self.head_path(), X_WH, t)
        p_WF = np.asarray(self._p_W_fixation_input.Eval(context), dtype=float)
        self._draw_ray(X_WH.translation(), p_WF, t)
        for i, p in enumerate(self._gaze_distribution_input.Eval(context)):
            self._draw_tint(i, p, t)
        return EventStatus.Succeeded()

    def _draw_ray(self, p_WH: np.ndarray, p_WF: np.ndarray, t: float) -> None:
        mc = self._meshcat
        has_fixation = bool(np.all(np.isfinite(p_WF)))
        R_WR, length = arrow_rotation(p_WF - p_WH if has_fixation else np.zeros(3))
        visible = has_fixation and length > _MIN_LENGTH
        # Every property at every publish, shown or not, so a recording has a key for each.
        mc.SetProperty(self.ray_path(), "visible", visible, t)
        mc.SetProperty(self.fixation_path(), "visible", has_fixation, t)
        mc.SetTransform(self.ray_path(), RigidTransform(RotationMatrix(R_WR), p_WH), t)
        mc.SetProperty(self.ray_shaft_path(), "scale", [1.0, 1.0, max(length, _MIN_SCALE)], t)
        mc.SetTransform(self.fixation_path(),
                        RigidTransform(p_WF if has_fixation else p_WH), t)

    def _draw_tint(self, goal: int, probability: float, t: float) -> None:
        # Per component into the material, as BeliefDisplay does: this works both live and as
        # a three.js track in a recording, and SetProperty colours are linear, not sRGB.
        mesh = f"{self.tint_path(goal)}/<object>"
        rgb = srgb_to_linear(belief_color(probability)[:3])
        for channel, value in zip("rgb", rgb):
            self._meshcat.SetProperty(mesh, f"material.color[{channel}]", float(value), t)
        self._meshcat.SetProperty(mesh, "material.opacity", tint_opacity(probability), t)
