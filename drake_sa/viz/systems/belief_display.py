"""Draws the robot's belief over goals and the commands at the hand in Meshcat."""

from __future__ import annotations

import tempfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import Box, Cylinder, Meshcat, MeshcatCone, Rgba
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.systems.framework import Context, EventStatus, LeafSystem

from drake_sa.viz.display_math import (
    NUMBER_PLACES,
    arrow_parts,
    arrow_rotation,
    bar_height,
    belief_color,
    belief_digits,
    checked_goal_markers,
    srgb_to_linear,
)
from drake_sa.viz.live_view import board_object, facing, text_board

#: Size of a bar's square cross-section [m].
BAR_WIDTH = 0.03
#: Gap between an object's top and the base of its bar [m].
BAR_GAP = 0.03
SHAFT_RADIUS = 0.005
HEAD_RADIUS = 0.012
HEAD_LENGTH = 0.03
USER_COLOR = Rgba(0.10, 0.75, 0.20, 1.0)
ASSIST_COLOR = Rgba(0.85, 0.10, 0.10, 1.0)

#: A label beside each bar, facing the camera: the object's name over its probability, each
#: line this tall [m], a number's glyphs this wide; its centre this high above the bar's base.
LABEL_LINE = 0.036
LABEL_GLYPH = 0.022
LABEL_LIFT = 0.045
LABEL_COLOR = (40, 40, 40)  # BGR

# Scales are never exactly zero: a singular matrix makes three.js compute NaN normals. A bar at
# p = 0 thus stays a 1 mm sliver, which also shows that the goal exists.
_MIN_SCALE = 1e-3
# The head's cone points along its +z; a half turn about x makes it point back down the shaft
# with its apex at the head frame's origin, so the apex can be placed at the arrow's tip.
_R_HEAD = RotationMatrix(RollPitchYaw(np.pi, 0.0, 0.0))


class BeliefDisplay(LeafSystem):
    """Draws a probability bar above each goal and the user's and assistance's arrows.

    Above each goal object stands a bar whose height is proportional to the goal's probability
    (``max_height`` at 1) and whose colour runs from grey-blue (unlikely) to red (likely). From
    the end effector, a green arrow shows the user's translational command and a red one the
    assistance, ``arrow_scale`` metres per m/s; an arrow below ``min_speed`` is hidden.

    .. pydrake_system::

        name: BeliefDisplay
        input_ports:
        - belief
        - X_WE
        - V_WE_user
        - V_WE_assist

    ``belief`` holds the G goal probabilities; ``X_WE`` is the end-effector pose
    (RigidTransform); ``V_WE_user`` and ``V_WE_assist`` are twists [ω, v] in the world frame,
    of which only v is drawn.

    The display publishes every ``period`` and at initialization, passing the context time as
    ``time_in_recording``, so that while the Meshcat is recording (e.g. after
    ``MeshcatVisualizer.StartRecording()``) the bars and arrows animate in the saved HTML too.
    Everything lives under ``/drake/{prefix}``: ``bars/{goal}`` (placed above the goal) and
    ``V_WE_user``, ``V_WE_assist`` (placed at the hand, +z along the velocity).

    With ``labels``, beside each bar a label facing the camera names the object and writes its
    probability to two decimals (``labels/{goal}``). Meshcat animates properties but not
    textures, so the number is built from glyph boards, one per digit a place can show
    (:data:`~drake_sa.viz.display_math.NUMBER_PLACES`), of which the publish shows one per
    place: the recording plays the numbers too. A glyph's visibility is sent when it changes
    (and all of them at initialization), so the recording holds a keyframe per change, not per
    publish for each of the 22 digit glyphs of each goal.
    """

    def __init__(self, meshcat: Meshcat, goal_names: Sequence[str], p_WO: np.ndarray,
                 period: float = 0.05, prefix: str = "belief", *, max_height: float = 0.15,
                 arrow_scale: float = 1.0, min_speed: float = 1e-3, labels: bool = True):
        super().__init__()
        self._meshcat = meshcat
        self._names, self._p_WO = checked_goal_markers(goal_names, p_WO)
        if not (period > 0 and max_height > 0 and arrow_scale > 0 and min_speed >= 0):
            raise ValueError("period, max_height and arrow_scale must be positive and "
                             "min_speed non-negative")
        self._prefix = prefix.strip("/")
        self._max_height = max_height
        self._arrow_scale = arrow_scale
        self._min_speed = min_speed
        self._labels = labels
        # The digits each goal's label shows in Meshcat now (a cache of what was sent, so that
        # only changes are sent; not state of the system: it only mirrors the page).
        self._shown: dict[int, tuple[str, str, str] | None] = {}

        self._belief_input = self.DeclareVectorInputPort("belief", len(self._names))
        self._X_WE_input = self.DeclareAbstractInputPort(
            "X_WE", AbstractValue.Make(RigidTransform()))
        self._V_WE_user_input = self.DeclareVectorInputPort("V_WE_user", 6)
        self._V_WE_assist_input = self.DeclareVectorInputPort("V_WE_assist", 6)
        self.DeclareInitializationPublishEvent(self._initialize)
        self.DeclarePeriodicPublishEvent(period, 0.0, self._draw)
        self.DeclareForcedPublishEvent(self._draw)
        self._set_objects()

    # --- Meshcat paths -----------------------------------------------------------------------
    # Transforms and scales sit on different path levels on purpose: Meshcat's SetTransform
    # overwrites the scale of its node, so a scale set on the same node would be reset live.

    def bar_path(self, goal: int) -> str:
        """The node placed at the bar's base above ``goal`` (fixed transform)."""
        return f"{self._prefix}/bars/{self._names[goal]}"

    def bar_scale_path(self, goal: int) -> str:
        """The node whose ``scale`` [1, 1, height] stretches the unit-height bar."""
        return f"{self.bar_path(goal)}/bar"

    def label_path(self, goal: int) -> str:
        """The node of the label beside ``goal``'s bar (placed facing the camera)."""
        return f"{self._prefix}/labels/{self._names[goal]}"

    def glyph_path(self, goal: int, place: int, character: str) -> str:
        """The board of ``character`` in digit ``place`` (0, 1, 2 of "d.dd") of a label."""
        return f"{self.label_path(goal)}/digit{place}/{character}"

    def arrow_path(self, which: str) -> str:
        """The arrow node for ``which`` in ("V_WE_user", "V_WE_assist"): at the hand, +z along v."""
        return f"{self._prefix}/{which}"

    # --- drawing -----------------------------------------------------------------------------

    def _set_objects(self) -> None:
        """Sends the geometry once; publishes then only move, scale, recolour and hide it."""
        mc = self._meshcat
        for i in range(len(self._names)):
            mc.SetTransform(self.bar_path(i),
                            RigidTransform(self._p_WO[i] + [0.0, 0.0, BAR_GAP]))
            # A unit-height box with its base at its node's origin, so that scaling the parent
            # in z makes a bar of that height standing on the base.
            box = f"{self.bar_scale_path(i)}/box"
            mc.SetObject(box, Box(BAR_WIDTH, BAR_WIDTH, 1.0), Rgba(*belief_color(0.0)))
            mc.SetTransform(box, RigidTransform([0.0, 0.0, 0.5]))
        if self._labels:
            with tempfile.TemporaryDirectory() as folder:  # Meshcat reads the files when set
                for i in range(len(self._names)):
                    self._set_label(i, Path(folder))
        for which, rgba in (("V_WE_user", USER_COLOR), ("V_WE_assist", ASSIST_COLOR)):
            path = self.arrow_path(which)
            mc.SetObject(f"{path}/shaft/cylinder", Cylinder(SHAFT_RADIUS, 1.0), rgba)
            mc.SetTransform(f"{path}/shaft/cylinder", RigidTransform([0.0, 0.0, 0.5]))
            mc.SetObject(f"{path}/head/cone", MeshcatCone(HEAD_LENGTH, HEAD_RADIUS, HEAD_RADIUS),
                         rgba)
            mc.SetProperty(path, "visible", False)

    def _set_label(self, goal: int, folder: Path) -> None:
        """The label's boards: the name on top, "d.dd" under it, every digit's glyph hidden."""
        mc = self._meshcat
        name, label = self._names[goal], self.label_path(goal)
        base = self._p_WO[goal] + [0.0, 0.0, BAR_GAP + LABEL_LIFT]
        R = facing()
        name_image = text_board(name, LABEL_COLOR)
        name_width = LABEL_LINE * name_image.shape[1] / name_image.shape[0]
        # Beside the bar, to its right as the camera sees it, its left edge clear of the bar.
        width = max(name_width, 4 * LABEL_GLYPH)
        mc.SetTransform(label, RigidTransform(
            R, base + R.col(0) * (BAR_WIDTH / 2 + 0.006 + width / 2)))
        board_object(mc, f"{label}/name", name_image, name_width, folder)
        mc.SetTransform(f"{label}/name", RigidTransform([0.0, 0.0, LABEL_LINE / 2]))
        # "d.dd": the point (half a glyph wide) is fixed; each digit place holds a glyph per
        # character it can show.
        xs = np.array([-1.25, -0.5, 0.25, 1.25]) * LABEL_GLYPH
        row = -LABEL_LINE / 2
        board_object(mc, f"{label}/point", _glyph_image(".", 15), LABEL_GLYPH / 2, folder)
        mc.SetTransform(f"{label}/point", RigidTransform([xs[1], 0.0, row]))
        for place, x in zip(range(3), xs[[0, 2, 3]]):
            for character in NUMBER_PLACES[place]:
                path = self.glyph_path(goal, place, character)
                board_object(mc, path, _glyph_image(character), LABEL_GLYPH, folder)
                mc.SetTransform(path, RigidTransform([x, 0.0, row]))
                mc.SetProperty(path, "visible", False)
        self._shown.pop(goal, None)

    def _draw_label(self, goal: int, probability: float, t: float) -> None:
        """Shows the glyphs of ``probability``'s digits; sends only those that change (all of
        them the first time)."""
        digits = belief_digits(probability)
        first = goal not in self._shown
        before = self._shown.get(goal)
        if not first and digits == before:
            return
        for place, characters in enumerate(NUMBER_PLACES):
            for character in characters:
                now = digits is not None and digits[place] == character
                was = before is not None and before[place] == character
                if first or now != was:
                    self._meshcat.SetProperty(self.glyph_path(goal, place, character),
                                              "visible", now, t)
        self._shown[goal] = digits

    def _initialize(self, context: Context) -> EventStatus:
        # Someone may have cleared the scene since construction (e.g. Meshcat.Delete() between
        # trials that share one Meshcat): put the geometry back before drawing.
        if not self._meshcat.HasPath(f"{self.bar_scale_path(0)}/box"):
            self._set_objects()
        self._shown.clear()  # a new run: every glyph's visibility is sent again
        return self._draw(context)

    def _draw(self, context: Context) -> EventStatus:
        t = context.get_time()
        belief = self._belief_input.Eval(context)
        for i, p in enumerate(belief):
            self._draw_bar(i, p, t)
            if self._labels:
                self._draw_label(i, p, t)
        p_WE = self._X_WE_input.Eval(context).translation()
        for which in ("V_WE_user", "V_WE_assist"):
            v = np.asarray(self.GetInputPort(which).Eval(context))[3:]
            self._draw_arrow(which, p_WE, v, t)
        return EventStatus.Succeeded()

    def _draw_bar(self, goal: int, probability: float, t: float) -> None:
        mc = self._meshcat
        height = max(bar_height(probability, self._max_height), _MIN_SCALE)
        mc.SetProperty(self.bar_scale_path(goal), "scale", [1.0, 1.0, height], t)
        # The colour is written one component at a time into the mesh's material. Meshcat's
        # "color" property would be simpler but only works live: in a recording three.js looks
        # for a "color" on the group node, finds none, and the saved HTML keeps one colour.
        # "material.color[r]" is both a valid live property chain and a valid three.js track.
        rgb = srgb_to_linear(belief_color(probability)[:3])
        mesh = f"{self.bar_scale_path(goal)}/box/<object>"
        for channel, value in zip("rgb", rgb):
            mc.SetProperty(mesh, f"material.color[{channel}]", float(value), t)

    def _draw_arrow(self, which: str, p_WE: np.ndarray, v: np.ndarray, t: float) -> None:
        mc = self._meshcat
        path = self.arrow_path(which)
        speed = float(np.linalg.norm(v)) if np.all(np.isfinite(v)) else 0.0
        visible = speed > self._min_speed
        # Every property is set at every publish, hidden or not, so the recording has a frame
        # for each at each time and nothing is left to interpolate across a hidden stretch.
        mc.SetProperty(path, "visible", visible, t)
        R_WA, length = arrow_rotation(v * self._arrow_scale if visible else np.zeros(3))
        mc.SetTransform(path, RigidTransform(RotationMatrix(R_WA), p_WE), t)
        shaft, head_scale = arrow_parts(length, HEAD_LENGTH)
        mc.SetProperty(f"{path}/shaft", "scale", [1.0, 1.0, max(shaft, _MIN_SCALE)], t)
        mc.SetTransform(f"{path}/head", RigidTransform(_R_HEAD, [0.0, 0.0, length]), t)
        head_scale = max(head_scale, _MIN_SCALE)
        mc.SetProperty(f"{path}/head/cone", "scale", [head_scale] * 3, t)


def _glyph_image(character: str, width: int = 29) -> np.ndarray:
    """A number glyph's board: ``character`` dark on the light board, every digit as wide."""
    return text_board(character, LABEL_COLOR, height=48, width=width)
