"""The ``drake-sa`` command line: argparse only, one module per subcommand.

Each subcommand module registers its parser with ``add_parser`` and imports what it runs (Drake
among it) only when it runs, so ``--help`` and the commands that need no Drake start quickly.
Nothing in the package imports this one.

Every bad input ends the same way: one line ``drake-sa: error: WHERE: WHAT`` on stderr (WHERE is
a flag, or a file, line and key) and exit status 2. argparse's own errors (an unknown choice, a
number out of an option's range) are reworded to that line; the others are DrakeSaError.
"""

from __future__ import annotations

import argparse
import logging
import sys
import typing

import drake_sa
from drake_sa.cli import bench, calibrate, compare, import_data, replay, simulate, study
from drake_sa.errors import DrakeSaError


class _Parser(argparse.ArgumentParser):
    """argparse, with its errors on one line like drake-sa's others (subcommands inherit it)."""

    def error(self, message: str) -> typing.NoReturn:
        self.exit(2, f"{format_error(message)} (see '{self.prog} --help')\n")


def format_error(message: object) -> str:
    """The one line a bad input ends with (newlines of a wrapped message folded)."""
    return "drake-sa: error: " + " ".join(line.strip() for line in str(message).splitlines())


def make_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="drake-sa",
        description="Gaze-informed shared autonomy for an assistive robot arm, in Drake.")
    parser.add_argument("--version", action="version", version=f"%(prog)s {drake_sa.__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="log debug messages")
    subparsers = parser.add_subparsers(dest="command", required=True)
    for command in (simulate, replay, study, compare, calibrate, bench, import_data):
        command.add_parser(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = make_parser().parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO,
                        format="%(levelname)s %(name)s: %(message)s")
    try:
        return args.run(args)
    except DrakeSaError as e:
        print(format_error(e), file=sys.stderr)
        return 2
