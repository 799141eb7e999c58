"""The one place that assembles a trial's diagram from a scenario and a condition.

Station (plant, servo, differential IK, optionally the head and its world camera) + the user
(simulated, or a person at Meshcat) + the joystick gate + the gaze pipeline + the goal belief
+ the assistance + Meshcat decorations + the loggers that trial.py turns into traces.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
from pydrake.geometry import Meshcat, MeshcatVisualizer
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, VectorLogSink

from drake_sa.autonomy.goal_policy import TargetSet
from drake_sa.autonomy.systems.shared_autonomy import (
    add_assistance,
    add_goal_belief,
    add_goal_evaluator,
)
from drake_sa.common.seeding import random_stream
from drake_sa.errors import ScenarioError
from drake_sa.humans.joystick import joystick_scaling
from drake_sa.humans.systems.assistance_gate import AssistanceGate
from drake_sa.humans.systems.person import add_person
from drake_sa.humans.systems.trial_clock import TrialClock
from drake_sa.sim.conditions import Condition
from drake_sa.sim.gaze_pipeline import GazePorts, add_gaze_pipeline
from drake_sa.sim.scenario import Scenario
from drake_sa.sim.station import Station, build_station
from drake_sa.viz.live_view import mark_goal
from drake_sa.viz.systems.belief_display import BeliefDisplay


@dataclasses.dataclass
class TrialDiagram:
    """The built diagram of one trial and what running it needs."""

    diagram: Diagram
    station: Station
    condition: str
    #: Index into ``station.goals`` of the user's (private) goal.
    true_goal: int
    logs: dict[str, VectorLogSink]
    visualizer: MeshcatVisualizer | None
    gaze: GazePorts | None = None
    #: With a person at Meshcat: the time limit, counted from their first input.
    clock: TrialClock | None = None


def user_goal_index(scenario: Scenario) -> int:
    """The user's goal: the scenario's, or one drawn from the seed."""
    names = [g.object for g in scenario.goals]
    if scenario.user.goal:
        return names.index(scenario.user.goal)
    return int(random_stream(scenario.seed, "user_goal").integers(len(names)))


def build_diagram(scenario: Scenario, condition: str = "teleop",
                  meshcat: Meshcat | None = None, video_path: Path | None = None,
                  input_wait_s: float = 0.0) -> TrialDiagram:
    """Builds the whole trial diagram: station, user, command path, gaze and loggers.

    ``video_path``, with a gaze condition and detected fiducials, records the heat-map video.
    With a person at Meshcat the time limit counts from their first input, or from
    ``input_wait_s`` s without one (:class:`TrialClock`).
    """
    try:
        condition = Condition.parse(condition)
    except ValueError as e:
        raise ScenarioError(f"condition: {e}") from None
    with_gaze = condition.uses_gaze
    # A recording brings its own head and world camera; simulated and live gaze need them built.
    station = build_station(scenario, meshcat,
                            with_gaze and scenario.gaze.source in ("simulated", "live"))
    builder = DiagramBuilder()
    builder.AddNamedSystem("station", station.diagram)
    true_goal = user_goal_index(scenario)
    period = scenario.controller.control_period
    targets = TargetSet.stack([(g.p_WT, g.R_WT) for g in station.goals])
    scaling = joystick_scaling(scenario.controller.max_linear_speed,
                               scenario.controller.max_angular_speed)

    X_WE = station.diagram.GetOutputPort("X_WE")
    person = add_person(builder, scenario.user, X_WE, targets, [g.name for g in station.goals],
                        true_goal, scaling, period, scenario.seed, scenario.duration, meshcat,
                        input_wait_s)
    user_twist = person.user_twist

    # The belief runs in every condition, so each trial's trace shows what the robot would infer.
    controller_config = scenario.controller
    gaze = None
    if with_gaze:
        gaze = add_gaze_pipeline(builder, scenario, station, X_WE, user_twist, person.goal,
                                 true_goal, meshcat, video_path)
    # One evaluation of every goal per tick serves the belief and the assistance.
    goal_evaluation = add_goal_evaluator(builder, "goal_evaluator", controller_config, targets,
                                         X_WE, user_twist)
    belief = add_goal_belief(
        builder, scenario.belief, len(station.goals), period, goal_evaluation,
        # Gaze alone: the joystick still drives the arm but tells the belief nothing.
        joystick_weight=0.0 if condition == "gaze_only" else scenario.gaze.joystick_weight,
        log_gaze_belief=gaze.log_gaze_belief if gaze is not None else None,
        gaze_weight=scenario.gaze.gaze_weight)

    assistance_share = None
    if condition == "teleop":
        command = user_twist
        assist = builder.AddNamedSystem("no_assistance", ConstantVectorSource(np.zeros(6)))
        assist_twist = assist.get_output_port()
    else:
        controller = add_assistance(builder, controller_config, condition.policy, targets,
                                    scaling, period, true_goal, X_WE, user_twist, belief,
                                    goal_evaluation)
        command = controller.GetOutputPort("V_WE_command")
        assist_twist = controller.GetOutputPort("V_WE_assist")
        assistance_share = controller.GetOutputPort("assistance_share")
        # Still until the first input of a person, or of a simulated user that chooses its
        # goal first: nobody asked the arm to move while they look the objects over. (A user
        # that pushes at once is not gated, which keeps its trials as they were.)
        if person.is_a_person or scenario.user.chooses_first:
            gate = builder.AddNamedSystem("assistance_gate", AssistanceGate(period))
            builder.Connect(user_twist, gate.GetInputPort("V_WE_user"))
            builder.Connect(command, gate.GetInputPort("V_WE_command"))
            command = gate.GetOutputPort("V_WE_gated")
    builder.Connect(command, station.diagram.GetInputPort("V_WE_command"))
    if meshcat is not None and person.is_a_person:
        goal = station.goals[true_goal].geometry  # the person's: marked on the page
        mark_goal(meshcat, station.goals[true_goal].name,
                  goal.p_WG - [0.0, 0.0, goal.top_z - goal.p_WG[2]], goal.footprint_radius)
    if meshcat is not None:
        tops = np.array([[*g.geometry.p_WG[:2], g.geometry.top_z] for g in station.goals])
        display = builder.AddNamedSystem("belief_display", BeliefDisplay(
            meshcat, [g.name for g in station.goals], tops))
        builder.Connect(belief, display.GetInputPort("belief"))
        builder.Connect(X_WE, display.GetInputPort("X_WE"))
        builder.Connect(user_twist, display.GetInputPort("V_WE_user"))
        builder.Connect(assist_twist, display.GetInputPort("V_WE_assist"))

    def log(name: str, port) -> VectorLogSink:
        sink = builder.AddNamedSystem(f"log_{name}", VectorLogSink(port.size(), period))
        builder.Connect(port, sink.get_input_port())
        return sink

    logs = {
        "ee_pose": log("ee_pose", station.diagram.GetOutputPort("ee_pose")),
        "robot_state": log("robot_state", station.diagram.GetOutputPort("robot_state")),
        "user": log("user", user_twist),
        "command": log("command", command),
        "belief": log("belief", belief),
    }
    if assistance_share is not None:
        logs["assistance_share"] = log("assistance_share", assistance_share)
    if gaze is not None:
        logs["gaze_belief"] = log("gaze_belief", gaze.gaze_belief)
    if gaze is not None and gaze.gaze_point is not None:
        # The likelihood's inputs at the camera's rate, for an episode export (trial.py).
        for name in ("gaze_point", "object_centres", "object_visible"):
            port = getattr(gaze, name)
            sink = builder.AddNamedSystem(f"log_{name}", VectorLogSink(port.size(),
                                                                       1.0 / scenario.gaze.fps))
            builder.Connect(port, sink.get_input_port())
            logs[name] = sink
    if gaze is not None and gaze.gaze_label is not None:
        sink = builder.AddNamedSystem("log_gaze_label", VectorLogSink(1, 1.0 / scenario.gaze.fps))
        builder.Connect(gaze.gaze_label, sink.get_input_port())
        logs["gaze_label"] = sink
    diagram = builder.Build()
    diagram.set_name(f"drake_sa_{condition}")
    visualizer = None
    if meshcat is not None:
        visualizer = next(s for s in station.diagram.GetSystems()
                          if isinstance(s, MeshcatVisualizer))
    return TrialDiagram(diagram, station, condition, true_goal, logs, visualizer, gaze,
                        person.clock)


