"""The station's protection zone over the table, from the plant's geometry: the table top's
height and the arm's collision shapes (the hand in the end-effector frame, each other link in
its own), for :class:`~drake_sa.robot.systems.twist_to_pose_target.TwistToPoseTarget` and the
grasp targets (the math is in :mod:`drake_sa.robot.hull`)."""

from __future__ import annotations

import numpy as np
from pydrake.geometry import Box, Capsule, Cylinder, SceneGraph, Sphere
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import Body, Frame, ModelInstanceIndex
from pydrake.systems.framework import Context

from drake_sa.errors import ScenarioError
from drake_sa.robot.config import RobotConfig
from drake_sa.robot.hull import (
    Hull,
    box_shape,
    capsule_shape,
    cylinder_shape,
    lowest_point_height,
    sphere_shape,
)
from drake_sa.robot.systems.twist_to_pose_target import ProtectionZone


def table_top(plant: MultibodyPlant, scene_graph: SceneGraph) -> tuple[np.ndarray, np.ndarray]:
    """Centre (3,) of the table top's upper face and its half extents (2,) in x and y."""
    inspector = scene_graph.model_inspector()
    context = plant.CreateDefaultContext()
    table = plant.GetModelInstanceByName("table")
    body = plant.get_body(plant.GetBodyIndices(table)[0])
    for geometry_id in plant.GetCollisionGeometriesForBody(body):
        shape = inspector.GetShape(geometry_id)
        if inspector.GetName(geometry_id).split("::")[-1] == "top" and isinstance(shape, Box):
            X_WG = plant.EvalBodyPoseInWorld(context, body) @ inspector.GetPoseInFrame(
                geometry_id)
            size = np.array(shape.size())
            return X_WG.translation() + [0, 0, size[2] / 2], size[:2] / 2
    raise ScenarioError("directives: the table model has no box collision geometry named 'top'")


def _hand_bodies(plant: MultibodyPlant, body: Body) -> list[Body]:
    """The bodies welded to ``body`` (the end effector's: the last link) and every body beyond
    them in the kinematic tree (the fingers)."""
    bodies, grew = list(plant.GetBodiesWeldedTo(body)), True
    while grew:
        grew = False
        for index in plant.GetJointIndices(body.model_instance()):
            joint = plant.get_joint(index)
            if joint.parent_body() in bodies and joint.child_body() not in bodies:
                bodies.append(joint.child_body())
                grew = True
    return bodies


def collision_hull(plant: MultibodyPlant, scene_graph: SceneGraph, bodies: list[Body],
                   frame_F: Frame, context: Context) -> Hull:
    """The collision shapes of ``bodies`` in frame F, posed at ``context``."""
    inspector = scene_graph.model_inspector()
    parts = []
    for body in bodies:
        X_FB = plant.CalcRelativeTransform(context, frame_F, body.body_frame())
        for geometry_id in plant.GetCollisionGeometriesForBody(body):
            X_FG = X_FB @ inspector.GetPoseInFrame(geometry_id)
            R, p, shape = X_FG.rotation().matrix(), X_FG.translation(), inspector.GetShape(
                geometry_id)
            if isinstance(shape, Box):
                parts.append(box_shape(R, p, np.array(shape.size())))
            elif isinstance(shape, Capsule):
                parts.append(capsule_shape(R, p, shape.radius(), shape.length()))
            elif isinstance(shape, Cylinder):
                parts.append(cylinder_shape(R, p, shape.radius(), shape.length()))
            elif isinstance(shape, Sphere):
                parts.append(sphere_shape(p, shape.radius()))
            else:
                raise ScenarioError(
                    f"robot.table_clearance: the arm's collision geometry "
                    f"'{inspector.GetName(geometry_id)}' is a {type(shape).__name__}; the "
                    "protection zone supports Box, Capsule, Cylinder and Sphere (set "
                    "robot.table_clearance: null to go without it)")
    return Hull.concatenate(parts)


def protection_zone(plant: MultibodyPlant, scene_graph: SceneGraph, config: RobotConfig,
                    robot: ModelInstanceIndex) -> ProtectionZone | None:
    """The zone that keeps the arm ``robot.table_clearance`` above the table top (None without
    a clearance or a table). Besides the hand it protects every other link of the arm with
    collision geometry whose lowest point starts above that height: not the base, which
    stands at the table's height where the arm is mounted."""
    if config.table_clearance is None or not plant.HasModelInstanceNamed("table"):
        return None
    z_min = float(table_top(plant, scene_graph)[0][2] + config.table_clearance)
    context = plant.CreateDefaultContext()
    frame_E = plant.GetFrameByName(config.ee_frame, robot)
    hand = _hand_bodies(plant, frame_E.body())
    links = {}
    for index in plant.GetBodyIndices(robot):
        body = plant.get_body(index)
        if body in hand or not plant.GetCollisionGeometriesForBody(body):
            continue
        hull = collision_hull(plant, scene_graph, [body], body.body_frame(), context)
        X_WL = body.EvalPoseInWorld(context)
        if lowest_point_height(hull, X_WL.rotation().matrix(), X_WL.translation()) > z_min:
            links[body.name()] = hull
    # The hand in E, with the fingers where they start (differential IK holds them there).
    return ProtectionZone(collision_hull(plant, scene_graph, hand, frame_E, context), links, z_min)
