"""One trial: the diagram for a condition, simulated, with its trace and metrics."""

from __future__ import annotations

import collections
import contextlib
import csv
import dataclasses
import json
import logging
import re
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
from pydrake.geometry import Meshcat
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Context, EventStatus

from drake_sa.common.progress import ProgressLine
from drake_sa.evaluation.metrics import (
    accuracy_at,
    active_fraction,
    at_goal,
    belief_scores,
    completion_time,
    early_belief_peak,
    fixation_goal_share,
    input_integral,
    stabilization_time,
)
from drake_sa.humans.eye_params import TARGETS, GazeLabel
from drake_sa.humans.joystick import joystick_scaling
from drake_sa.robot.systems.joint_limit_monitor import JointLimitMonitor
from drake_sa.sim.diagram import TrialDiagram, build_diagram
from drake_sa.sim.scenario import Scenario
from drake_sa.trackers.episodes import Episode

_ARM_JOINTS = 7
_log = logging.getLogger(__name__)
#: How Drake's DifferentialInverseKinematicsIntegrator reports a change of its status: a
#: failure (counted by its status), and the recovery that follows each (dropped with it).
_DIFF_IK_STATUS = re.compile(r'Differential IK started returning status:\s*"([^"]+)"')
_DIFF_IK_RECOVERED = "Differential IK started finding solutions again"


@contextlib.contextmanager
def _counting_diff_ik_statuses() -> Iterator[collections.Counter]:
    """Counts (and keeps off the terminal) Drake's "Differential IK started returning status"
    warnings, and drops their "started finding solutions again" sequels, while the trial runs:
    one summary line says what they were."""
    counts: collections.Counter = collections.Counter()

    def count(record: logging.LogRecord) -> bool:
        message = record.getMessage()
        match = _DIFF_IK_STATUS.search(message)
        if match:
            counts[match.group(1)] += 1
        return match is None and _DIFF_IK_RECOVERED not in message

    drake_log = logging.getLogger("drake")
    drake_log.addFilter(count)
    try:
        yield counts
    finally:
        drake_log.removeFilter(count)


@dataclasses.dataclass
class TrialResult:
    metrics: dict
    trace_header: list[str]
    trace: np.ndarray
    #: The heat-map video written (its suffix may differ from the one asked for), or None.
    video: Path | None = None
    #: With gaze: the likelihood's inputs as an episode (image px), its event the final goal.
    episode: Episode | None = None
    #: What ``run_trial``'s ``inspect`` returned (None without one).
    inspected: Any = None


def run_trial(scenario: Scenario, condition: str = "teleop", meshcat: Meshcat | None = None,
              realtime_rate: float = 0.0, video_path: Path | None = None,
              progress: bool = False,
              inspect: Callable[[TrialDiagram, Context, int, float | None], Any] | None = None,
              input_wait_s: float = 0.0, before_start: Callable[[], None] | None = None
              ) -> TrialResult:
    """Simulates one trial until success or the time limit and returns its metrics and trace.

    ``progress`` reports simulated time, the real-time factor and an ETA on standard error
    once the run has taken two seconds (short runs print nothing; a person's trial, whose end
    is not known, shows its time left on the page instead). ``inspect``, called with the
    trial, its finished context, the final goal's index and the success time (None without
    one), reads what the metrics do not keep; its answer is the result's ``inspected``.
    With a person at Meshcat the time limit counts from their first input (waiting up to
    ``input_wait_s`` s for it), and Esc (the Stop button) ends the trial as a stop by the user
    (``stopped_by_user``). ``before_start``, if given, is called once the diagram is built (its
    Meshcat scene drawn) and before the simulation starts: e.g. to wait for a browser.
    """
    trial = build_diagram(scenario, condition, meshcat, video_path, input_wait_s)
    station = trial.station
    simulator = Simulator(trial.diagram)
    context = simulator.get_mutable_context()
    station.initialize(context)
    station_context = station.diagram.GetMyContextFromRoot(context)
    X_WE_port = station.diagram.GetOutputPort("X_WE")
    plant_context = station.plant.GetMyContextFromRoot(context)
    user_system = trial.diagram.GetSubsystemByName("user")
    user_context = user_system.GetMyContextFromRoot(context)
    # The user's goal of the moment: it differs from the initial one after a change of mind. A
    # person at Meshcat keeps the goal the scenario (or the seed) gave them.
    if user_system.HasOutputPort("goal"):
        def current_goal() -> int:
            return int(user_system.GetOutputPort("goal").Eval(user_context)[0])
    else:
        def current_goal() -> int:
            return trial.true_goal
    outcome = {"success_time": None, "diverged": False}
    # A person's clock may start up to input_wait_s late: the simulation runs that much longer.
    end_time = scenario.duration + (input_wait_s if trial.clock is not None else 0.0)
    time_left = None
    if trial.clock is not None:
        clock_context = trial.clock.GetMyContextFromRoot(context)
        time_left_port = trial.clock.GetOutputPort("time_left")

        def time_left() -> float:
            return float(time_left_port.Eval(clock_context)[0])
    # A person's trial has no known end (it waits for their first input); the page shows its
    # time left instead.
    line = ProgressLine(
        "trial", scenario.duration, delay=2.0,
        describe=lambda t, wall: f"{t:.1f}/{scenario.duration:g} s simulated, "
                                 f"{t / max(wall, 1e-9):.2f}x real time"
    ) if progress and trial.clock is None else None

    def monitor(root_context: Context) -> EventStatus:
        if line is not None:
            line.update(root_context.get_time())
        # Every body, not only the arm: an object knocked into a spin can blow up alone.
        if not np.all(np.isfinite(station.plant.GetPositionsAndVelocities(plant_context))):
            outcome["diverged"] = True
            return EventStatus.ReachedTermination(trial.diagram, "the simulation went NaN")
        X_WE = X_WE_port.Eval(station_context)
        goal = station.goals[current_goal()]
        if at_goal(X_WE.translation(), X_WE.rotation().matrix(), goal.p_WT, goal.R_WT,
                   scenario.success_distance, scenario.success_angle):
            outcome["success_time"] = root_context.get_time()
            return EventStatus.ReachedTermination(trial.diagram, "the hand reached its goal")
        if time_left is not None and time_left() <= 0.0:
            return EventStatus.ReachedTermination(trial.diagram, "the time is up")
        return EventStatus.Succeeded()

    simulator.set_monitor(monitor)
    live = trial.gaze.live if trial.gaze is not None else None
    if live is not None and realtime_rate != 1.0:
        # a live tracker's gaze arrives in wall-clock time: the simulation must keep pace
        _log.info("gaze.source live: running in real time (realtime rate 1, not %g)",
                  realtime_rate)
        realtime_rate = 1.0
    simulator.set_target_realtime_rate(realtime_rate)
    if before_start is not None:
        trial.diagram.ForcedPublish(context)  # the scene as it starts, for the page
        before_start()
    if trial.visualizer is not None:
        trial.visualizer.StartRecording()
    wall_start = time.perf_counter()
    with _counting_diff_ik_statuses() as diff_ik_statuses:
        simulator.Initialize()
        try:
            simulator.AdvanceTo(end_time)
        finally:
            if line is not None:
                line.close()
            if trial.gaze is not None and trial.gaze.recorder is not None:
                trial.gaze.recorder.close()
            if live is not None:
                live.client.close()          # its counts stay readable for the metrics
    if diff_ik_statuses:
        _log.info("differential IK could not follow the command at times (%s)",
                  ", ".join(f"{n}× {status}" for status, n in sorted(diff_ik_statuses.items())))
    wall_time = time.perf_counter() - wall_start
    if trial.visualizer is not None:
        trial.visualizer.StopRecording()
        trial.visualizer.PublishRecording()

    logs = {name: sink.FindLog(context) for name, sink in trial.logs.items()}
    times = logs["user"].sample_times()
    user = logs["user"].data().T
    beliefs = logs["belief"].data().T
    period = scenario.controller.control_period
    scaling = joystick_scaling(scenario.controller.max_linear_speed,
                               scenario.controller.max_angular_speed)
    final_goal = current_goal()
    stabilized = stabilization_time(times, beliefs, final_goal)
    joystick = trial.diagram.GetSubsystemByName("joystick")
    rejected = joystick.GetOutputPort("rejected_count").Eval(
        joystick.GetMyContextFromRoot(context))[0]
    metrics = {
        "condition": condition,
        "seed": scenario.seed,
        "goal": station.goals[final_goal].name,
        "initial_goal": station.goals[trial.true_goal].name,
        "success": outcome["success_time"] is not None,
        "completion_time_s": completion_time(times, user, outcome["success_time"]),
        "sim_time_s": context.get_time(),
        "wall_time_s": wall_time,
        "diverged": outcome["diverged"],
        # A person at Meshcat pressed Esc (the Stop button): the trial ended there.
        "stopped_by_user": stopped_by_user(user_system, user_context),
        "rejected_joystick_samples": int(rejected),
        # The arm held back (by contact) so far that differential IK restarted from it, and
        # how often differential IK changed to a failing status.
        "following_error_resets": int(station.diagram.GetOutputPort(
            "following_error_resets").Eval(station_context)[0]),
        "diff_ik_failures": dict(sorted(diff_ik_statuses.items())),
        **joint_limit_metrics(station.monitor, context),
        "active_fraction": active_fraction(user),
        "input_integral": input_integral(user / scaling, period),
        "stabilization_time_s": stabilized,
        "stabilization_fraction": (None if stabilized is None
                                   else stabilized / context.get_time()),
        "accuracy_at": accuracy_at(times, beliefs, final_goal),
        "p_true_final": float(beliefs[-1, final_goal]),
        **belief_scores(beliefs, final_goal),
        "belief_peak_first_0.2s": early_belief_peak(times, beliefs, 0.2),
    }
    if "assistance_share" in logs:
        # How much of the trial the user spent overriding the assistance (share below 1).
        metrics["overridden_fraction"] = float(
            np.mean(logs["assistance_share"].data()[0] < 1.0))
    if trial.gaze is not None:
        metrics.update(_gaze_metrics(trial, context, logs))
    header, trace = _trace(logs, [g.name for g in station.goals])
    recorder = trial.gaze.recorder if trial.gaze is not None else None
    video = recorder.path if recorder is not None and recorder.frames_written else None
    episode = None
    if trial.gaze is not None and "gaze_point" in logs:
        end = outcome["success_time"] if outcome["success_time"] is not None else context.get_time()
        episode = gaze_episode(logs, [g.name for g in station.goals], final_goal, end,
                               trial.gaze.sigma_px, scenario.seed, condition)
    inspected = (None if inspect is None
                 else inspect(trial, context, final_goal, outcome["success_time"]))
    return TrialResult(metrics, header, trace, video, episode, inspected)


def stopped_by_user(user_system, user_context: Context) -> bool:
    """Whether the user stopped the trial (a Meshcat user's ``stop``; simulated users never
    do)."""
    if not user_system.HasOutputPort("stop"):
        return False
    return bool(user_system.GetOutputPort("stop").Eval(user_context)[0] > 0.5)


def joint_limit_metrics(monitor: JointLimitMonitor, root_context: Context) -> dict:
    """The safety monitor's counts (per arm joint) and whether it stopped the arm."""
    monitor_context = monitor.GetMyContextFromRoot(root_context)

    def value(name: str) -> np.ndarray:
        return monitor.GetOutputPort(name).Eval(monitor_context)

    stop_time = float(value("stop_time")[0])
    return {
        # Control ticks at which a joint's measured speed exceeded its limit, and each joint's
        # largest speed as a multiple of its limit (JointLimitMonitor).
        "joint_speed_violations": [int(n) for n in value("speed_violations")],
        "max_joint_speed_ratio": [round(float(r), 3) if np.isfinite(r) else None
                                  for r in value("max_speed_ratio")],
        # Control ticks at which a joint was not strictly inside its position limits.
        "joint_position_violations": [int(n) for n in value("position_violations")],
        # A speed past the monitor's tolerance stops the arm for the rest of the trial.
        "safety_stop": bool(value("stopped")[0] > 0.5),
        "safety_stop_time_s": None if np.isnan(stop_time) else stop_time,
    }


#: The logs of the likelihood's inputs, at the camera's rate (not control-tick columns).
_FRAME_LOGS = ("gaze_label", "gaze_point", "object_centres", "object_visible")


def gaze_episode(logs: dict, goal_names: list[str], goal: int, t_event: float, sigma_px: float,
                 seed: int, condition: str) -> Episode:
    """The trial's gaze as an episode in image pixels (:mod:`drake_sa.trackers.episodes`): each
    camera frame's gaze point and confidence, each object's image centre from that frame on
    (unknown while out of view), one event: the final goal at the end of the trial (success or
    the time limit), every goal a candidate. σ is the likelihood's, so ``drake-sa replay
    --model kalman`` scores the evidence the trial ran on."""
    gaze = logs["gaze_point"].data().T
    t = logs["gaze_point"].sample_times()
    centres = logs["object_centres"].data().T.reshape(t.size, len(goal_names), 2)
    visible = logs["object_visible"].data().T > 0.5
    centres = np.where(visible[..., None], centres, np.nan)
    g = len(goal_names)
    object_t = np.repeat(t, g)
    object_index = np.tile(np.arange(g), t.size)
    keep = t <= t_event
    return Episode(
        gaze_t=t[keep], gaze_xy=gaze[keep, :2], gaze_confidence=gaze[keep, 2],
        objects=tuple(goal_names), object_t=object_t[np.repeat(keep, g)],
        object_index=object_index[np.repeat(keep, g)],
        object_xy=centres[keep].reshape(-1, 2), event_t=np.array([t_event]),
        event_object=np.array([goal], dtype=np.int64), event_candidates=(tuple(range(g)),),
        units="px", sigma=float(sigma_px), name=f"{condition}_seed{seed}",
        metadata={"source": "drake-sa simulate", "participant": f"seed{seed}",
                  "description": f"simulated head camera gaze, condition {condition}; one event: "
                                 "the goal at the end of the trial"})


def _gaze_metrics(trial: TrialDiagram, context: Context, logs: dict) -> dict:
    """The gaze's own figures: what share of fixations fell on the goal, and bad frames."""
    def value(port) -> float:
        return float(port.Eval(port.get_system().GetMyContextFromRoot(context))[0])

    metrics = {"gaze_rejected_frames": int(value(trial.gaze.rejected_frames)),
               "unknown_markers": int(value(trial.gaze.unknown_markers))}
    live = trial.gaze.live
    if live is not None:
        # LiveGaze's counts at its last update, and its client's degradation by kind: stalls
        # (a new handshake followed), handshakes unanswered, another clock taking over (a
        # restarted Capture), messages that were not gaze, implausible times, oversize ones.
        client = live.client
        metrics.update({
            "live_gaze_received": int(value(live.GetOutputPort("received_count"))),
            "live_gaze_dropped": int(value(live.GetOutputPort("dropped_count"))),
            "live_gaze_stalls": client.stall_count,
            "live_gaze_handshake_timeouts": client.handshake_timeouts,
            "live_gaze_connections": client.connection_count,
            "live_gaze_clock_resets": client.clock_resets,
            "live_gaze_garbage": client.garbage_count,
            "live_gaze_bad_time": client.bad_time_count,
            "live_gaze_oversize": client.oversize_count})
    if "gaze_label" in logs:  # the simulated eyes know what they looked at; a recording doesn't
        labels = logs["gaze_label"].data()[0]
        metrics["goal_fixation_share"] = fixation_goal_share(
            labels, int(GazeLabel.GOAL), tuple(int(t) for t in TARGETS),
            bridged_labels=(int(GazeLabel.BLINK),))
        metrics["gaze_frames"] = int(labels.size)
    return metrics


def _trace(logs: dict, goal_names: list[str]) -> tuple[list[str], np.ndarray]:
    """The trace table: time, end-effector pose, arm joint positions, commands, belief."""
    axes = ["wx", "wy", "wz", "vx", "vy", "vz"]
    header = (["t", "ee_x", "ee_y", "ee_z", "ee_qw", "ee_qx", "ee_qy", "ee_qz"]
              + [f"q{i + 1}" for i in range(_ARM_JOINTS)]
              + [f"user_{a}" for a in axes] + [f"command_{a}" for a in axes]
              + [f"p_{name}" for name in goal_names]
              + ([f"gaze_p_{name}" for name in goal_names] if "gaze_belief" in logs else []))
    control_logs = [log for name, log in logs.items() if name not in _FRAME_LOGS]
    n = min(log.sample_times().size for log in control_logs)
    columns = [logs["user"].sample_times()[:n, None], logs["ee_pose"].data().T[:n],
               logs["robot_state"].data().T[:n, :_ARM_JOINTS], logs["user"].data().T[:n],
               logs["command"].data().T[:n], logs["belief"].data().T[:n]]
    if "gaze_belief" in logs:
        columns.append(logs["gaze_belief"].data().T[:n])
    return header, np.hstack(columns)


def write_outputs(result: TrialResult, out_dir: Path, meshcat: Meshcat | None) -> None:
    """Writes metrics.json, trace.csv and (with Meshcat) the replayable recording.html."""
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "metrics.json").write_text(json.dumps(result.metrics, indent=2) + "\n")
    with open(out_dir / "trace.csv", "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(result.trace_header)
        writer.writerows([f"{v:.6g}" for v in row] for row in result.trace)
    if meshcat is not None:
        (out_dir / "recording.html").write_text(meshcat.StaticHtml())
