"""``drake-sa bench``: real-time factors of the diagrams and the per-tick cost of the policy.

Figures, not pass/fail: these machines are shared and noisy, so compare the ratios measured in
one run. :func:`run_bench` returns the figures; ``drake-sa bench`` prints and saves them.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import Simulator

from drake_sa.sim.diagram import build_diagram
from drake_sa.autonomy.goal_policy import TargetSet, evaluate_goals
from drake_sa.autonomy.assistance import qmdp_assistance
from drake_sa.autonomy.belief import maxent_update, uniform_log
from drake_sa.common.rotations import rotation_from_rotvec
from drake_sa.sim.scenario import DEFAULT_SCENARIO, load_scenario

#: Targets per tick for the policy's scaling curve (G goals × 10 targets each, or 3 × 1).
TARGET_COUNTS = (3, 30, 300, 3000)


def realtime_factor(condition: str, sim_time: float, localization: str = "projected",
                    scenario_path: Path = DEFAULT_SCENARIO) -> tuple[float, float]:
    """(simulated seconds per wall second, wall seconds) of one trial without success stop."""
    scenario = load_scenario(scenario_path)
    scenario.gaze.localization = localization
    trial = build_diagram(scenario, condition)
    simulator = Simulator(trial.diagram)
    trial.station.initialize(simulator.get_mutable_context())
    simulator.Initialize()
    start = time.perf_counter()
    simulator.AdvanceTo(sim_time)
    wall = time.perf_counter() - start
    return sim_time / wall, wall


def policy_tick_seconds(num_targets: int, repeats: int, seed: int = 0) -> float:
    """Wall time of one belief update plus one QMDP command over ``num_targets`` targets."""
    rng = np.random.default_rng(seed)
    per_goal = 1 if num_targets < 10 else 10
    num_goals = num_targets // per_goal
    goals = [(rng.uniform(-0.5, 0.5, (per_goal, 3)),
              np.stack([rotation_from_rotvec(v) for v in rng.normal(size=(per_goal, 3))]))
             for _ in range(num_goals)]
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


def run_bench(sim_time: float = 5.0, render_time: float = 2.0) -> dict:
    logging.disable(logging.WARNING)
    try:
        rtf_teleop, wall_teleop = realtime_factor("teleop", sim_time)
        rtf_gaze, wall_gaze = realtime_factor("shared_gaze", sim_time, "projected")
        rtf_render, _ = realtime_factor("shared_gaze", render_time, "detected")
    finally:
        logging.disable(logging.NOTSET)
    ticks = {n: policy_tick_seconds(n, max(20, 3000 // n)) for n in TARGET_COUNTS}
    counts = np.array(TARGET_COUNTS, dtype=float)
    seconds = np.array([ticks[n] for n in TARGET_COUNTS])
    slope, intercept = np.polyfit(counts, seconds, 1)
    return {
        "realtime_factor": {"teleop": rtf_teleop, "shared_gaze_projected": rtf_gaze,
                            "shared_gaze_rendered": rtf_render},
        "wall_ratio_shared_gaze_over_teleop": wall_gaze / wall_teleop,
        "policy_tick_ms": {str(n): 1e3 * ticks[n] for n in TARGET_COUNTS},
        "policy_tick_fit": {"ms_fixed": 1e3 * intercept, "us_per_target": 1e6 * slope},
        "sim_time_s": sim_time,
        "render_sim_time_s": render_time,
    }
