"""The station: the JACO on its table, servoed through differential IK, built from a scenario.

This is drake-sa's ``MakeHardwareStation``: one function turns a :class:`Scenario` into a
Diagram whose single ``V_WE_command`` input (the end-effector twist) is where user and
assistance commands enter, and whose outputs are what the rest of the system observes.
"""

from __future__ import annotations

import dataclasses
import functools
import logging
import typing

import numpy as np
from pydrake.geometry import (
    Box,
    Cylinder,
    Meshcat,
    MeshcatVisualizer,
    MeshcatVisualizerParams,
    Role,
    SceneGraph,
)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.inverse_kinematics import (
    DifferentialInverseKinematicsIntegrator,
    DifferentialInverseKinematicsParameters,
)
from pydrake.multibody.parsing import ModelDirectives, Parser, ProcessModelDirectives
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlant
from pydrake.multibody.tree import Body, JointActuatorIndex, ModelInstanceIndex, PdControllerGains
from pydrake.systems.controllers import InverseDynamics
from pydrake.systems.framework import Context, Diagram, DiagramBuilder

from drake_sa.autonomy.grasps import (
    CrowdedLayout,
    ObjectGeometry,
    grasp_targets,
    hand_way_in_clearances,
    pre_grasp_positions,
    sample_layout,
)
from drake_sa.common.paths import MODELS_DIR
from drake_sa.common.seeding import random_stream
from drake_sa.errors import ScenarioError, UnreachableGoal
from drake_sa.gaze.systems.world_camera import add_world_camera, world_camera_intrinsics
from drake_sa.humans.systems.head_pose_source import HeadPoseSource
from drake_sa.robot.hull import lift_above
from drake_sa.robot.protection_zone import protection_zone
from drake_sa.robot.reachability import reachable_targets
from drake_sa.robot.systems.end_effector_pose import EndEffectorPose
from drake_sa.robot.systems.following_error_guard import FollowingErrorGuard
from drake_sa.robot.systems.joint_limit_monitor import JointLimitMonitor
from drake_sa.robot.systems.servo_reference import ServoReference
from drake_sa.robot.systems.twist_to_pose_target import ProtectionZone, TwistToPoseTarget
from drake_sa.sim.scenario import Scenario

_log = logging.getLogger(__name__)

#: Name of the collision geometry whose shape describes an object (see models/scene).
MAIN_GEOMETRY = "main"
#: Models the world camera does not render (their visuals keep the illustration role, so
#: Meshcat still shows them). The floor is only ever the background of the head's view; the
#: renderer's clear colour (``world_camera.CLEAR_COLOR``, the floor's grey as rendered) stands
#: in for it, and a cleared pixel costs the software renderer far less than a shaded one.
CAMERA_HIDDEN_MODELS = ("floor",)


@dataclasses.dataclass
class Goal:
    """A candidate goal: an object and its reachable grasp targets in the world frame."""

    name: str
    geometry: ObjectGeometry
    p_WT: np.ndarray  # (T, 3)
    R_WT: np.ndarray  # (T, 3, 3)


@dataclasses.dataclass
class Station:
    """The built station and the handles the rest of drake-sa needs."""

    diagram: Diagram
    plant: MultibodyPlant
    scene_graph: SceneGraph
    #: The arm alone (no table, no objects), for kinematics in controllers and IK.
    control_plant: MultibodyPlant
    robot: ModelInstanceIndex
    goals: list[Goal]
    #: The arm's initial joint positions (arm joints then fingers).
    q0: np.ndarray
    diff_ik: DifferentialInverseKinematicsIntegrator
    #: The servo's desired state (the system named ``desired_state``).
    interpolator: ServoReference
    #: With gaze: the world camera's intrinsics (3, 3), OpenCV convention; else None.
    camera_K: np.ndarray | None = None
    #: The safety monitor (its outputs are the trial's joint-limit metrics).
    monitor: JointLimitMonitor | None = None

    def initialize(self, root_context: Context) -> None:
        """Starts the commanded configuration at the arm's initial configuration."""
        self.diff_ik.SetPositions(self.diff_ik.GetMyMutableContextFromRoot(root_context), self.q0)
        self.interpolator.set_initial_position(
            self.interpolator.GetMyMutableContextFromRoot(root_context), self.q0)


def make_parser(plant: MultibodyPlant) -> Parser:
    """A parser that knows the ``drake_sa_models`` package."""
    parser = Parser(plant)
    parser.package_map().AddPackageXml(str(MODELS_DIR / "package.xml"))
    return parser


def _main_collision(plant: MultibodyPlant, scene_graph: SceneGraph,
                    instance: ModelInstanceIndex) -> tuple[Body, str, np.ndarray, RigidTransform]:
    """The body, primitive kind, size and pose X_BG of an object's main collision geometry."""
    inspector = scene_graph.model_inspector()
    name = plant.GetModelInstanceName(instance)
    for body_index in plant.GetBodyIndices(instance):
        body = plant.get_body(body_index)
        for geometry_id in plant.GetCollisionGeometriesForBody(body):
            if inspector.GetName(geometry_id).split("::")[-1] != MAIN_GEOMETRY:
                continue
            shape = inspector.GetShape(geometry_id)
            if isinstance(shape, Cylinder):
                kind, size = "cylinder", np.array([shape.radius(), shape.length()])
            elif isinstance(shape, Box):
                kind, size = "box", np.array(shape.size())
            else:
                raise ScenarioError(f"goal '{name}': its '{MAIN_GEOMETRY}' collision geometry "
                                    f"is a {type(shape).__name__}; only Cylinder and Box are "
                                    "supported for grasp generation")
            return body, kind, size, inspector.GetPoseInFrame(geometry_id)
    raise ScenarioError(f"goal '{name}': the model has no collision geometry named "
                        f"'{MAIN_GEOMETRY}' to generate grasps from")


def object_geometry(plant: MultibodyPlant, scene_graph: SceneGraph,
                    instance: ModelInstanceIndex, context: Context | None = None
                    ) -> ObjectGeometry:
    """The posed main collision primitive of one object (at its default pose without context)."""
    body, kind, size, X_BG = _main_collision(plant, scene_graph, instance)
    X_WB = (plant.EvalBodyPoseInWorld(context, body) if context is not None
            else plant.GetDefaultFloatingBaseBodyPose(body))
    X_WG = X_WB @ X_BG
    return ObjectGeometry(kind, size, X_WG.translation().copy(), X_WG.rotation().matrix().copy())


#: The arm's joints (then the fingers, which differential IK holds where they start).
ARM_JOINTS = 7

#: A randomised layout is redrawn this often at most until every goal keeps a grasp. Each draw
#: has its own seeded stream, so a larger cap changes no layout found within a smaller one. The
#: dense table takes 4.1 draws on average since a grasp must leave the wrist's way in clear
#: (2.2 before), up to 18 (its seeds 0-39 and study scenes 0-39): at about 1 draw in 4 fitting,
#: 20 would run out for 1 layout in 300, 50 for 1 in 2 million (a region that can never fit
#: its goals then takes 50 draws, some seconds of IK, to say so).
MAX_LAYOUT_ATTEMPTS = 50


def layout_seed(scenario: Scenario) -> int:
    """The seed the object layout is drawn from: its own, else the scenario's."""
    return scenario.seed if scenario.layout.seed is None else scenario.layout.seed


def _randomize_layout(plant: MultibodyPlant, scene_graph: SceneGraph, scenario: Scenario,
                      instances: list[ModelInstanceIndex], attempt: int) -> None:
    """Resamples the goal objects' poses from the scenario's seed (upright, no overlaps)."""
    geometries = [object_geometry(plant, scene_graph, i) for i in instances]
    rng = random_stream(layout_seed(scenario), f"layout/{attempt}")
    layout = scenario.layout
    try:
        xy, yaw = sample_layout(rng, np.array([g.footprint_radius for g in geometries]),
                                np.array(layout.region_min), np.array(layout.region_max),
                                layout.min_gap)
    except CrowdedLayout:
        raise  # this draw only: the caller draws another
    except ValueError as e:
        raise ScenarioError(f"layout: {e}") from None
    for instance, (x, y), psi in zip(instances, xy, yaw):
        body = plant.get_body(plant.GetBodyIndices(instance)[0])
        z = plant.GetDefaultFloatingBaseBodyPose(body).translation()[2]
        plant.SetDefaultFloatingBaseBodyPose(body, RigidTransform(RotationMatrix.MakeZRotation(psi),
                                                          [x, y, z]))


def _robot_url(scenario: Scenario) -> str:
    """The model file the directives add the robot from."""
    return next(d.add_model.file for d in scenario.directives
                if d.add_model and d.add_model.name == scenario.robot.model_instance)


def _make_control_plant(scenario: Scenario, X_WB: RigidTransform) -> MultibodyPlant:
    """The arm alone, welded where it stands in the scene, for kinematics and IK."""
    control_plant = MultibodyPlant(time_step=0.0)
    robot, = make_parser(control_plant).AddModels(url=_robot_url(scenario))
    control_plant.WeldFrames(control_plant.world_frame(),
                             control_plant.GetFrameByName(scenario.robot.base_frame, robot), X_WB)
    control_plant.Finalize()
    return control_plant


def _robot_instance(plant: MultibodyPlant, scenario: Scenario) -> ModelInstanceIndex:
    if not plant.HasModelInstanceNamed(scenario.robot.model_instance):
        raise ScenarioError(f"robot.model_instance: the directives add no model named "
                            f"'{scenario.robot.model_instance}'")
    return plant.GetModelInstanceByName(scenario.robot.model_instance)


def _set_servo_gains(plant: MultibodyPlant, robot: ModelInstanceIndex, scenario: Scenario
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Sets the actuators' PD gains and returns them (kp, kd), in the actuators' order."""
    actuators = [a for a in map(JointActuatorIndex, range(plant.num_actuators()))
                 if plant.get_joint_actuator(a).model_instance() == robot]
    kp, kd = scenario.robot.kp, scenario.robot.kd
    if len(kp) != len(actuators):
        raise ScenarioError(f"robot.kp: {len(kp)} gains given, the robot has "
                            f"{len(actuators)} actuators")
    for index, p, d in zip(actuators, kp, kd):
        plant.get_joint_actuator(index).set_controller_gains(PdControllerGains(p=p, d=d))
    return np.array(kp, float), np.array(kd, float)


def _check_actuation_order(plant: MultibodyPlant, robot: ModelInstanceIndex) -> None:
    """The servo's reference gives the gains and limits in the order of the robot's
    velocities: every joint actuated, the actuators in joint order (the URDF's)."""
    starts = [plant.get_joint_actuator(a).joint().velocity_start()
              for a in map(JointActuatorIndex, range(plant.num_actuators()))
              if plant.get_joint_actuator(a).model_instance() == robot]
    if starts != sorted(starts) or len(starts) != plant.num_velocities(robot):
        raise ScenarioError("robot.model_instance: the servo needs one actuator per joint of "
                            "the robot, in the order of its joints")


def _diff_ik_parameters(control_plant: MultibodyPlant, scenario: Scenario, q0: np.ndarray
                        ) -> DifferentialInverseKinematicsParameters:
    nq, nv = control_plant.num_positions(), control_plant.num_velocities()
    params = DifferentialInverseKinematicsParameters(nq, nv)
    params.set_nominal_joint_position(q0)
    arm = np.arange(nv) < 7
    # Arm commands stay a degree inside the limits, so the servo's tracking error never takes
    # the arm itself past them (the fingers are held where they start).
    margin = np.where(arm, np.radians(1.0), 0.0)
    params.set_joint_position_limits((control_plant.GetPositionLowerLimits() + margin,
                                      control_plant.GetPositionUpperLimits() - margin))
    v_max = scenario.robot.velocity_limit_fraction * control_plant.GetVelocityUpperLimits()
    # The fingers stay where they start: only the arm's seven joints serve the twist.
    v_max = np.where(arm, v_max, 0.0)
    params.set_joint_velocity_limits((-v_max, v_max))
    # A gentle pull toward the nominal posture in the arm's null space keeps the elbow tidy.
    params.set_joint_centering_gain(np.diag(np.where(arm, 0.5, 0.0)))
    return params


def build_station(scenario: Scenario, meshcat: Meshcat | None = None,
                  with_gaze: bool = False) -> Station:
    """Builds the station diagram (plant, scene graph, servo, differential IK, visualiser).

    ``with_gaze`` adds the user's head as a moving SceneGraph frame (input ``X_WH``) and, with
    ``gaze.localization: detected``, the world camera riding on it (output ``world_image``).
    """
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(scenario.plant_config, builder)
    try:
        ProcessModelDirectives(ModelDirectives(directives=scenario.directives), plant,
                               make_parser(plant))
    except RuntimeError as e:  # Drake's parser: a missing file, a bad frame name, ...
        raise ScenarioError(f"directives: {str(e).splitlines()[0]}") from None
    robot = _robot_instance(plant, scenario)
    kp, kd = _set_servo_gains(plant, robot, scenario)
    for goal in scenario.goals:
        if not plant.HasModelInstanceNamed(goal.object):
            raise ScenarioError(f"goals: the directives add no model named '{goal.object}'")
    goal_instances = [plant.GetModelInstanceByName(g.object) for g in scenario.goals]
    plant.Finalize()
    _check_actuation_order(plant, robot)
    _hide_from_cameras(plant, scene_graph, CAMERA_HIDDEN_MODELS)

    context = plant.CreateDefaultContext()
    q0 = plant.GetPositions(context, robot)
    ee_frame = plant.GetFrameByName(scenario.robot.ee_frame, robot)
    X_WB = plant.GetFrameByName(scenario.robot.base_frame, robot).CalcPoseInWorld(context)
    control_plant = _make_control_plant(scenario, X_WB)
    zone = protection_zone(plant, scene_graph, scenario.robot, robot)
    # What IK's answers depend on besides the target: the arm's model and where it stands.
    arm_key = (_robot_url(scenario), scenario.robot.base_frame, X_WB.GetAsMatrix4().tobytes())
    make_goals = functools.partial(_make_goals, plant, scene_graph, scenario=scenario,
                                   instances=goal_instances, control_plant=control_plant, q0=q0,
                                   arm_key=arm_key, zone=zone)
    goals = (_draw_reachable_layout(plant, scene_graph, scenario, goal_instances, make_goals)
             if scenario.layout.randomize else make_goals(context))

    period = scenario.controller.control_period
    diff_ik = builder.AddNamedSystem("diff_ik", DifferentialInverseKinematicsIntegrator(
        control_plant, control_plant.world_frame(),
        control_plant.GetFrameByName(scenario.robot.ee_frame), period,
        _diff_ik_parameters(control_plant, scenario, q0)))
    twist_to_pose = builder.AddNamedSystem("twist_to_pose", TwistToPoseTarget(
        control_plant, "world", scenario.robot.ee_frame, period, zone, ARM_JOINTS,
        (q0, np.diag(diff_ik.get_parameters().get_joint_centering_gain()))))
    builder.Connect(twist_to_pose.GetOutputPort("X_AE_desired"),
                    diff_ik.GetInputPort("X_AE_desired"))
    builder.Connect(diff_ik.GetOutputPort("joint_positions"),
                    twist_to_pose.GetInputPort("q_commanded"))
    ik = diff_ik.get_parameters()
    lower, upper = ik.get_joint_position_limits()
    upper_v = ik.get_joint_velocity_limits()[1]
    guard = builder.AddNamedSystem("following_error_guard", FollowingErrorGuard(
        scenario.robot.max_following_error, period, lower, upper, held=upper_v == 0.0))
    builder.Connect(diff_ik.GetOutputPort("joint_positions"), guard.GetInputPort("q_commanded"))
    builder.Connect(plant.get_state_output_port(robot), guard.GetInputPort("robot_state"))
    builder.Connect(guard.GetOutputPort("restart_state"), diff_ik.GetInputPort("robot_state"))
    builder.Connect(guard.GetOutputPort("use_robot_state"),
                    diff_ik.GetInputPort("use_robot_state"))
    # The servo's reference: a trajectory through diff IK's configurations within its speed
    # caps and the joints' acceleration limits, restarted with the guard, asking the PD servo
    # for no speed past the URDF's limits; it brings the arm to rest on a safety stop.
    v_limits = control_plant.GetVelocityUpperLimits()
    interpolator = builder.AddNamedSystem("desired_state", ServoReference(
        period, v_limits, upper_v, kp, kd, lower, upper, scenario.robot.contact_speed_fraction,
        scenario.plant_config.time_step))
    builder.Connect(diff_ik.GetOutputPort("joint_positions"),
                    interpolator.GetInputPort("q_commanded"))
    for name in ("use_robot_state", "restart_state"):
        builder.Connect(guard.GetOutputPort(name), interpolator.GetInputPort(name))
    builder.Connect(plant.get_state_output_port(robot), interpolator.GetInputPort("robot_state"))
    builder.Connect(plant.get_generalized_contact_forces_output_port(robot),
                    interpolator.GetInputPort("external_torque"))
    builder.Connect(interpolator.GetOutputPort("desired_state"),
                    plant.get_desired_state_input_port(robot))
    # The safety monitor: the arm's measured speeds and positions against the URDF's limits.
    monitor = builder.AddNamedSystem("joint_limit_monitor", JointLimitMonitor(
        period, v_limits[:ARM_JOINTS], control_plant.GetPositionLowerLimits()[:ARM_JOINTS],
        control_plant.GetPositionUpperLimits()[:ARM_JOINTS], control_plant.num_positions()))
    builder.Connect(plant.get_state_output_port(robot), monitor.GetInputPort("robot_state"))
    builder.Connect(monitor.GetOutputPort("V_WE_safe"), twist_to_pose.GetInputPort("V_AE_command"))
    builder.Connect(monitor.GetOutputPort("stopped"), interpolator.GetInputPort("stop"))
    # Feed-forward on top of the actuators' PD servo: the arm's inverse dynamics at the
    # reference's acceleration (gravity, as the real arm's firmware compensates, plus
    # M(q)·a + C(q, v)·v). Gravity alone left the inertial coupling to the PD: a joint
    # accelerating at the reference's limit pushed the others up to 11% of their speed limit
    # past the speed asked for (the servo reference's docstring has the measurements).
    feed_forward = builder.AddNamedSystem("inverse_dynamics", InverseDynamics(
        control_plant, InverseDynamics.InverseDynamicsMode.kInverseDynamics))
    builder.Connect(plant.get_state_output_port(robot),
                    feed_forward.get_input_port_estimated_state())
    builder.Connect(interpolator.GetOutputPort("desired_acceleration"),
                    feed_forward.get_input_port_desired_acceleration())
    builder.Connect(feed_forward.get_output_port_generalized_force(),
                    plant.get_actuation_input_port(robot))
    ee_pose = builder.AddNamedSystem("ee_pose", EndEffectorPose(ee_frame.body()))
    builder.Connect(plant.get_body_poses_output_port(), ee_pose.GetInputPort("body_poses"))
    camera_K = None
    if with_gaze:
        camera_K = _add_head_and_camera(builder, scene_graph, scenario)
    if meshcat is not None:
        MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat,
                                       MeshcatVisualizerParams(role=Role.kIllustration))

    builder.ExportInput(monitor.GetInputPort("V_WE_command"), "V_WE_command")
    builder.ExportOutput(ee_pose.GetOutputPort("X_WE"), "X_WE")
    builder.ExportOutput(ee_pose.GetOutputPort("pose"), "ee_pose")
    builder.ExportOutput(plant.get_state_output_port(robot), "robot_state")
    builder.ExportOutput(diff_ik.GetOutputPort("joint_positions"), "q_commanded")
    builder.ExportOutput(guard.GetOutputPort("resets"), "following_error_resets")
    builder.ExportOutput(plant.get_body_poses_output_port(), "body_poses")
    builder.ExportOutput(scene_graph.get_query_output_port(), "query_object")
    diagram = builder.Build()
    diagram.set_name("station")
    return Station(diagram, plant, scene_graph, control_plant, robot, goals, q0, diff_ik,
                   interpolator, camera_K, monitor)


def _hide_from_cameras(plant: MultibodyPlant, scene_graph: SceneGraph,
                       models: typing.Iterable[str]) -> None:
    """Removes the perception role from the visuals of ``models`` (those the plant has)."""
    inspector = scene_graph.model_inspector()
    for name in models:
        if not plant.HasModelInstanceNamed(name):
            continue
        for body_index in plant.GetBodyIndices(plant.GetModelInstanceByName(name)):
            for geometry_id in plant.GetVisualGeometriesForBody(plant.get_body(body_index)):
                if inspector.GetPerceptionProperties(geometry_id) is not None:
                    scene_graph.RemoveRole(plant.get_source_id(), geometry_id, Role.kPerception)


def _add_head_and_camera(builder: DiagramBuilder, scene_graph: SceneGraph,
                         scenario: Scenario) -> np.ndarray:
    """The user's head (input X_WH) and, when detecting tags, its world camera; returns K."""
    gaze = scenario.gaze
    head = builder.AddNamedSystem("head", HeadPoseSource(scene_graph))
    builder.Connect(head.GetOutputPort("geometry_pose"),
                    scene_graph.get_source_pose_port(head.source_id))
    builder.ExportInput(head.GetInputPort("X_WH"), "X_WH")
    fov_y = np.radians(gaze.fov_y_deg)
    if gaze.localization != "detected":
        return world_camera_intrinsics(gaze.width, gaze.height, fov_y)
    camera, K = add_world_camera(builder, scene_graph, head.frame_id, gaze.width, gaze.height,
                                 fov_y, gaze.fps, renderer=gaze.renderer)
    builder.ExportOutput(camera.color_image_output_port(), "world_image")
    return K


def _draw_reachable_layout(plant: MultibodyPlant, scene_graph: SceneGraph, scenario: Scenario,
                           instances: list[ModelInstanceIndex],
                           make_goals: typing.Callable[[Context], list[Goal]]) -> list[Goal]:
    """Draws layouts until every goal keeps a grasp; the seed fixes the whole sequence."""
    for attempt in range(MAX_LAYOUT_ATTEMPTS):
        try:
            _randomize_layout(plant, scene_graph, scenario, instances, attempt)
            goals = make_goals(plant.CreateDefaultContext())
        except (CrowdedLayout, UnreachableGoal) as e:
            _log.debug("layout %d of seed %d: %s; drawing another", attempt,
                       layout_seed(scenario), e)
            continue
        if attempt:
            _log.info("layout of seed %d: draw %d fits (in the earlier ones the objects were "
                      "crowded or a goal had no grasp in reach with the wrist clear)",
                      layout_seed(scenario), attempt + 1)
        return goals
    raise ScenarioError(f"layout: no layout in {MAX_LAYOUT_ATTEMPTS} draws for this seed fits "
                        "and leaves every goal a grasp the arm reaches with the wrist clear of "
                        "the other objects; enlarge or move layout.region_min/max, or change "
                        "layout.min_gap")


def _make_goals(plant: MultibodyPlant, scene_graph: SceneGraph, context: Context, *,
                scenario: Scenario, instances: list[ModelInstanceIndex],
                control_plant: MultibodyPlant, q0: np.ndarray, arm_key: tuple,
                zone: ProtectionZone | None) -> list[Goal]:
    geometries = [object_geometry(plant, scene_graph, i, context) for i in instances]
    goals, kept = [], []
    for g, (config, geometry) in enumerate(zip(scenario.goals, geometries)):
        p_WT, R_WT = grasp_targets(geometry, config.grasp, config.num_side_grasps)
        if zone is not None:
            # A grasp low on a short object would put the open fingers into the table (the
            # cup's side grasps by 5 mm, the phone's top grasp by 1 mm): it is raised to where
            # the protection zone lets the hand go.
            p_WT = lift_above(zone.hand, R_WT, p_WT, zone.z_min)
        # A grasp counts when the hand gets into it past the other goals' objects (a neighbour
        # where the wrist must be jams the hand, or is bulldozed aside; one under a finger coming
        # down from above holds the hand up), and the arm reaches it and the pre-grasp it is
        # approached from.
        others = geometries[:g] + geometries[g + 1:]
        keep = np.all(hand_way_in_clearances(p_WT, R_WT, others) > 0.0, axis=1)
        for p_W in (p_WT, pre_grasp_positions(p_WT, R_WT)):
            keep[keep] = reachable_targets(control_plant, scenario.robot.ee_frame, q0,
                                           p_W[keep], R_WT[keep], arm_key)
        if not np.any(keep):
            raise UnreachableGoal(f"goal '{config.object}': none of its {len(p_WT)} grasp targets "
                                  "(with its pre-grasp) is reachable by the arm with the wrist "
                                  "clear of the other objects; move the object")
        goals.append(Goal(config.object, geometry, p_WT[keep], R_WT[keep]))
        kept.append(f"{config.object} {int(np.sum(keep))}/{len(keep)}")
    # Grasps out of the arm's reach or blocked by a neighbour are normal (the far side of an
    # object, a side facing another); one line says so.
    _log.info("grasp targets within reach and clear: %s", ", ".join(kept))
    return goals
