"""The soak test: an hour (by default) of random joystick use, measured against the arm's limits.

The user is the simulated noisy user made random: rationality 0 draws every deflection's
direction uniformly (at the scripted user's magnitude, so mostly full deflection), with more
and longer pauses than the default user, so the arm starts, stops and reverses on every joint
all the time, at full speed, into the table, the objects and the joints' limits. No grasp ever
counts as reached, so the trial runs to the end. The safety monitor
(:class:`~drake_sa.robot.systems.joint_limit_monitor.JointLimitMonitor`) measures every control
tick; the trace's joint angles are measured again here, independently of it, by finite
differences.

``scripts/soak [--duration S] [--seed N] [--condition C]`` prints the wall time, each joint's
largest speed as a multiple of its limit and the violation counts, and exits with 1 on a
breach (a control tick with a joint over its speed limit or outside its position limits, or a
safety stop).
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import sys
import time

import numpy as np

from drake_sa.common.paths import DEFAULT_SCENARIO
from drake_sa.errors import DrakeSaError
from drake_sa.robot.systems.joint_limit_monitor import STOP_SPEED_RATIO
from drake_sa.sim.conditions import CONDITIONS
from drake_sa.sim.scenario import Scenario, load_scenario
from drake_sa.sim.trial import TrialResult, run_trial

#: One hour of simulated use.
SOAK_DURATION = 3600.0
#: Pauses of the random user: a Poisson rate [1/s] and mean length [s] (the default user's are
#: 0.2/s and 0.5 s); with these it is still about 40% of the time (rate·D / (1 + rate·D)).
PAUSE_RATE, PAUSE_DURATION = 0.6, 1.0
#: The arm's joints (the trace's q1..q7).
_ARM_JOINTS = 7


def soak_scenario(scenario: Scenario, duration: float = SOAK_DURATION, seed: int | None = None
                  ) -> Scenario:
    """A copy of ``scenario`` with the random user, its pauses, ``duration`` and no success."""
    scenario = dataclasses.replace(scenario, user=dataclasses.replace(scenario.user))
    scenario.user.kind = "noisy"
    scenario.user.rationality = 0.0
    scenario.user.pause_rate, scenario.user.pause_duration = PAUSE_RATE, PAUSE_DURATION
    scenario.duration = duration
    # No grasp can be reached: the trial runs to its end.
    scenario.success_distance, scenario.success_angle = 1e-12, 1e-12
    if seed is not None:
        scenario.seed = seed
    return scenario


@dataclasses.dataclass
class SoakReport:
    """What a soak measured."""

    sim_time_s: float
    wall_time_s: float
    #: Per arm joint, from the safety monitor (every control tick).
    max_speed_ratio: list[float]
    speed_violations: list[int]
    position_violations: list[int]
    #: Per arm joint, from the trace's joint angles (finite differences over a tick).
    trace_max_speed_ratio: list[float]
    safety_stop: bool
    safety_stop_time_s: float | None
    ticks: int

    @property
    def breached(self) -> bool:
        """A safety stop, or a joint over its speed limit or out of its position limits."""
        return self.safety_stop or any(self.position_violations) or any(self.speed_violations)


def trace_speed_ratios(result: TrialResult, v_max: np.ndarray) -> np.ndarray:
    """(T − 1, 7): each arm joint's mean speed over each trace tick, over its limit."""
    header = result.trace_header
    t = result.trace[:, header.index("t")]
    q = result.trace[:, [header.index(f"q{i + 1}") for i in range(_ARM_JOINTS)]]
    return np.abs(np.diff(q, axis=0)) / np.diff(t)[:, None] / v_max


def arm_speed_limits(scenario: Scenario) -> np.ndarray:
    """The URDF's speed limits of the seven arm joints."""
    from pydrake.math import RigidTransform

    from drake_sa.sim.station import _make_control_plant

    plant = _make_control_plant(scenario, RigidTransform())
    return plant.GetVelocityUpperLimits()[:_ARM_JOINTS]


def run_soak(scenario: Scenario, condition: str = "shared", progress: bool = False
             ) -> SoakReport:
    """Runs the soak trial of ``scenario`` (already made by :func:`soak_scenario`)."""
    start = time.perf_counter()
    result = run_trial(scenario, condition, progress=progress)
    wall = time.perf_counter() - start
    m = result.metrics
    trace = trace_speed_ratios(result, arm_speed_limits(scenario))
    return SoakReport(
        sim_time_s=m["sim_time_s"], wall_time_s=wall,
        max_speed_ratio=m["max_joint_speed_ratio"], speed_violations=m["joint_speed_violations"],
        position_violations=m["joint_position_violations"],
        trace_max_speed_ratio=[round(float(r), 3) for r in trace.max(axis=0)],
        safety_stop=m["safety_stop"], safety_stop_time_s=m["safety_stop_time_s"],
        ticks=len(result.trace))


def _ratio(r: float | None) -> str:
    return "NaN" if r is None else f"{r:.3f}"  # None: the simulation went NaN


def format_report(report: SoakReport) -> str:
    """The report as the script prints it: a line, a table (a column per joint), a verdict."""
    def row(name: str, values) -> str:
        return f"  {name:<32}" + "".join(f"{v:>8}" for v in values)

    lines = [f"soak: {report.sim_time_s:.0f} s simulated ({report.ticks} ticks) in "
             f"{report.wall_time_s:.0f} s wall ({report.sim_time_s / report.wall_time_s:.2f}× "
             "real time)",
             row("joint", [f"q{i + 1}" for i in range(_ARM_JOINTS)]),
             row("max speed / limit (monitor)", [_ratio(r) for r in report.max_speed_ratio]),
             row("max speed / limit (trace)", [f"{r:.3f}" for r in report.trace_max_speed_ratio]),
             row("ticks over the speed limit", report.speed_violations),
             row("ticks outside position limits", report.position_violations)]
    if report.safety_stop:
        lines.append(f"BREACH: the monitor stopped the arm at t = {report.safety_stop_time_s:.3f} "
                     f"s (a joint past {STOP_SPEED_RATIO:g}× its speed limit)")
    if any(report.position_violations):
        lines.append("BREACH: a joint left its position limits")
    if any(report.speed_violations):
        lines.append("BREACH: a joint went over its speed limit")
    if not report.breached:
        lines.append("no breach: every joint within its speed and position limits at every "
                     "control tick")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="scripts/soak", description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenario", default=str(DEFAULT_SCENARIO), help="scenario YAML file")
    parser.add_argument("--condition", choices=CONDITIONS, default="shared",
                        help="who commands the arm (default: shared)")
    parser.add_argument("--duration", type=float, default=SOAK_DURATION,
                        help="simulated time [s] (default: one hour)")
    parser.add_argument("--seed", type=int, default=None, help="override the scenario's seed")
    args = parser.parse_args(argv)
    if not 0 < args.duration <= SOAK_DURATION:
        parser.error(f"--duration must be in (0, {SOAK_DURATION:g}] s")
    logging.basicConfig(level=logging.WARNING, format="%(message)s")
    try:
        scenario = soak_scenario(load_scenario(args.scenario), args.duration, args.seed)
    except DrakeSaError as e:
        parser.exit(2, f"{parser.prog}: error: {e}\n")
    print(f"soak: {args.duration:g} s of random use, condition {args.condition}, seed "
          f"{scenario.seed}, {args.scenario}", flush=True)
    report = run_soak(scenario, args.condition, progress=sys.stderr.isatty())
    print(format_report(report))
    return 1 if report.breached else 0


if __name__ == "__main__":
    sys.exit(main())
