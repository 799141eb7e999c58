"""``drake-sa bench``: real-time factors, where the time goes, and the policy's scaling."""

from __future__ import annotations

import argparse
import json

from drake_sa.cli.outputs import check_out_file, integer, nonempty_path, number
from drake_sa.common.yaml_schema import Range
from drake_sa.errors import OptionError

#: Simulated seconds per repeat: an hour at most (a typo guard; the defaults are 3 s and 1 s).
SIM_TIME = number(Range(0.0, 3600.0, "s", "simulated seconds per repeat", lo_open=True))
REPEATS = integer(Range(1, 100, "", "at least 1 repeat", integer=True))


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "bench", help="measure speed and scaling",
        description="Real-time factors of the teleop, projected-gaze and rendered-gaze diagrams, "
        "run interleaved over several repeats (median and spread), milliseconds per simulated "
        "second of each stage, study throughput with 1 and 2 jobs, and the policy's cost per "
        "tick. Figures, not pass/fail: compare the ratios measured in one run.")
    p.add_argument("--json", type=nonempty_path, default=None, metavar="PATH",
                   help="also write every figure (each repeat included) as JSON")
    p.add_argument("--sim-time", type=SIM_TIME, default=3.0,
                   help="simulated seconds of (a) and (b) per repeat (default: %(default)s)")
    p.add_argument("--render-time", type=SIM_TIME, default=1.0,
                   help="simulated seconds of (c) per repeat (default: %(default)s)")
    p.add_argument("--repeats", type=REPEATS, default=3,
                   help="interleaved repeats of (a), (b), (c) (default: %(default)s)")
    p.add_argument("--renderer", choices=("vtk", "gl"), default="vtk",
                   help="the engine that renders (c) and (c'): vtk (headless anywhere) or gl "
                   "(Drake's OpenGL renderer; needs an X display, e.g. xvfb-run -a drake-sa "
                   "bench --renderer gl) (default: %(default)s)")
    p.add_argument("--study", action=argparse.BooleanOptionalAction, default=True,
                   help="measure study throughput with --jobs 1 and 2 (default: on)")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    if args.json is not None:  # before the minutes of measuring, not after
        check_out_file(args.json, "--json")
    from drake_sa.gaze.systems.world_camera import renderer_problem
    from drake_sa.tools.bench import run_bench

    problem = renderer_problem(args.renderer)
    if problem:
        raise OptionError(f"--renderer {args.renderer}: {problem}")
    from drake_sa.study.run import study_throughput

    report = run_bench(args.sim_time, args.render_time, args.repeats, args.renderer)
    if args.study:
        report["study"] = study_throughput()
    print_report(report)
    if args.json is not None:
        args.json.write_text(json.dumps(report, indent=2) + "\n")
    return 0


def print_report(report: dict) -> None:
    rtf, ratio = report["realtime_factor"], report["wall_ratio_shared_gaze_over_teleop"]

    def spread(figure: dict) -> str:
        return f"{figure['median']:6.2f}  [{figure['min']:.2f}, {figure['max']:.2f}]"

    print(f"real-time factor (simulated s per wall s; > 1 is faster than real time), median "
          f"[min, max] of {report['repeats']} interleaved repeats")
    print(f"  (a) teleop, plant + diff IK + simulated user   {spread(rtf['teleop'])}")
    print(f"  (b) shared_gaze, projected fiducials            "
          f"{spread(rtf['shared_gaze_projected'])}")
    print(f"  (c) shared_gaze, 30 Hz rendering + AprilTags    "
          f"{spread(rtf['shared_gaze_rendered'])}  ({report['renderer']} renderer)")
    print(f"  (c') the same at Pupil Core's 640x480            "
          f"{spread(rtf['shared_gaze_rendered_640x480'])}")
    print(f"  wall time (b)/(a) for the same simulated time   {spread(ratio)}")
    print("where (c)'s time goes, ms of wall time per simulated second")
    stages = report["stage_ms_per_sim_s"]
    for stage, ms in stages.items():
        print(f"  {stage:<16}{ms:9.1f}")
    print(f"  {'total':<16}{sum(stages.values()):9.1f}")
    if "study" in report:
        s = report["study"]
        print(f"study throughput: {s['trials_per_minute_jobs_1']:.1f} trials/min with --jobs 1, "
              f"{s['trials_per_minute_jobs_2']:.1f} with --jobs 2 "
              f"(ratio {s['ratio_jobs_2_over_1']:.2f})")
    print("belief update + QMDP command per tick")
    for n, ms in report["policy_tick_ms"].items():
        print(f"  {int(n):5d} targets  {ms:8.3f} ms")
    fit = report["policy_tick_fit"]
    print(f"  fit: {fit['ms_fixed']:.3f} ms + {fit['us_per_target']:.3f} µs per target")
