"""CSV files with a header row, read with one set of rules and errors that name the place.

Every reader of recorded data (Pupil exports, episodes, GAIPAT) shares these rules, so a file is
not accepted by one reader and refused by another: UTF-8 with or without a byte-order mark; the
first row is the header; a row with more or fewer cells than the header is an error; blank lines
are skipped. A broken rule raises :class:`~drake_sa.errors.DataFileError` naming the file, the
line and the column. :func:`read_csv_table` keeps every cell as text (small files, text columns);
:func:`read_number_table` reads only numbers, fast, for large files.
"""

from __future__ import annotations

import array
import csv
import dataclasses
import math
import warnings
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np

from drake_sa.errors import DataFileError

#: CSV text encoding: UTF-8, and a byte-order mark (Excel writes one) is not part of the header.
ENCODING = "utf-8-sig"


@dataclasses.dataclass(frozen=True)
class CsvTable:
    """The text cells of a CSV file with a header: ``cells[name][k]`` is row k of that column.

    ``lines[k]`` is the 1-based line number of row k in the file (the header is line 1).
    """

    path: Path
    header: tuple[str, ...]
    cells: dict[str, list[str]]
    lines: np.ndarray

    def __len__(self) -> int:
        return int(self.lines.size)

    def column(self, names: str | Sequence[str]) -> str | None:
        """The first of ``names`` (aliases, newest first) that the header has, else None."""
        return _first_column(self.header, names)

    def require(self, names: str | Sequence[str]) -> str:
        """Like :meth:`column`, but a missing column is a :class:`DataFileError` on line 1."""
        return _require_column(self.path, self.header, names)

    def floats(self, names: str | Sequence[str], optional: bool = False,
               allow_empty: bool = False) -> np.ndarray | None:
        """A number column as float; an empty cell is NaN only with ``allow_empty``.

        With ``optional``, a missing column gives None instead of an error.
        """
        name = self.column(names) if optional else self.require(names)
        if name is None:
            return None
        out = np.empty(len(self))
        for k, text in enumerate(self.cells[name]):
            text = text.strip()
            if text == "" and allow_empty:
                out[k] = np.nan
                continue
            try:
                out[k] = float(text)
            except ValueError:
                raise DataFileError(self.path, int(self.lines[k]), name,
                                    f"expected a number, got {text!r}") from None
        return out

    def ints(self, names: str | Sequence[str], optional: bool = False) -> np.ndarray | None:
        """A whole-number column as int64 (``12`` or ``12.0``)."""
        values = self.floats(names, optional=optional)
        if values is None:
            return None
        return _whole_numbers(self, values, self.column(names))

    def texts(self, names: str | Sequence[str], optional: bool = False) -> list[str] | None:
        """A text column, stripped."""
        name = self.column(names) if optional else self.require(names)
        return None if name is None else [c.strip() for c in self.cells[name]]

    def bools(self, names: str | Sequence[str]) -> np.ndarray:
        """A True/False column (Pupil writes ``True``/``False``; 1/0 accepted)."""
        name = self.require(names)
        out = np.empty(len(self), dtype=bool)
        for k, text in enumerate(self.cells[name]):
            t = text.strip().lower()
            if t not in ("true", "false", "1", "0"):
                raise DataFileError(self.path, int(self.lines[k]), name,
                                    f"expected True or False, got {text!r}")
            out[k] = t in ("true", "1")
        return out


def _first_column(header: Sequence[str], names: str | Sequence[str]) -> str | None:
    for name in ([names] if isinstance(names, str) else names):
        if name in header:
            return name
    return None


def _require_column(path: Path, header: Sequence[str], names: str | Sequence[str]) -> str:
    found = _first_column(header, names)
    if found is None:
        aliases = [names] if isinstance(names, str) else list(names)
        alt = f" (or {', '.join(repr(a) for a in aliases[1:])})" if len(aliases) > 1 else ""
        raise DataFileError(path, 1, aliases[0], f"missing column{alt}; the header has "
                            f"{', '.join(header)}")
    return found


def _whole_numbers(table: CsvTable | NumberTable, values: np.ndarray, name: str) -> np.ndarray:
    bad = np.flatnonzero(~np.isfinite(values) | (values != np.round(values)))
    if bad.size:
        k = int(bad[0])
        raise DataFileError(table.path, int(table.lines[k]), name,
                            f"expected a whole number, got {values[k]:g}")
    return values.astype(np.int64)


def _open_text(path: Path):
    try:
        return path.open(newline="", encoding=ENCODING)
    except OSError as e:
        raise DataFileError(path, None, None, f"cannot read the file ({e.strerror})") from None


def _rows(path: Path, handle) -> Iterator[tuple[int, list[str]]]:
    """(line number, cells) of every row after the header, blank ones skipped; the header is
    the first item, with line 1. Each error names the line."""
    reader = csv.reader(handle)
    try:
        header = next(reader, None)
        if header is None:
            raise DataFileError(path, 1, None, "empty file: expected a header row")
        yield 1, [h.strip() for h in header]
        for row in reader:
            if not row or all(c.strip() == "" for c in row):
                continue
            yield reader.line_num, row
    except csv.Error as e:
        raise DataFileError(path, reader.line_num, None, f"not valid CSV ({e})") from None
    except UnicodeDecodeError as e:
        raise DataFileError(path, None, None, f"not UTF-8 text ({e.reason})") from None


def _check_width(path: Path, line: int, row: list[str], header: Sequence[str]) -> None:
    if len(row) < len(header):
        raise DataFileError(path, line, header[len(row)],
                            f"truncated row: {len(row)} of {len(header)} cells")
    if len(row) > len(header):
        raise DataFileError(path, line, None, f"row has {len(row)} cells, the header {len(header)}")


def read_csv_table(path: Path | str) -> CsvTable:
    """Reads a CSV file with a header row; a row with more or fewer cells is an error.

    Blank lines are skipped; a byte-order mark is not part of the first column's name. The
    error for a short (truncated) row names the first missing column. Every cell is kept as
    text, so this is for small files and text columns; :func:`read_number_table` reads the
    numbers of large ones.
    """
    path = Path(path)
    with _open_text(path) as handle:
        rows = _rows(path, handle)
        _, header = next(rows)
        kept, lines = [], []
        for line, row in rows:
            _check_width(path, line, row, header)
            kept.append(row)
            lines.append(line)
    cells = {name: [row[j] for row in kept] for j, name in enumerate(header)}
    return CsvTable(path, tuple(header), cells, np.asarray(lines, dtype=np.int64))


@dataclasses.dataclass(frozen=True)
class NumberTable:
    """Number columns of a CSV file: ``values[name]`` (N,) float, NaN for an empty cell or
    ``nan``; ``lines[k]`` the 1-based line of row k. Only the columns asked for are kept."""

    path: Path
    header: tuple[str, ...]
    values: dict[str, np.ndarray]
    lines: np.ndarray

    def __len__(self) -> int:
        return int(self.lines.size)

    def column(self, names: str | Sequence[str]) -> str | None:
        """The first of ``names`` that was read, else None."""
        return _first_column(tuple(self.values), names)

    def floats(self, names: str | Sequence[str], optional: bool = False,
               allow_empty: bool = False) -> np.ndarray | None:
        """A column read; an empty cell (NaN) is an error unless ``allow_empty``; None if the
        file lacks an ``optional`` column."""
        name = self.column(names)
        if name is None:
            if optional:
                return None
            raise KeyError(f"{names!r} was not read")
        values = self.values[name]
        if not allow_empty:
            empty = np.flatnonzero(np.isnan(values))
            if empty.size:
                raise DataFileError(self.path, int(self.lines[empty[0]]), name,
                                    "expected a number, got an empty cell or nan")
        return values

    def ints(self, names: str | Sequence[str]) -> np.ndarray:
        """A whole-number column as int64 (``12`` or ``12.0``)."""
        return _whole_numbers(self, self.floats(names), self.column(names))


def read_number_table(path: Path | str, columns: Sequence[str | Sequence[str]],
                      optional: Sequence[str | Sequence[str]] = ()) -> NumberTable:
    """Reads number columns of a CSV file, with :func:`read_csv_table`'s rules and errors.

    ``columns`` are required (each a name or aliases, newest first), ``optional`` ones may be
    missing. Cells become float: empty or ``nan`` → NaN; text is an error naming line and
    column. Every row is checked for the header's width whether or not its cells are read.

    Why two paths: a file whose every column is asked for, with one row per line, is parsed
    by numpy's C reader (``np.loadtxt``: 2 million rows in seconds, memory for the numbers
    only); anything else (other columns, blank lines, quoted newlines, a bad cell) goes row by
    row through the csv module into preallocated arrays (no per-row objects kept), which is
    also what finds the line of an error.
    """
    path = Path(path)
    with _open_text(path) as handle:
        _, header = next(_rows(path, handle))
    names = [_require_column(path, header, c) for c in columns]
    names += [n for n in (_first_column(header, c) for c in optional) if n is not None]
    index = [header.index(n) for n in names]
    values = None
    if sorted(index) == list(range(len(header))):
        values = _load_fast(path, len(header))
    if values is None:
        values, lines = _load_rows(path, header, index)
        index = list(range(len(names)))
    else:
        lines = np.arange(2, values.shape[0] + 2, dtype=np.int64)
    return NumberTable(path, tuple(header), {n: np.ascontiguousarray(values[:, j])
                                             for n, j in zip(names, index)}, lines)


def _number_or_nan(text: str) -> float:
    return float(text) if text.strip() else math.nan


def _count_lines(path: Path) -> int:
    """Lines in the file (a last line without a newline counts), read in 16 MB blocks."""
    count, last = 0, b"\n"
    with path.open("rb") as f:
        while block := f.read(1 << 24):
            count += block.count(b"\n")
            last = block[-1:]
    return count + (last != b"\n")


def _load_fast(path: Path, width: int) -> np.ndarray | None:
    """Every column by np.loadtxt, or None when the row-by-row reader must decide: a parse
    error, a row of empty cells (that reader skips it), or a line count that shows blank
    lines or multi-line cells (the line numbers would be wrong)."""
    try:
        with warnings.catch_warnings():      # a header-only file is an empty table, not news
            warnings.simplefilter("ignore", UserWarning)
            values = np.loadtxt(path, delimiter=",", skiprows=1, comments=None, quotechar='"',
                                encoding=ENCODING, converters=_number_or_nan, ndmin=2,
                                dtype=float)
    except (ValueError, UnicodeDecodeError):
        return None
    if values.shape[1] != width and values.shape[0] > 0:
        return None
    if values.shape[0] and np.any(np.all(np.isnan(values), axis=1)):
        return None
    if _count_lines(path) != values.shape[0] + 1:
        return None
    return values.reshape(-1, width)


def _load_rows(path: Path, header: Sequence[str], index: Sequence[int],
               ) -> tuple[np.ndarray, np.ndarray]:
    columns = [array.array("d") for _ in index]
    lines = array.array("q")
    with _open_text(path) as handle:
        rows = _rows(path, handle)
        next(rows)
        for line, row in rows:
            if len(row) != len(header):
                _check_width(path, line, row, header)
            for out, j in zip(columns, index):
                text = row[j]
                try:
                    out.append(float(text))
                except ValueError:
                    if text.strip():
                        raise DataFileError(path, line, header[j],
                                            f"expected a number, got {text.strip()!r}") from None
                    out.append(math.nan)
            lines.append(line)
    values = np.column_stack([np.frombuffer(c, dtype=float) for c in columns]) if columns else (
        np.empty((len(lines), 0)))
    return values.reshape(len(lines), len(index)), np.frombuffer(lines, dtype=np.int64).copy()
