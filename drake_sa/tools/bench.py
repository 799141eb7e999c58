"""Speed figures: real-time factors of the diagrams, where their time goes, and the policy's scaling.

Figures, not pass/fail. These machines are shared and noisy, so the three diagrams (a) teleop,
(b) shared_gaze with projected fiducials and (c) shared_gaze rendered with detected AprilTags run
interleaved, (a) (b) (c) (a) (b) (c) ..., and each figure is the median over the repeats with its
spread (min, max): a burst of load from elsewhere lands in one repeat, not in one case.

The per-stage breakdown runs case (c) once under cProfile and charges each Python LeafSystem's
callbacks to its stage (the simulated user, the eyes, render, detection, likelihood, belief,
controller; ``render`` is the world camera's sampler waiting for the RgbdSensor), ``diff_ik`` is the
DifferentialInverseKinematicsIntegrator's update timed on its own, ``plant`` is the rest (the
MultibodyPlant step, the servo and SceneGraph, all C++), and ``meshcat`` is what case (b) costs
more with Meshcat and the displays on. The profile's shares are scaled to the unprofiled wall
time, so the stages sum to it (cProfile slows Python more than C++: read the Python stages as
upper bounds).
"""

from __future__ import annotations

import cProfile
import logging
import pstats
import statistics
import time
from collections.abc import Callable

import numpy as np
from pydrake.geometry import Meshcat
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator

from drake_sa.autonomy.assistance import qmdp_assistance
from drake_sa.autonomy.belief import maxent_update, uniform_log
from drake_sa.autonomy.goal_policy import TargetSet, evaluate_goals
from drake_sa.common.paths import DEFAULT_SCENARIO
from drake_sa.common.rotations import rotation_from_rotvec
from drake_sa.sim.diagram import TrialDiagram, build_diagram
from drake_sa.sim.scenario import load_scenario

#: Targets per tick for the policy's scaling curve (G goals × 10 targets each, or 3 × 1).
TARGET_COUNTS = (3, 30, 300, 3000)
#: The interleaved cases: (condition, localisation, world image size; None: the scenario's).
#: (c') is Pupil Core's 640x480 world-camera mode, σ in degrees unchanged.
CASES = {"teleop": ("teleop", "projected", None),
         "shared_gaze_projected": ("shared_gaze", "projected", None),
         "shared_gaze_rendered": ("shared_gaze", "detected", None),
         "shared_gaze_rendered_640x480": ("shared_gaze", "detected", (640, 480))}
#: Source files of the Python systems, by the stage their callbacks are charged to.
STAGE_FILES = {
    "simulated_user": ("humans/systems/joystick_user_model.py", "humans/systems/joystick_input.py"),
    "eyes": ("humans/systems/simulated_eyes.py", "humans/systems/head_pose_source.py",
             "gaze/systems/gaze_camera.py"),
    # The world camera's sampler evaluates the RgbdSensor's image: its time is the render.
    "render": ("gaze/systems/world_camera.py",),
    "detection": ("gaze/systems/fiducial_localizer.py",),
    "likelihood": ("gaze/systems/fixation_likelihood.py", "gaze/systems/gripper_gaze_weight.py"),
    "belief": ("autonomy/systems/goal_belief_estimator.py", "autonomy/systems/goal_evaluator.py"),
    "controller": ("autonomy/systems/assistance_controller.py",
                   "robot/systems/twist_to_pose_target.py", "robot/systems/end_effector_pose.py"),
}
STAGES = ("plant", "diff_ik", *STAGE_FILES, "meshcat")


def _trial(condition: str, localization: str, size: tuple[int, int] | None = None,
           meshcat: Meshcat | None = None, renderer: str = "vtk") -> TrialDiagram:
    scenario = load_scenario(DEFAULT_SCENARIO)
    scenario.gaze.localization = localization
    scenario.gaze.renderer = renderer
    if size is not None:
        scenario.gaze.width, scenario.gaze.height = size
    scenario.gaze.video = False
    return build_diagram(scenario, condition, meshcat)


def _simulate(trial: TrialDiagram, sim_time: float) -> float:
    """Wall seconds to simulate ``sim_time`` of a trial from a fresh context (no success stop).

    A diagram can be simulated again and again: all it changes lives in the context."""
    simulator = Simulator(trial.diagram)
    trial.station.initialize(simulator.get_mutable_context())
    simulator.Initialize()
    start = time.perf_counter()
    simulator.AdvanceTo(sim_time)
    return time.perf_counter() - start




def _spread(values: list[float]) -> dict[str, float | list[float]]:
    return {"median": statistics.median(values), "min": min(values), "max": max(values),
            "runs": values}


def interleaved_realtime_factors(sim_time: float, render_time: float, repeats: int,
                                 renderer: str = "vtk") -> dict[str, dict]:
    """Each case's real-time factor and the wall ratio (b)/(a), over interleaved repeats."""
    trials = {name: _trial(*case, renderer=renderer) for name, case in CASES.items()}
    rtf: dict[str, list[float]] = {name: [] for name in CASES}
    ratio = []
    for _ in range(repeats):
        walls = {}
        for name, (_, localization, _) in CASES.items():
            duration = render_time if localization == "detected" else sim_time
            walls[name] = _simulate(trials[name], duration)
            rtf[name].append(duration / walls[name])
        ratio.append(walls["shared_gaze_projected"] / walls["teleop"])
    return {"realtime_factor": {name: _spread(v) for name, v in rtf.items()},
            "wall_ratio_shared_gaze_over_teleop": _spread(ratio)}


def _diff_ik_seconds_per_update(trial: TrialDiagram, repeats: int = 200) -> float:
    """The differential-IK integrator's own update (one QP), timed on a context of its own with
    its inputs fixed where the trial starts: the target 1 cm ahead of the hand."""
    simulator = Simulator(trial.diagram)
    root = simulator.get_mutable_context()
    trial.station.initialize(root)
    diff_ik = trial.station.diagram.GetSubsystemByName("diff_ik")
    start_context = diff_ik.GetMyContextFromRoot(root)
    X_AE = diff_ik.GetInputPort("X_AE_desired").Eval(start_context)
    state = [start_context.get_discrete_state(i).CopyToVector()
             for i in range(start_context.num_discrete_state_groups())]
    context = diff_ik.CreateDefaultContext()
    for i, value in enumerate(state):
        context.SetDiscreteState(i, value)
    diff_ik.GetInputPort("X_AE_desired").FixValue(
        context, RigidTransform(X_AE.rotation(), X_AE.translation() + [0.01, 0.0, 0.0]))
    for name in ("robot_state", "use_robot_state"):
        if diff_ik.HasInputPort(name):
            port = diff_ik.GetInputPort(name)
            port.FixValue(context, np.zeros(port.size()) if name == "robot_state" else False)
    start = time.perf_counter()
    for _ in range(repeats):
        context.SetDiscreteState(0, state[0])  # invalidates the cached update: each call solves
        diff_ik.EvalUniquePeriodicDiscreteUpdate(context)
    return (time.perf_counter() - start) / repeats


def _stage_of(filename: str) -> str | None:
    path = filename.replace("\\", "/")
    for stage, files in STAGE_FILES.items():
        if any(path.endswith("drake_sa/" + f) for f in files):
            return stage
    return None


def _profile_shares(run: Callable[[], None]) -> dict[str, float]:
    """Seconds per stage of ``run`` under cProfile, and its total as ``_total``."""
    profiler = cProfile.Profile()
    profiler.enable()
    start = time.perf_counter()
    run()
    total = time.perf_counter() - start
    profiler.disable()
    stats = pstats.Stats(profiler).stats
    seconds = {stage: 0.0 for stage in STAGE_FILES}
    for (filename, _, _), (_, _, _, _, callers) in stats.items():
        stage = _stage_of(filename)
        # A stage's own time: its callbacks' cumulative time, counted where Drake (not another
        # of our systems) called them, so nested evaluations are not counted twice.
        if stage is not None:
            seconds[stage] += sum(ct for caller, (_, _, _, ct) in callers.items()
                                  if _stage_of(caller[0]) is None)
    seconds["_total"] = total
    return seconds


def stage_breakdown(render_time: float, renderer: str = "vtk") -> dict[str, float]:
    """Milliseconds of wall time per simulated second, per stage, of case (c)."""
    trial = _trial("shared_gaze", "detected", renderer=renderer)
    wall = _simulate(trial, render_time)
    profiled = _profile_shares(lambda: _simulate(trial, render_time))
    scale = wall / profiled.pop("_total")
    ms = {stage: 1e3 * s * scale / render_time for stage, s in profiled.items()}
    period = load_scenario(DEFAULT_SCENARIO).controller.control_period
    ms["diff_ik"] = 1e3 * _diff_ik_seconds_per_update(trial) / period
    ms["plant"] = max(1e3 * wall / render_time - sum(ms.values()), 0.0)
    # Meshcat by difference: case (b) with the visualizer and the displays, and without.
    with_meshcat = _simulate(_trial("shared_gaze", "projected", meshcat=Meshcat()), render_time)
    without = _simulate(_trial("shared_gaze", "projected"), render_time)
    ms["meshcat"] = max(1e3 * (with_meshcat - without) / render_time, 0.0)
    return {stage: ms[stage] for stage in STAGES}


def policy_tick_seconds(num_targets: int, repeats: int, seed: int = 0) -> float:
    """Wall time of one belief update plus one QMDP command over ``num_targets`` targets."""
    rng = np.random.default_rng(seed)
    per_goal = 1 if num_targets < 10 else 10
    num_goals = num_targets // per_goal
    goals = [(rng.uniform(-0.5, 0.5, (per_goal, 3)),
              rotation_from_rotvec(rng.normal(size=(per_goal, 3)))) for _ in range(num_goals)]
    targets = TargetSet.stack(goals)
    log_b = uniform_log(num_goals)
    user = np.array([0.1, 0.0, 0.0, 0.1, 0.1, 0.0])
    p, R = np.zeros(3), np.eye(3)
    start = time.perf_counter()
    for _ in range(repeats):
        # As the diagram does per tick: one evaluation, the belief update, the QMDP command.
        goals_now = evaluate_goals(p, R, user, targets)
        log_b = maxent_update(log_b, goals_now.Q, goals_now.V, 0.025, beta=4.0)
        qmdp_assistance(np.exp(log_b), goals_now.action)
    return (time.perf_counter() - start) / repeats


def run_bench(sim_time: float = 3.0, render_time: float = 1.0, repeats: int = 3,
              renderer: str = "vtk") -> dict:
    """Every figure of ``drake-sa bench`` (see the module docstring); ``renderer`` draws the
    rendered cases (one per process, see :mod:`drake_sa.gaze.systems.world_camera`)."""
    logging.disable(logging.WARNING)
    try:
        report = interleaved_realtime_factors(sim_time, render_time, repeats, renderer)
        report["stage_ms_per_sim_s"] = stage_breakdown(render_time, renderer)
    finally:
        logging.disable(logging.NOTSET)
    ticks = {n: policy_tick_seconds(n, max(20, 3000 // n)) for n in TARGET_COUNTS}
    counts = np.array(TARGET_COUNTS, dtype=float)
    seconds = np.array([ticks[n] for n in TARGET_COUNTS])
    slope, intercept = np.polyfit(counts, seconds, 1)
    report.update({
        "policy_tick_ms": {str(n): 1e3 * ticks[n] for n in TARGET_COUNTS},
        "policy_tick_fit": {"ms_fixed": 1e3 * intercept, "us_per_target": 1e6 * slope},
        "sim_time_s": sim_time, "render_sim_time_s": render_time, "repeats": repeats,
        "renderer": str(renderer),
    })
    return report
