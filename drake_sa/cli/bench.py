"""``drake-sa bench``: real-time factors of the diagrams and the per-tick cost of the policy."""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "bench", help="measure speed and scaling",
        description="Real-time factors of the diagrams and the per-tick cost of the policy. "
        "Figures, not pass/fail: these machines are shared and noisy, so compare the ratios "
        "measured in one run.")
    p.add_argument("--json", type=Path, default=None, metavar="PATH",
                   help="also write the figures as JSON")
    p.add_argument("--sim-time", type=float, default=5.0,
                   help="simulated seconds per real-time-factor run (default: %(default)s)")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from drake_sa.sim.bench import run_bench

    report = run_bench(args.sim_time)
    _print(report)
    if args.json is not None:
        args.json.write_text(json.dumps(report, indent=2) + "\n")
    return 0


def _print(report: dict) -> None:
    rtf = report["realtime_factor"]
    print("real-time factor (simulated s per wall s; > 1 is faster than real time)")
    print(f"  (a) teleop, plant + diff IK + simulated user   {rtf['teleop']:6.2f}")
    print(f"  (b) shared_gaze, projected fiducials            {rtf['shared_gaze_projected']:6.2f}")
    print(f"  (c) shared_gaze, 30 Hz rendering + AprilTags    {rtf['shared_gaze_rendered']:6.2f}")
    print(f"  wall time (b)/(a) for the same simulated time   "
          f"{report['wall_ratio_shared_gaze_over_teleop']:6.2f}")
    print("belief update + QMDP command per tick")
    for n, ms in report["policy_tick_ms"].items():
        print(f"  {int(n):5d} targets  {ms:8.3f} ms")
    fit = report["policy_tick_fit"]
    print(f"  fit: {fit['ms_fixed']:.3f} ms + {fit['us_per_target']:.3f} µs per target")
