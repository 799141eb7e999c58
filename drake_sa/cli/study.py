"""``drake-sa study``: plans, runs and reports a study (:mod:`drake_sa.study`)."""

from __future__ import annotations

import argparse
import importlib.util
import os
import socket
import sys
from pathlib import Path

from drake_sa.cli.outputs import (
    DURATION,
    SEED,
    SET_HELP,
    check_out_dir,
    default_out_dir,
    integer,
    nonempty_path,
    setting,
)
from drake_sa.common.paths import DEFAULT_SCENARIO
from drake_sa.common.yaml_schema import Range
from drake_sa.errors import OptionError
from drake_sa.sim.conditions import CONDITIONS, PAPER_CONDITIONS

# The counts' upper bounds are typo guards: 10,000 users of 4 scenes and 3 conditions are
# already 120,000 trials (about a week at 15-20 trials a minute).
USERS = integer(Range(1, 10_000, "", "at least 1 user", integer=True))
SCENES = integer(Range(1, 10_000, "", "at least 1 scene", integer=True))
JOBS = integer(Range(1, 1024, "", "at least 1 process", integer=True))
#: How long the TCP probe of --ray-address waits [s]; Ray's own retries take ~20 s and then
#: raise ConnectionError after printing a warning every second.
RAY_CONNECT_TIMEOUT_S = 5.0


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


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "study", help="run the paired comparison of conditions over simulated users",
        description="Run every (simulated user, randomised scene) pair under every condition and "
        "write trials.csv, p_true.csv, summary.md, summary.json, run.json and PNG plots.")
    p.add_argument("--scenario", type=nonempty_path, default=DEFAULT_SCENARIO,
                   help="base scenario YAML (default: %(default)s)")
    p.add_argument("--user-from", type=nonempty_path, default=None, metavar="YAML",
                   help="run this scenario's user: block on --scenario's layout, e.g. "
                   "--scenario diagrams/dense.yaml --user-from diagrams/harmonic.yaml (the "
                   "calibrated user); the merged scenario is written into --out")
    p.add_argument("--conditions", type=_conditions, default=",".join(PAPER_CONDITIONS),
                   help="comma-separated conditions (default: %(default)s; also blend, "
                   "gaze_only, oracle)")
    p.add_argument("--users", type=USERS, default=10,
                   help="simulated users, parameters drawn per user (default: %(default)s)")
    p.add_argument("--scenes", type=SCENES, default=4,
                   help="randomised object layouts (default: %(default)s)")
    p.add_argument("--seed", type=SEED, default=0,
                   help="the study's seed (default: %(default)s)")
    p.add_argument("--jobs", type=JOBS, default=os.cpu_count() or 1,
                   help="parallel processes (default: the CPU count, %(default)s)")
    p.add_argument("--duration", type=DURATION, default=None,
                   help="override the scenario's per-trial time limit [s]")
    p.add_argument("--set", type=setting, action="append", default=[], metavar="KEY=VALUE",
                   dest="settings", help=SET_HELP)
    p.add_argument("--localization", choices=("projected", "detected"), default="projected",
                   help="how gaze conditions find the objects (default: %(default)s; detected "
                   "renders and detects AprilTags, about 7x slower)")
    p.add_argument("--sweep", type=_sweep, default=None, metavar="FIELD=V1,V2,...",
                   help="run the study at each value of one parameter, e.g. "
                   "goal_fixation_share=0.05,0.15,0.3,0.5 (eyes), rationality=3,10,30 or "
                   "modal=0,1 (joystick), gaze_weight=0.3,1 (fusion)")
    p.add_argument("--backend", choices=("local", "ray"), default="local",
                   help="local process pool, or Ray tasks (pip install 'drake-sa[ray]')")
    p.add_argument("--ray-address", default=None,
                   help="Ray cluster address (default: start a local Ray runtime)")
    p.add_argument("--out", type=nonempty_path, default=None,
                   help="output folder (default: a new folder under runs/)")
    p.add_argument("--resume", action="store_true",
                   help="keep the trials already in DIR/trials.jsonl (an interrupted run of the "
                   "same study, --out required) and run only the rest and those that raised")
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=True,
                   help="show the progress bar (default: on)")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    # Everything is checked before the first trial: the options here, then the scenario with
    # --duration and each --sweep value as the field it sets (check_study).
    if args.resume and args.out is None:
        raise OptionError("--resume needs the --out folder of the run to resume")
    out = args.out or default_out_dir("study")
    check_out_dir(out, "--out")
    if args.resume:
        check_resumable(out)
    if args.ray_address is not None and args.backend != "ray":
        raise OptionError("--ray-address needs --backend ray")
    if args.backend == "ray":
        check_ray(args.ray_address)
    from drake_sa.study.plan import StudyConfig, check_study
    from drake_sa.study.run import run_study

    scenario = args.scenario
    if args.user_from is not None:
        scenario = _with_user_from(args.scenario, args.user_from, out)

    try:
        config = StudyConfig(scenario=scenario, users=args.users, scenes=args.scenes,
                             conditions=args.conditions, seed=args.seed, sweep=args.sweep,
                             duration=args.duration, localization=args.localization,
                             settings=tuple(args.settings))
    except ValueError as e:
        raise OptionError(str(e)) from None
    check_study(config)
    try:
        summary = run_study(config, out, args.jobs, args.backend, args.ray_address,
                            args.progress, args.resume)
    except ConnectionError as e:  # ray.init: the probe got through, the cluster did not answer
        raise OptionError(f"--ray-address {args.ray_address}: {e} (it takes connections, but "
                          "no Ray cluster answered)") from None
    except KeyboardInterrupt:
        journal = out / "trials.jsonl"
        kept = sum(1 for line in journal.open() if line.endswith("\n")) if journal.exists() else 0
        print(f"\ndrake-sa study: interrupted; {kept} finished trial(s) are kept in {journal} "
              f"(run the same command with --resume --out {out} to finish)", file=sys.stderr)
        return 130
    print((out / "summary.md").read_text())
    print(f"Results in {out}/: " + ", ".join(sorted(p.name for p in out.iterdir()
                                                    if not p.name.startswith("."))))
    return 1 if summary["study"]["errors"] else 0


def check_resumable(out: Path) -> None:
    """Raises OptionError unless ``out`` is a study's folder (it holds the journal, trials.jsonl):
    --resume on a missing, empty or other folder started a fresh study there, silently."""
    from drake_sa.study.run import JOURNAL

    if not out.is_dir():
        raise OptionError(f"--resume --out {out}: no such folder (run without --resume to start "
                          "the study there)")
    if not (out / JOURNAL).is_file():
        what = "an empty folder" if not any(out.iterdir()) else "not a study's folder"
        raise OptionError(f"--resume --out {out}: {what} (no {JOURNAL}; run without --resume "
                          "to start the study there)")


def _with_user_from(scenario: Path, user_from: Path, out: Path) -> Path:
    """The study's scenario with --user-from's user: block, by drake-sa calibrate's mechanism
    (one implementation for both commands), written into ``out`` as
    ``<layout>+user-of-<user's file>.yaml``: the run folder holds the scenario it ran, summary.md
    names both sources, and --resume finds the same bytes. Both files are checked before anything
    is written; the merged file is then checked as any scenario (check_study)."""
    from drake_sa.study.calibrate import scenario_with_user_of, user_block

    for flag, path in (("--scenario", scenario), ("--user-from", user_from)):
        if not path.is_file():
            raise OptionError(f"{flag} {path}: no such file")
        try:
            path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as e:
            raise OptionError(f"{flag} {path}: cannot be read as UTF-8 text ({e})") from None
    # Without one, the layout's own user would silently give way to UserConfig's defaults.
    if not user_block(user_from.read_text(encoding="utf-8")).strip():
        raise OptionError(f"--user-from {user_from}: has no top-level user: block")
    out.mkdir(parents=True, exist_ok=True)
    name = f"{scenario.stem}+user-of-{user_from.stem}.yaml"
    return scenario_with_user_of(scenario, user_from, out / name)


def check_ray(address: str | None) -> None:
    """Raises OptionError unless Ray is installed and ``address`` (if any) takes a connection.

    A TCP connection within RAY_CONNECT_TIMEOUT_S, not a Ray handshake: it catches a wrong host
    or port in seconds; a host that accepts but is no Ray cluster is left to ray.init.
    """
    if importlib.util.find_spec("ray") is None:
        raise OptionError("--backend ray needs Ray: pip install 'drake-sa[ray]'")
    if address is None or address in ("auto", "local"):
        return
    host, port = _ray_host_port(address)
    try:
        socket.create_connection((host, port), timeout=RAY_CONNECT_TIMEOUT_S).close()
    except OSError as e:
        why = e.strerror or str(e) or type(e).__name__
        raise OptionError(f"--ray-address {address}: cannot connect to {host}:{port} within "
                          f"{RAY_CONNECT_TIMEOUT_S:g} s ({why})") from None


def _ray_host_port(address: str) -> tuple[str, int]:
    """``HOST:PORT`` (a cluster's GCS, default port 6379) or ``ray://HOST:PORT`` (Ray Client,
    default 10001)."""
    client = address.startswith("ray://")
    rest = address.removeprefix("ray://")
    host, sep, port = rest.rpartition(":")
    if not sep:
        host, port = rest, "10001" if client else "6379"
    if not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise OptionError(f"--ray-address {address}: expected HOST:PORT, ray://HOST:PORT or auto")
    return host.strip("[]"), int(port)
