"""Where the commands write their results, and the checks of the options that say where and how
much: each runs before any work starts (a bench or a study must not run for minutes and then
fail to save), creates nothing, and raises OptionError naming the flag.
"""

from __future__ import annotations

import argparse
import datetime
import os
import tempfile
import typing
from pathlib import Path

from drake_sa.common.yaml_schema import Range
from drake_sa.errors import OptionError

# Two rows of drake_sa.sim.scenario's table, repeated here (a test keeps them equal) because
# importing the scenario module loads Drake, and parsing the command line must not.
#: Seeds are 32-bit, as numpy's and Drake's generators take them.
MAX_SEED = 2**32 - 1
#: A trial's time limit [s] (the scenario's ``duration``).
DURATION_RANGE = Range(0.0, 3600.0, "s", "a trial's time limit; an hour at most", True)


def default_out_dir(name: str) -> Path:
    """A new folder under ``runs/`` named by the time and ``name``."""
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    base = Path("runs") / f"{stamp}-{name}"
    out, n = base, 1
    while out.exists():
        n += 1
        out = base.with_name(f"{base.name}-{n}")
    return out


def _kind(path: Path) -> str:
    """What is at ``path``, for a message: "a folder", "a file", "a device", ..."""
    for test, kind in ((Path.is_dir, "a folder"), (Path.is_file, "a file"),
                       (Path.is_char_device, "a device"), (Path.is_block_device, "a device"),
                       (Path.is_fifo, "a pipe"), (Path.is_socket, "a socket")):
        if test(path):
            return kind
    return "a broken link" if path.is_symlink() else "missing"


def _probe(folder: Path, flag: str, target: Path) -> None:
    """Raises OptionError unless a file can be created in ``folder`` (and removes it again).

    Trying is the only test that also holds for root, read-only mounts and /proc.
    """
    try:
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as e:
        raise OptionError(f"{flag} {target}: {folder} is not writable "
                          f"({e.strerror or e})") from None


def check_out_dir(path: Path, flag: str) -> None:
    """Raises OptionError unless ``path`` is a folder we can write in, or can be made one."""
    if (path.exists() or path.is_symlink()) and not path.is_dir():
        raise OptionError(f"{flag} {path}: is {_kind(path)}; give a folder")
    _check_folder(path, flag, path)


def _check_folder(folder: Path, flag: str, target: Path) -> None:
    """``folder`` exists and is writable, or its nearest existing ancestor is a writable folder
    (so it can be made); ``target`` is what the flag names."""
    if folder.is_dir():
        _probe(folder, flag, target)
        return
    ancestor = next(p for p in (folder, *folder.parents) if p.exists())  # "." or "/" at last
    if not ancestor.is_dir():
        raise OptionError(f"{flag} {target}: {ancestor} is {_kind(ancestor)}, so no folder can "
                          "be made under it")
    _probe(ancestor, flag, target)


def check_out_file(path: Path, flag: str) -> None:
    """Raises OptionError unless ``path`` is a file we can (over)write, in a folder we can write
    in or make (nothing is made here)."""
    if path.exists() or path.is_symlink():
        if not path.is_file():
            raise OptionError(f"{flag} {path}: is {_kind(path)}; give a file name")
        if not os.access(path, os.W_OK):
            raise OptionError(f"{flag} {path}: the file is not writable")
    _check_folder(path.parent, flag, path)


def integer(limits: Range) -> typing.Callable[[str], int]:
    """An argparse type: a whole number within ``limits`` (argparse names the flag)."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None
        problem = limits.problem(value)
        if problem:
            raise argparse.ArgumentTypeError(problem)
        return value

    parse.__name__ = "integer"  # argparse's fallback message names the type
    return parse


def number(limits: Range) -> typing.Callable[[str], float]:
    """An argparse type: a number within ``limits``; 'inf' and 'nan' parse, and are then refused
    unless the range holds them."""
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
        problem = limits.problem(value)
        if problem:
            raise argparse.ArgumentTypeError(problem)
        return value

    parse.__name__ = "number"
    return parse


def nonempty_path(text: str) -> Path:
    """An argparse type: a path that is not empty (``Path("")`` would be the current folder, so
    ``--out ""``, an unset shell variable, wrote there) and holds no NUL (no file name can, and
    the OS calls raise ValueError on one)."""
    if not text.strip():
        raise argparse.ArgumentTypeError(f"must not be empty, got {text!r} (give '.' for the "
                                         "current folder)")
    if "\0" in text:
        raise argparse.ArgumentTypeError(f"a path cannot hold a NUL character, got {text!r}")
    return Path(text)


#: Options shared by several commands.
SEED = integer(Range(0, MAX_SEED, integer=True))
DURATION = number(DURATION_RANGE)


#: --set's help, the same on simulate and study.
SET_HELP = ("set one scenario key for this run, as in the file (repeatable): e.g. --set "
            "user.modal=true --set gaze.user.goal_fixation_share=0.3; the keys, their defaults "
            "and ranges are docs/scenario.md")


def setting(text: str):
    """An argparse type for --set KEY=VALUE (:func:`drake_sa.sim.scenario.parse_setting`; its
    range is checked with the scenario)."""
    from drake_sa.sim.scenario import parse_setting

    try:
        return parse_setting(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e).removeprefix("--set ")) from None
