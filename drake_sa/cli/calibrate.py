"""``drake-sa calibrate``: the simulated user's figures next to real people's
(:mod:`drake_sa.study.calibrate`)."""

from __future__ import annotations

import argparse
import os

from drake_sa.cli.outputs import DURATION, SEED, check_out_dir, default_out_dir, nonempty_path
from drake_sa.cli.study import JOBS, SCENES, USERS
from drake_sa.common.paths import DIAGRAMS_DIR
from drake_sa.errors import OptionError

HARMONIC_SCENARIO = DIAGRAMS_DIR / "harmonic.yaml"


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "calibrate", help="compare the simulated user with real people's published figures",
        description="Run the calibration studies (the joystick under shared with the gaze off; "
        "the eyes under shared_gaze, same users and scenes) and print each simulated figure "
        "next to the published one: the joystick belief's median stabilisation fraction (45% "
        "for Kinova joystick users on HARMONIC, IROS 2021), the share of fixations on the goal "
        "(16%), the share of trials without one (10%) and the eye-hand lead (0.6 s); with --gaipat, "
        "the eye trials' gaze before the hand's contact beside real people's before their "
        "grasps, by one scorer on the table plane. Writes calibration.md, calibration.json, "
        "eyes.csv, eyes.json, eye_episodes/ and the joystick study's folder.")
    p.add_argument("--scenario", type=nonempty_path, default=HARMONIC_SCENARIO,
                   help="scenario YAML (default: %(default)s, whose user: block is the "
                   "calibrated user)")
    p.add_argument("--user-from", type=nonempty_path, default=None, metavar="YAML",
                   help="use this scenario's user: block on --scenario's layout, e.g. "
                   "--scenario diagrams/dense.yaml --user-from diagrams/harmonic.yaml")
    p.add_argument("--users", type=USERS, default=10,
                   help="simulated users (default: %(default)s)")
    p.add_argument("--scenes", type=SCENES, default=4,
                   help="randomised object layouts (default: %(default)s)")
    p.add_argument("--seed", type=SEED, default=0, help="the studies' seed (default: %(default)s)")
    p.add_argument("--jobs", type=JOBS, default=os.cpu_count() or 1,
                   help="parallel processes (default: the CPU count, %(default)s)")
    p.add_argument("--duration", type=DURATION, default=None,
                   help="override the scenario's per-trial time limit [s]")
    p.add_argument("--eyes", action=argparse.BooleanOptionalAction, default=True,
                   help="also run the eye trials (shared_gaze) (default: on)")
    p.add_argument("--gaipat", type=nonempty_path, default=None, metavar="DIR",
                   help="the GAIPAT dataset's folder (or the episodes drake-sa import gaipat "
                   "wrote): its people's share of gaze on the target before a grasp and their "
                   "gaze lead go in the real-people column (default: those rows say it was "
                   "not given)")
    p.add_argument("--out", type=nonempty_path, default=None,
                   help="output folder (default: a new folder under runs/)")
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=True,
                   help="show the joystick study's progress bar (default: on)")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    out = args.out or default_out_dir("calibrate")
    check_out_dir(out, "--out")
    for flag, path in (("--scenario", args.scenario), ("--user-from", args.user_from)):
        if path is not None and not path.is_file():
            raise OptionError(f"{flag} {path}: no such file")
    if args.gaipat is not None and not args.gaipat.is_dir():
        raise OptionError(f"--gaipat {args.gaipat}: no such folder")
    from drake_sa.study.calibrate import calibrate

    report = calibrate(args.scenario, out, args.users, args.scenes, args.seed, args.jobs,
                       args.duration, args.user_from, args.eyes, args.progress, args.gaipat)
    print((out / "calibration.md").read_text())
    print(f"Results in {out}/")
    eyes_errors = report["eyes"]["errors"] if report["eyes"] is not None else 0
    return 1 if report["joystick"]["errors"] or eyes_errors else 0
