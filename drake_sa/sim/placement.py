"""Where a scenario's goal objects stand, checked when it is loaded, before anything is built:
each on the table top (not under it, not off its edge), clear of the robot's base and of the
other objects. Drake would simulate any of these (an object inside the table is pushed out at
the first step, one off the table falls to the floor, two at one point fly apart), and the trial
would go on with a scene nobody meant.

The shapes come from the models themselves, as the station reads them: an object's ``main``
collision primitive (:func:`drake_sa.sim.station.object_geometry`), the table's ``top`` box
and the robot base link's collision cylinder or box. Each model file is parsed once per
process (Drake's SDFormat parser takes about 50 ms a file). The poses are the directives' own:
an object's ``default_free_body_pose`` in the world, the table's and the robot's welds to the
world. What this cannot place (a pose in another frame, a random distribution, a number that is
not finite, a model without those shapes) is left to the other checks and the station.
"""

from __future__ import annotations

import dataclasses
import functools
import typing

import numpy as np
from pydrake.geometry import Box, Cylinder, SceneGraph
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant

from drake_sa.autonomy.grasps import ObjectGeometry, box_box_gap, box_circle_gap

if typing.TYPE_CHECKING:
    from drake_sa.sim.scenario import Scenario

#: Name of the table's model instance and of its top's collision box (as protection_zone reads).
TABLE = "table"
TABLE_TOP = "top"
#: How far an object's bottom may sink into the table top [m]: contact settles objects within
#: a millimetre of the top, so a scene written from a settled state still passes.
SINK_TOLERANCE = 0.002

Fail = typing.Callable[[str, str], typing.NoReturn]


@dataclasses.dataclass(frozen=True)
class _Shape:
    """A model's collision primitive in its body's frame (kind and size as ObjectGeometry's)."""

    body: str
    kind: str
    size: tuple[float, ...]
    X_BG: np.ndarray  # (4, 4)


def _shape_of(plant: MultibodyPlant, scene_graph: SceneGraph, body, name: str | None
              ) -> _Shape | None:
    """The body's collision Box or Cylinder named ``name`` (any, if None)."""
    inspector = scene_graph.model_inspector()
    for geometry_id in plant.GetCollisionGeometriesForBody(body):
        if name is not None and inspector.GetName(geometry_id).split("::")[-1] != name:
            continue
        shape = inspector.GetShape(geometry_id)
        if isinstance(shape, Cylinder):
            size = (shape.radius(), shape.length())
        elif isinstance(shape, Box):
            size = tuple(shape.size())
        else:
            continue
        kind = "cylinder" if isinstance(shape, Cylinder) else "box"
        return _Shape(body.name(), kind, size, inspector.GetPoseInFrame(geometry_id).GetAsMatrix4())
    return None


@functools.lru_cache(maxsize=64)
def _model_shape(url: str, body_name: str | None, geometry: str | None) -> _Shape | None:
    """The collision primitive ``geometry`` of body ``body_name`` (the first body if None) of
    the model at ``url``; None if the file cannot be parsed or has no such primitive (the
    station then reports it, as before)."""
    from drake_sa.sim.station import make_parser

    plant, scene_graph = MultibodyPlant(time_step=0.0), SceneGraph()
    plant.RegisterAsSourceForSceneGraph(scene_graph)
    try:
        instance, = make_parser(plant).AddModels(url=url)
    except (RuntimeError, ValueError):
        return None
    bodies = [plant.get_body(b) for b in plant.GetBodyIndices(instance)]
    bodies = [b for b in bodies if body_name is None or b.name() == body_name]
    return _shape_of(plant, scene_graph, bodies[0], geometry) if bodies else None


def _world_pose(transform) -> np.ndarray | None:
    """A directive's Transform as a (4, 4) pose in the world, or None if it is not a fixed pose
    in the world (another base frame, a distribution)."""
    if transform is None:
        return np.eye(4)
    if transform.base_frame not in (None, "", "world") or not transform.IsDeterministic():
        return None
    X = transform.GetDeterministicValue().GetAsMatrix4()
    return X if np.all(np.isfinite(X)) else None  # a .nan is reported with its own line


def _posed(shape: _Shape, X_WB: np.ndarray) -> ObjectGeometry:
    X_WG = RigidTransform(X_WB) @ RigidTransform(shape.X_BG)
    return ObjectGeometry(shape.kind, np.array(shape.size), X_WG.translation().copy(),
                          X_WG.rotation().matrix().copy())


def _weld(scenario: Scenario, model: str):
    """The directive that welds ``model`` to something, if any."""
    return next((d.add_weld for d in scenario.directives
                 if d.add_weld and d.add_weld.child.split("::")[0] == model), None)


def _welded(scenario: Scenario, model: str) -> np.ndarray | None:
    """The world pose of ``model``'s weld to the world (None: not welded to the world)."""
    weld = _weld(scenario, model)
    return _world_pose(weld.X_PC) if weld is not None and weld.parent == "world" else None


def _extent(geometry: ObjectGeometry) -> tuple[float, float]:
    """Bottom and top heights of an upright primitive."""
    half = 0.5 * (geometry.size[1] if geometry.kind == "cylinder" else geometry.size[2])
    return float(geometry.p_WG[2] - half), float(geometry.p_WG[2] + half)


def footprint_gap(a: ObjectGeometry, b: ObjectGeometry) -> float:
    """The distance between two upright primitives' footprints seen from above, negative when
    they overlap (circles for cylinders, rectangles for boxes)."""
    if a.kind == "cylinder" and b.kind == "cylinder":
        return float(np.linalg.norm(a.p_WG[:2] - b.p_WG[:2]) - a.size[0] - b.size[0])
    if a.kind == "cylinder":
        a, b = b, a
    if b.kind == "cylinder":
        return box_circle_gap(a.p_WG[:2], a.R_WG[:2, :2], 0.5 * a.size[:2], b.p_WG[:2],
                              float(b.size[0]))
    return box_box_gap(a.p_WG[:2], a.R_WG[:2, :2], 0.5 * a.size[:2], b.p_WG[:2],
                       b.R_WG[:2, :2], 0.5 * b.size[:2])


def _inside_top(geometry: ObjectGeometry, top: ObjectGeometry) -> bool:
    """Whether an upright primitive's footprint lies within the table top's rectangle."""
    local = top.R_WG[:2, :2].T @ (geometry.p_WG[:2] - top.p_WG[:2])
    if geometry.kind == "cylinder":
        reach = np.full(2, geometry.size[0])
    else:
        R = top.R_WG[:2, :2].T @ geometry.R_WG[:2, :2]
        reach = np.abs(R) @ (0.5 * geometry.size[:2])
    return bool(np.all(np.abs(local) + reach <= 0.5 * top.size[:2] + 1e-9))


def _table_top(scenario: Scenario) -> ObjectGeometry | None:
    add = next((d.add_model for d in scenario.directives
                if d.add_model and d.add_model.name == TABLE), None)
    X_WB = _welded(scenario, TABLE) if add else None
    shape = _model_shape(add.file, None, TABLE_TOP) if X_WB is not None else None
    if shape is None or shape.kind != "box":
        return None
    return _posed(shape, X_WB)


def _robot_base(scenario: Scenario) -> ObjectGeometry | None:
    robot = scenario.robot
    add = next((d.add_model for d in scenario.directives
                if d.add_model and d.add_model.name == robot.model_instance), None)
    X_WB = _welded(scenario, robot.model_instance) if add else None
    shape = _model_shape(add.file, robot.base_frame, None) if X_WB is not None else None
    return _posed(shape, X_WB) if shape is not None else None


def _goal_objects(scenario: Scenario) -> list[tuple[str, str, ObjectGeometry]]:
    """(name, directive key, posed main primitive) of each goal object placed in the world."""
    from drake_sa.sim.station import MAIN_GEOMETRY

    goals = {g.object for g in scenario.goals}
    placed = []
    for i, directive in enumerate(scenario.directives):
        add = directive.add_model
        if not add or add.name not in goals or _weld(scenario, add.name) is not None:
            continue  # a welded goal object stands where its weld says: not placed here
        shape = _model_shape(add.file, None, MAIN_GEOMETRY)
        if shape is None:
            continue
        key = f"directives[{i}].add_model"
        pose = add.default_free_body_pose.get(shape.body)
        X_WB = _world_pose(pose)
        if X_WB is None:
            continue
        if pose is not None:
            key += f".default_free_body_pose.{shape.body}"
        placed.append((add.name, key, _posed(shape, X_WB)))
    return placed


def _where(geometry: ObjectGeometry) -> str:
    x, y = geometry.p_WG[:2]
    return f"({x:.3g}, {y:.3g}) m"


def check_placement(scenario: Scenario, fail: Fail) -> None:
    """Calls ``fail(key, why)`` at the first goal object that is not on the table top, clear of
    the robot's base and of the goal objects before it. With ``layout.randomize`` the objects'
    places are drawn in the layout's region, so the region must lie on the table top instead
    (their heights are still the directives')."""
    top = _table_top(scenario)
    base = _robot_base(scenario)
    randomize = scenario.layout.randomize
    if top is not None and randomize:
        for key in ("layout.region_min", "layout.region_max"):
            corner = ObjectGeometry("cylinder", np.array([0.0, 0.0]),
                                    np.array([*getattr(scenario.layout, key.split(".")[1]), 0.0]),
                                    np.eye(3))
            if not _inside_top(corner, top):
                fail(key, f"{list(getattr(scenario.layout, key.split('.')[1]))} is not on "
                     f"the table top ({_top_extent(top)})")
    before: list[tuple[str, ObjectGeometry]] = []
    for name, key, geometry in _goal_objects(scenario):
        bottom, height_top = _extent(geometry)
        if top is not None:
            table_z = float(top.p_WG[2] + 0.5 * top.size[2])
            if bottom < table_z - SINK_TOLERANCE:
                fail(key, f"'{name}' is under the table top: its bottom is at z = {bottom:.3g} m,"
                     f" the top at {table_z:.3g} m")
        if randomize:
            continue
        if base is not None:
            base_bottom, base_top = _extent(base)
            heights_meet = bottom < base_top and height_top > base_bottom
            if heights_meet and footprint_gap(geometry, base) < 0:
                fail(key, f"'{name}' at {_where(geometry)} is inside the robot's base (at "
                     f"{_where(base)}, {scenario.robot.base_frame})")
        if top is not None and not _inside_top(geometry, top):
            fail(key, f"'{name}' at {_where(geometry)} is not on the table top (its footprint "
                 f"must lie within {_top_extent(top)})")
        for other, placed in before:
            other_bottom, other_top = _extent(placed)
            heights_meet = bottom < other_top and height_top > other_bottom
            if heights_meet and footprint_gap(geometry, placed) < 0:
                fail(key, f"'{name}' at {_where(geometry)} overlaps '{other}' at "
                     f"{_where(placed)}")
        before.append((name, geometry))


def _top_extent(top: ObjectGeometry) -> str:
    """The table top's x and y ranges, for a message (its edges if it is not turned)."""
    lo = top.p_WG[:2] - 0.5 * top.size[:2]
    hi = top.p_WG[:2] + 0.5 * top.size[:2]
    return f"x in [{lo[0]:.3g}, {hi[0]:.3g}] m, y in [{lo[1]:.3g}, {hi[1]:.3g}] m"
