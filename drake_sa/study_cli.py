"""``drake-sa study``: plans, runs and reports a study (see :mod:`drake_sa.study`)."""

from __future__ import annotations

import argparse
import datetime
import importlib.metadata
import json
import logging
import os
import platform
import sys
import time
from pathlib import Path

from drake_sa.diagram import CONDITIONS
from drake_sa.scenario import DEFAULT_SCENARIO
from drake_sa.study import (DEFAULT_CONDITIONS, REFERENCE_CONDITION, Progress, StudyConfig,
                            TrialJournal, parse_sweep, plan_trials, run_trials)
from drake_sa.study_report import (group_indices, plot_group, plot_sweep, summarize,
                                   summary_markdown, write_curves_csv, write_summary_json,
                                   write_trials_csv)

_log = logging.getLogger(__name__)


def run_study(config: StudyConfig, out: Path, jobs: int = 1, backend: str = "local",
              ray_address: str | None = None, progress: bool = True,
              resume: bool = False) -> dict:
    """Runs the study and writes its files into ``out``; returns the summary.

    With ``resume``, the trials already in ``out/trials.jsonl`` (of this same study) are kept
    and only the others run.
    """
    specs = plan_trials(config)
    out.mkdir(parents=True, exist_ok=True)
    journal = TrialJournal(out / "trials.jsonl", config)
    results = journal.load(specs) if resume else {}
    if not resume:
        journal.start()
    todo = [i for i in range(len(specs)) if i not in results]
    _log.info("study: %d trials (%d users × %d scenes × %s)%s, %d job(s) on %s", len(specs),
              config.users, config.scenes, ", ".join(config.conditions),
              f", {len(specs) - len(todo)} already done" if resume else "", jobs, backend)
    bar = Progress(len(todo)) if progress and todo else None

    def finished(k: int, result: dict) -> None:
        journal.append(specs[todo[k]], result)
        results[todo[k]] = result
        if bar is not None:
            bar.advance()

    start = time.perf_counter()
    run_trials(config, [specs[i] for i in todo], jobs, backend, ray_address, finished)
    wall = time.perf_counter() - start
    results = [results[i] for i in range(len(specs))]
    rows = [r["row"] for r in results]
    curves = [r["curve"] for r in results]
    write_trials_csv(out / "trials.csv", rows)
    write_curves_csv(out / "p_true.csv", rows, curves)
    summary = summarize(config, rows)
    write_summary_json(out / "summary.json", summary)
    (out / "summary.md").write_text(summary_markdown(summary))
    for value, picked in group_indices(config, rows):
        suffix = "" if value is None else f"-{config.sweep.field}={value:g}"
        title = "" if value is None else f" ({config.sweep.field} = {value:g})"
        plot_group(out, suffix, config.conditions, [rows[i] for i in picked],
                   [curves[i] for i in picked], title)
    if (config.sweep is not None and REFERENCE_CONDITION in config.conditions
            and len(config.conditions) > 1):
        plot_sweep(out, summary)
    (out / "run.json").write_text(json.dumps(_run_record(jobs, backend, wall), indent=2) + "\n")
    errors = [r for r in rows if r.get("error")]
    for row in errors:
        _log.error("trial user %s scene %s %s: %s", row["user"], row["scene"],
                   row["condition"], row["error"])
    warned = sum(1 for r in rows if r.get("warnings"))
    if warned:
        _log.info("%d of %d trials logged warnings (the warnings column of trials.csv)", warned,
                  len(rows))
    return summary


def _run_record(jobs: int, backend: str, wall: float) -> dict:
    """How and where the study ran (kept out of summary.json, which must not depend on it)."""
    cpu = ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"command": " ".join(sys.argv), "finished": datetime.datetime.now().isoformat(),
            "wall_time_s": wall, "jobs": jobs, "backend": backend,
            "machine": {"platform": platform.platform(), "cpu": cpu, "cpus": os.cpu_count(),
                        "python": platform.python_version(),
                        "drake": importlib.metadata.version("drake")}}


def _conditions(text: str) -> tuple[str, ...]:
    names = tuple(c.strip() for c in text.split(",") if c.strip())
    unknown = [c for c in names if c not in CONDITIONS]
    if unknown or not names:
        raise argparse.ArgumentTypeError(
            f"unknown condition(s) {', '.join(unknown) or '(none given)'}; "
            f"known: {', '.join(CONDITIONS)}")
    return names


def _sweep(text: str):
    try:
        return parse_sweep(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def _positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, not {value}")
    return value


def add_study_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "study", help="run the paired comparison of conditions over simulated users",
        description="Run every (simulated user, randomised scene) pair under every condition and "
        "write trials.csv, p_true.csv, summary.md, summary.json, run.json and PNG plots.")
    p.add_argument("--scenario", type=Path, default=DEFAULT_SCENARIO,
                   help="base scenario YAML (default: %(default)s)")
    p.add_argument("--conditions", type=_conditions, default=",".join(DEFAULT_CONDITIONS),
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
    p.set_defaults(run=_run)


def _run(args: argparse.Namespace) -> int:
    from drake_sa.cli import default_out_dir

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
    summary = run_study(config, out, args.jobs, args.backend, args.ray_address, args.progress,
                        args.resume)
    print((out / "summary.md").read_text())
    print(f"Results in {out}/: " + ", ".join(sorted(p.name for p in out.iterdir())))
    return 1 if summary["study"]["errors"] else 0
