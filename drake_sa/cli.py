"""The ``drake-sa`` command line."""

from __future__ import annotations

import argparse
import datetime
import logging
import sys
from pathlib import Path

import numpy as np

from drake_sa.scenario import DEFAULT_SCENARIO, USER_KINDS, ScenarioError, load_scenario

_log = logging.getLogger("drake_sa")


def _simulate_parser(subparsers: argparse._SubParsersAction) -> None:
    from drake_sa.diagram import CONDITIONS

    p = subparsers.add_parser("simulate", help="run one trial and write its results",
                              description="Run one trial of a scenario and write metrics.json, "
                              "trace.csv and (with Meshcat) recording.html into the output folder.")
    p.add_argument("--scenario", type=Path, default=DEFAULT_SCENARIO,
                   help="scenario YAML file (default: %(default)s)")
    p.add_argument("--condition", choices=CONDITIONS, default="teleop",
                   help="who commands the arm (default: %(default)s)")
    p.add_argument("--seed", type=int, default=None, help="override the scenario's seed")
    p.add_argument("--user", choices=USER_KINDS, default=None,
                   help="override the scenario's user: a simulated one, or 'meshcat' to drive "
                   "the arm yourself from the Meshcat page (keyboard or gamepad; use "
                   "--realtime 1)")
    p.add_argument("--duration", type=float, default=None,
                   help="override the scenario's time limit [s]")
    p.add_argument("--out", type=Path, default=None,
                   help="output folder (default: a new folder under runs/)")
    p.add_argument("--meshcat", action=argparse.BooleanOptionalAction, default=True,
                   help="serve the Meshcat view and save its recording (default: on)")
    p.add_argument("--realtime", type=float, default=0.0, metavar="RATE",
                   help="target real-time rate, e.g. 1.0 to watch live (default: as fast as "
                   "possible)")
    p.set_defaults(run=_simulate)


def default_out_dir(name: str) -> Path:
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    base = Path("runs") / f"{stamp}-{name}"
    out, n = base, 1
    while out.exists():
        n += 1
        out = base.with_name(f"{base.name}-{n}")
    return out


def _simulate(args: argparse.Namespace) -> int:
    from drake_sa.trial import run_trial, write_outputs

    scenario = load_scenario(args.scenario)
    if args.seed is not None:
        scenario.seed = args.seed
    if args.user is not None:
        scenario.user.kind = args.user
    if args.duration is not None:
        if not args.duration > 0:
            raise ScenarioError("--duration must be positive")
        scenario.duration = args.duration
    meshcat = None
    if args.meshcat:
        from pydrake.geometry import StartMeshcat
        meshcat = StartMeshcat()
        # From behind the user's left shoulder, looking over the table.
        meshcat.SetCameraPose(np.array([-0.6, 0.9, 0.8]), np.array([0.5, 0.0, 0.1]))
        print(f"Meshcat: {meshcat.web_url()}", flush=True)
    out = args.out or default_out_dir(args.condition)
    out.mkdir(parents=True, exist_ok=True)
    try:
        result = run_trial(scenario, args.condition, meshcat, args.realtime,
                           video_path=out / "gaze_heatmap.mp4")
    except ScenarioError as e:  # found while building: say which file it came from
        raise ScenarioError(f"{args.scenario}: {e}") from None
    write_outputs(result, out, meshcat)
    m = result.metrics
    outcome = (f"reached the {m['goal']} in {m['completion_time_s']:.2f} s" if m["success"]
               else f"did not reach the {m['goal']} within {scenario.duration:g} s")
    print(f"{m['condition']} (seed {m['seed']}): {outcome}; simulated {m['sim_time_s']:.2f} s "
          f"in {m['wall_time_s']:.2f} s of wall time")
    print(f"Results in {out}/: " + ", ".join(sorted(p.name for p in out.iterdir())))
    return 0


def make_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="drake-sa", description=__doc__)
    parser.add_argument("-v", "--verbose", action="store_true", help="log debug messages")
    subparsers = parser.add_subparsers(dest="command", required=True)
    _simulate_parser(subparsers)
    from drake_sa.replay import add_replay_parser  # numpy/OpenCV only: no Drake needed here

    add_replay_parser(subparsers)
    from drake_sa.bench import add_bench_parser

    add_bench_parser(subparsers)
    from drake_sa.study_cli import add_study_parser

    add_study_parser(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = make_parser().parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO,
                        format="%(levelname)s %(name)s: %(message)s")
    try:
        return args.run(args)
    except ScenarioError as e:
        print(f"drake-sa: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
