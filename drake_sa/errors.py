"""drake-sa's exceptions: one root, so a caller (the command line) can catch every bad input.

Each message names where the bad value came from (file and line, key, column or flag); the
command line prints it in one line and exits with status 2.
"""

from __future__ import annotations

from pathlib import Path


class DrakeSaError(ValueError):
    """Something a user supplied cannot be used; the message says what and where."""


class ScenarioError(DrakeSaError):
    """A scenario (file, key or command-line override) that cannot be used."""


class UnreachableGoal(ScenarioError):
    """A goal none of whose grasp targets the arm can reach."""


class ReplayError(DrakeSaError):
    """A bad replay option."""


class OptionError(DrakeSaError):
    """A command-line option that cannot be used (an output path, a count); the message names
    the flag."""


class DataFileError(DrakeSaError):
    """A data file that cannot be used; the message names the file, the line and the column."""

    def __init__(self, path: Path | str, line: int | None, column: str | None, message: str):
        where = str(path) if line is None else f"{path}:{line}"
        what = f"column {column!r}: " if column else ""
        super().__init__(f"{where}: {what}{message}")
        self.path, self.line, self.column = Path(path), line, column


class DatasetError(DataFileError):
    """Data that breaks a documented convention of its whole dataset (a participant its listing
    does not know, timestamps in seconds where ms are documented, a missing ``setup/``): no
    repair can guess what was meant, and skipping the recording would hide it, so an import
    stops at it."""


__all__ = ["DrakeSaError", "ScenarioError", "UnreachableGoal", "ReplayError", "OptionError",
           "DataFileError", "DatasetError"]
