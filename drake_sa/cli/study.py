"""``drake-sa study``: plans, runs and reports a study (:mod:`drake_sa.study`)."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from drake_sa.cli.outputs import default_out_dir
from drake_sa.common.paths import DEFAULT_SCENARIO
from drake_sa.sim.conditions import CONDITIONS, PAPER_CONDITIONS


def _conditions(text: str) -> tuple[str, ...]:
    names = tuple(c.strip() for c in text.split(",") if c.strip())
    unknown = [c for c in names if c not in CONDITIONS]
    if unknown or not names:
        raise argparse.ArgumentTypeError(
            f"unknown condition(s) {', '.join(unknown) or '(none given)'}; "
            f"known: {', '.join(CONDITIONS)}")
    return names


def _sweep(text: str):
    from drake_sa.study.plan import parse_sweep

    try:
        return parse_sweep(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def _positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, not {value}")
    return value


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "study", help="run the paired comparison of conditions over simulated users",
        description="Run every (simulated user, randomised scene) pair under every condition and "
        "write trials.csv, p_true.csv, summary.md, summary.json, run.json and PNG plots.")
    p.add_argument("--scenario", type=Path, default=DEFAULT_SCENARIO,
                   help="base scenario YAML (default: %(default)s)")
    p.add_argument("--conditions", type=_conditions, default=",".join(PAPER_CONDITIONS),
                   help="comma-separated conditions (default: %(default)s; also blend, "
                   "gaze_only, oracle)")
    p.add_argument("--users", type=_positive_int, default=10,
                   help="simulated users, parameters drawn per user (default: %(default)s)")
    p.add_argument("--scenes", type=_positive_int, default=4,
                   help="randomised object layouts (default: %(default)s)")
    p.add_argument("--seed", type=int, default=0, help="the study's seed (default: %(default)s)")
    p.add_argument("--jobs", type=_positive_int, default=os.cpu_count() or 1,
                   help="parallel processes (default: the CPU count, %(default)s)")
    p.add_argument("--duration", type=float, default=None,
                   help="override the scenario's per-trial time limit [s]")
    p.add_argument("--localization", choices=("projected", "detected"), default="projected",
                   help="how gaze conditions find the objects (default: %(default)s; detected "
                   "renders and detects AprilTags, about 7x slower)")
    p.add_argument("--sweep", type=_sweep, default=None, metavar="FIELD=V1,V2,...",
                   help="run the study at each value of one simulated-user parameter, e.g. "
                   "goal_fixation_share=0.05,0.15,0.3,0.5 (eyes), rationality=3,10,30 or "
                   "modal=0,1 (joystick)")
    p.add_argument("--backend", choices=("local", "ray"), default="local",
                   help="local process pool, or Ray tasks (pip install 'drake-sa[ray]')")
    p.add_argument("--ray-address", default=None,
                   help="Ray cluster address (default: start a local Ray runtime)")
    p.add_argument("--out", type=Path, default=None,
                   help="output folder (default: a new folder under runs/)")
    p.add_argument("--resume", action="store_true",
                   help="keep the trials already in DIR/trials.jsonl (an interrupted run of the "
                   "same study, --out required) and run only the rest and those that raised")
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=True,
                   help="show the progress bar (default: on)")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from drake_sa.study.plan import StudyConfig
    from drake_sa.study.run import run_study

    try:
        config = StudyConfig(scenario=args.scenario, users=args.users, scenes=args.scenes,
                             conditions=args.conditions, seed=args.seed, sweep=args.sweep,
                             duration=args.duration, localization=args.localization)
    except ValueError as e:
        print(f"drake-sa study: error: {e}", file=sys.stderr)
        return 2
    if args.resume and args.out is None:
        print("drake-sa study: error: --resume needs the --out folder of the run to resume",
              file=sys.stderr)
        return 2
    out = args.out or default_out_dir("study")
    try:
        summary = run_study(config, out, args.jobs, args.backend, args.ray_address,
                            args.progress, args.resume)
    except KeyboardInterrupt:
        journal = out / "trials.jsonl"
        kept = sum(1 for line in journal.open() if line.endswith("\n")) if journal.exists() else 0
        print(f"\ndrake-sa study: interrupted; {kept} finished trial(s) are kept in {journal} "
              f"(run the same command with --resume --out {out} to finish)", file=sys.stderr)
        return 130
    print((out / "summary.md").read_text())
    print(f"Results in {out}/: " + ", ".join(sorted(p.name for p in out.iterdir())))
    return 1 if summary["study"]["errors"] else 0
