"""``drake-sa compare``: the paper's comparison on every shipped layout, and its results page
(:mod:`drake_sa.study.comparison`)."""

from __future__ import annotations

import argparse
import os
import shlex
import sys

from drake_sa.cli.outputs import (
    DURATION,
    SEED,
    check_out_dir,
    check_out_file,
    default_out_dir,
    nonempty_path,
)
from drake_sa.cli.study import JOBS, SCENES, USERS
from drake_sa.errors import OptionError


def _layouts(text: str) -> tuple[str, ...]:
    from drake_sa.study.comparison import LAYOUTS

    names = tuple(n.strip() for n in text.split(",") if n.strip())
    unknown = [n for n in names if n not in LAYOUTS]
    if unknown or not names or len(set(names)) != len(names):
        raise argparse.ArgumentTypeError(
            f"'{text}': give some of {', '.join(LAYOUTS)}, each once")
    return names


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    from drake_sa.study.comparison import CONDITIONS, LAYOUTS
    from drake_sa.study.comparison import SEED as PAGE_SEED

    p = subparsers.add_parser(
        "compare", help="run the five-condition comparison on every layout and write its page",
        description=f"Run a study on each layout ({', '.join(LAYOUTS)}) with HARMONIC's "
        f"calibrated user, under {', '.join(CONDITIONS)}, with the all-axes and the modal "
        "joystick, and write one results page (comparison.md) from the three summaries. "
        "At the defaults that is 1,200 trials: about 70 minutes on 2 cores.")
    p.add_argument("--layouts", type=_layouts, default=",".join(LAYOUTS),
                   help="comma-separated layouts (default: %(default)s)")
    p.add_argument("--users", type=USERS, default=10,
                   help="simulated users per layout (default: %(default)s)")
    p.add_argument("--scenes", type=SCENES, default=4,
                   help="randomised scenes per layout (default: %(default)s)")
    p.add_argument("--seed", type=SEED, default=PAGE_SEED,
                   help="the studies' seed (default: %(default)s, the published page's)")
    p.add_argument("--jobs", type=JOBS, default=os.cpu_count() or 1,
                   help="parallel processes (default: the CPU count, %(default)s)")
    p.add_argument("--duration", type=DURATION, default=None,
                   help="override the scenarios' per-trial time limit [s]")
    p.add_argument("--out", type=nonempty_path, default=None,
                   help="output folder, one study folder per layout in it (default: a new "
                   "folder under runs/)")
    p.add_argument("--resume", action="store_true",
                   help="go on with an interrupted run in --out (required): finished trials "
                   "are kept")
    p.add_argument("--page", type=nonempty_path, default=None, metavar="FILE",
                   help="also write the page there, e.g. docs/comparison.md")
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=True,
                   help="show the progress bars (default: on)")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    if args.resume and args.out is None:
        raise OptionError("--resume needs the --out folder of the run to resume")
    out = args.out or default_out_dir("compare")
    check_out_dir(out, "--out")
    if args.resume:
        # A layout not reached yet has its folder (its merged scenario) but no journal.
        from drake_sa.study.run import JOURNAL

        if not any((out / layout / JOURNAL).is_file() for layout in args.layouts):
            raise OptionError(f"--resume --out {out}: holds no layout's study (run without "
                              "--resume to start there)")
    if args.page is not None:
        check_out_file(args.page, "--page")
    from drake_sa.study.comparison import run_comparison

    # The page names the command that wrote it, as it was typed.
    command = ("drake-sa " + shlex.join(sys.argv[1:]) if sys.argv[1:2] == ["compare"]
               else "drake-sa compare")
    try:
        summaries = run_comparison(out, args.layouts, args.users, args.scenes, args.seed,
                                   args.jobs, args.duration, args.resume, args.progress,
                                   command=command)
    except ValueError as e:
        raise OptionError(str(e)) from None
    except KeyboardInterrupt:
        print(f"\ndrake-sa compare: interrupted; the finished trials are kept in {out}/ (run "
              f"the same command with --resume --out {out} to finish)", file=sys.stderr)
        return 130
    page = (out / "comparison.md").read_text()
    if args.page is not None:
        args.page.write_text(page)
    print(page)
    print(f"Results in {out}/ (comparison.md, comparison.json and one study folder per layout)")
    return 1 if any(s["study"]["errors"] for s in summaries.values()) else 0
