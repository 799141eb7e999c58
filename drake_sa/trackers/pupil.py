"""Readers for Pupil Core recordings and Pupil Player exports (Pupil Labs' documented formats).

Each reader returns a small frozen dataclass of numpy arrays. A malformed file raises
:class:`DataFileError`, whose message names the file, the line and the column
(``gaze_positions.csv:12: column 'confidence': expected a number, got 'abc'``), and which the
``drake-sa`` command line reports as ``drake-sa: error: ...``.

Facts used here (Pupil's documentation):
  - normalised coordinates have their origin at the BOTTOM-left and range over [0, 1], so in a
    W×H image the pixel is (x·W, (1 − y)·H) (:func:`normalized_to_pixels`);
  - older exports name some columns differently (``timestamp`` for ``gaze_timestamp``, ``index``
    for ``world_index``, ``world_frame_idx`` and ``on_srf`` in surface exports); both are accepted;
  - Pupil's own tools drop gaze with confidence below 0.6 (the readers' default threshold);
  - Pupil time → Unix time: Unix = Pupil time + start_time_system_s − start_time_synced_s
    (:meth:`RecordingInfo.pupil_to_unix`).

Rules, the same in every reader (each broken one is an error naming the file, line and column):
  - CSV files are UTF-8, with or without a byte-order mark; the first row is the header; a row
    with more or fewer cells than the header is an error; blank lines are skipped;
  - confidence (gaze, fixations, blinks, surface gaze) lies in [0, 1]; anything else, NaN
    included, is an error (it is not dropped by one reader and kept by another);
  - timestamps are finite numbers and do not decrease down the file (gaze_timestamp,
    the fixations' and blinks' start_timestamp; world_timestamps.npy by index); equal
    timestamps are allowed (Pupil's binocular and monocular gaze can share one);
  - ±inf is an error in every number column;
  - a gaze position (norm_pos, a surface's x_norm/y_norm and x_scaled/y_scaled) that is NaN or
    empty is a blink or lost pupil, "no gaze", and is kept as NaN; Pupil gives such samples
    confidence 0, so a NaN position with confidence > 0 is an error; gaze_point_3d may be empty
    (2D gaze mapping);
  - a fixation has a finite position, duration ≥ 0 and dispersion ≥ 0; a blink ends at or after
    its start and has duration ≥ 0; an end frame index is not before its start frame index.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import re
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path

import numpy as np

from drake_sa.common.confidence import DEFAULT_MIN_CONFIDENCE
from drake_sa.errors import DataFileError
from drake_sa.trackers.csv_table import (
    CsvTable,
    NumberTable,
    read_csv_table,
    read_number_table,
)

_log = logging.getLogger(__name__)

__all__ = [
    "Blinks",
    "DataFileError",
    "Fixations",
    "GazePositions",
    "MarkerDetections",
    "RecordingInfo",
    "SurfaceGaze",
    "check_confidence",
    "check_finite",
    "check_no_gaze_positions",
    "check_order",
    "gaze_columns",
    "iter_world_frames",
    "marker_id",
    "normalized_to_pixels",
    "read_blinks",
    "read_fixations",
    "read_gaze_positions",
    "read_info",
    "read_marker_detections",
    "read_surface_gaze",
    "read_world_timestamps",
    "world_timing_problems",
    "surface_name",
    "world_video_size",
]

# Rules shared by every reader (see the module docstring) ------------------------------------

def _raise_at(table: CsvTable | NumberTable, bad: np.ndarray, column: str, message: str) -> None:
    k = int(bad[0])
    raise DataFileError(table.path, int(table.lines[k]), column, message.format(k=k))


def check_finite(table: CsvTable | NumberTable, values: np.ndarray, column: str,
                 allow_nan: bool = False) -> np.ndarray:
    """``values`` if none is ±inf (nor NaN, an empty cell, unless ``allow_nan``), else a
    :class:`DataFileError` at the first bad row."""
    bad = np.flatnonzero(np.isinf(values) if allow_nan else ~np.isfinite(values))
    if bad.size:
        _raise_at(table, bad, column, f"expected a finite number, got {values[bad[0]]}")
    return values


def check_confidence(table: CsvTable | NumberTable, values: np.ndarray,
                     column: str = "confidence", allow_nan: bool = False) -> np.ndarray:
    """``values`` if each is in [0, 1] (or NaN, with ``allow_nan``), else an error."""
    inside = (values >= 0.0) & (values <= 1.0)
    bad = np.flatnonzero(~(inside | np.isnan(values)) if allow_nan else ~inside)
    if bad.size:
        _raise_at(table, bad, column, f"confidence must be in [0, 1], got {values[bad[0]]:g}")
    return values


def check_order(table: CsvTable | NumberTable, t: np.ndarray, column: str,
                strict: bool = False) -> np.ndarray:
    """``t`` if it does not decrease (with ``strict``: increases) down the file, else an
    error at the first row out of order."""
    step = np.diff(t)
    bad = np.flatnonzero(step <= 0 if strict else step < 0) + 1
    if bad.size:
        k = int(bad[0])
        rule = "increase" if strict else "not decrease"
        _raise_at(table, bad, column, f"times must {rule} ({t[k].item()!r} after "
                  f"{t[k - 1].item()!r})")
    return t


def check_no_gaze_positions(table: CsvTable | NumberTable, xy: np.ndarray,
                            confidence: np.ndarray, columns: Sequence[str]) -> np.ndarray:
    """``xy`` (N, 2) if no coordinate is ±inf and every NaN one (a blink: no gaze) has
    confidence 0, as Pupil writes them; else an error."""
    for j, column in enumerate(columns):
        check_finite(table, xy[:, j], column, allow_nan=True)
    bad = np.flatnonzero(np.any(np.isnan(xy), axis=1) & (confidence != 0.0))
    if bad.size:
        column = columns[int(np.flatnonzero(np.isnan(xy[bad[0]]))[0])]
        _raise_at(table, bad, column, "no position (empty or nan: a blink) needs confidence 0, "
                  f"got {confidence[bad[0]]:g}")
    return xy


def _not_before(table: CsvTable | NumberTable, end: np.ndarray, start: np.ndarray,
                end_column: str, start_column: str) -> None:
    bad = np.flatnonzero(end < start)
    if bad.size:
        k = int(bad[0])
        _raise_at(table, bad, end_column, f"{end[k].item()!r} is before {start_column} "
                  f"{start[k].item()!r}")


def _non_negative(table: CsvTable | NumberTable, values: np.ndarray, column: str) -> np.ndarray:
    check_finite(table, values, column)
    bad = np.flatnonzero(values < 0)
    if bad.size:
        _raise_at(table, bad, column, f"must be >= 0, got {values[bad[0]]:g}")
    return values


def normalized_to_pixels(norm_xy: np.ndarray, width: float, height: float) -> np.ndarray:
    """Pupil normalised coordinates (origin bottom-left) → pixels (origin top-left, y down).

    pixels = (x·W, (1 − y)·H); shape (..., 2) in, (..., 2) out.
    """
    norm_xy = np.asarray(norm_xy, dtype=float)
    return np.stack([norm_xy[..., 0] * width, (1.0 - norm_xy[..., 1]) * height], axis=-1)


def _confident(table: CsvTable | NumberTable, confidence: np.ndarray,
               min_confidence: float) -> np.ndarray:
    keep = confidence >= min_confidence
    _log.debug("%s: kept %d of %d rows with confidence >= %g", table.path.name, int(keep.sum()),
               keep.size, min_confidence)
    return keep


def _take(obj, keep: np.ndarray):
    """A copy of a dataclass of arrays with every array field indexed by ``keep``."""
    changes = {f.name: getattr(obj, f.name)[keep] for f in dataclasses.fields(obj)
               if isinstance(getattr(obj, f.name), np.ndarray)}
    return dataclasses.replace(obj, **changes)


# ---------------------------------------------------------------------------------------------
# Gaze, fixations, blinks
# ---------------------------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class GazePositions:
    """``gaze_positions.csv``: N gaze samples in the world camera image.

    timestamp (N,) s Pupil time; world_index (N,) the world frame; confidence (N,) in [0, 1];
    norm_pos (N, 2) normalised, origin bottom-left; gaze_point_3d (N, 3) mm in the world camera
    frame (NaN where absent, e.g. 2D gaze mapping); lines (N,) the rows' line numbers.
    """

    path: Path
    timestamp: np.ndarray
    world_index: np.ndarray
    confidence: np.ndarray
    norm_pos: np.ndarray
    gaze_point_3d: np.ndarray
    lines: np.ndarray

    def __len__(self) -> int:
        return int(self.timestamp.size)

    def pixels(self, width: float, height: float) -> np.ndarray:
        """The gaze points (N, 2) in pixels of a W×H world image."""
        return normalized_to_pixels(self.norm_pos, width, height)


def gaze_columns(table: NumberTable, stamp: Sequence[str], xy: Sequence[str],
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(timestamps, confidence, positions (N, 2)) of a gaze table's ``stamp`` (aliases),
    confidence and ``xy`` columns, with the module's rules."""
    name = table.column(stamp)
    t = check_order(table, check_finite(table, table.floats(name, allow_empty=True), name), name)
    confidence = check_confidence(table, table.floats("confidence", allow_empty=True))
    position = np.column_stack([table.floats(c, allow_empty=True) for c in xy])
    return t, confidence, check_no_gaze_positions(table, position.reshape(len(table), 2),
                                                  confidence, xy)


#: gaze_positions.csv's columns read (aliases newest first).
GAZE_TIMESTAMP = ("gaze_timestamp", "timestamp")
GAZE_COLUMNS = (GAZE_TIMESTAMP, "confidence", "norm_pos_x", "norm_pos_y")


def read_gaze_positions(path: Path | str,
                        min_confidence: float = DEFAULT_MIN_CONFIDENCE) -> GazePositions:
    """Reads ``gaze_positions.csv``, keeping rows with confidence ≥ ``min_confidence`` (0: all;
    a blink, NaN position with confidence 0, is then kept as no gaze)."""
    xyz = [f"gaze_point_3d_{a}" for a in "xyz"]
    table = read_number_table(path, GAZE_COLUMNS + (("world_index", "index"),), optional=xyz)
    t, confidence, norm_pos = gaze_columns(table, GAZE_TIMESTAMP, ("norm_pos_x", "norm_pos_y"))
    point = [table.floats(c, optional=True, allow_empty=True) for c in xyz]
    gaze = GazePositions(
        path=table.path, timestamp=t, world_index=table.ints(["world_index", "index"]),
        confidence=confidence, norm_pos=norm_pos,
        gaze_point_3d=np.column_stack([np.full(len(table), np.nan) if c is None else
                                       check_finite(table, c, name, allow_nan=True)
                                       for c, name in zip(point, xyz)]).reshape(len(table), 3),
        lines=table.lines)
    return _take(gaze, _confident(table, gaze.confidence, min_confidence))


@dataclasses.dataclass(frozen=True)
class Fixations:
    """``fixations.csv``: N fixations (Pupil's dispersion-based detector).

    id (N,); start_timestamp (N,) s; duration_s (N,) s (the file has ms); start/end_frame_index (N,);
    norm_pos (N, 2) normalised, origin bottom-left; dispersion_deg (N,); confidence (N,).
    """

    path: Path
    id: np.ndarray
    start_timestamp: np.ndarray
    duration_s: np.ndarray
    start_frame_index: np.ndarray
    end_frame_index: np.ndarray
    norm_pos: np.ndarray
    dispersion_deg: np.ndarray
    confidence: np.ndarray
    lines: np.ndarray

    def __len__(self) -> int:
        return int(self.id.size)

    @property
    def end_timestamp(self) -> np.ndarray:
        """start + duration [s]."""
        return self.start_timestamp + self.duration_s

    def pixels(self, width: float, height: float) -> np.ndarray:
        """The fixation centres (N, 2) in pixels of a W×H world image."""
        return normalized_to_pixels(self.norm_pos, width, height)


def read_fixations(path: Path | str, min_confidence: float = DEFAULT_MIN_CONFIDENCE) -> Fixations:
    """Reads ``fixations.csv`` (duration converted from ms to s), keeping confidence ≥ threshold."""
    table = read_csv_table(path)
    start = table.require(["start_timestamp", "timestamp"])
    first, last = (table.require(c) for c in (["start_frame_index", "start_frame"],
                                               ["end_frame_index", "end_frame"]))
    fixations = Fixations(
        path=table.path,
        id=table.ints("id"),
        start_timestamp=check_order(table, check_finite(table, table.floats(start), start),
                                    start),
        duration_s=_non_negative(table, table.floats("duration"), "duration") / 1000.0,
        start_frame_index=table.ints(first),
        end_frame_index=table.ints(last),
        norm_pos=np.column_stack([check_finite(table, table.floats(c), c)
                                  for c in ("norm_pos_x", "norm_pos_y")]),
        dispersion_deg=_non_negative(table, table.floats("dispersion"), "dispersion"),
        confidence=check_confidence(table, table.floats("confidence")),
        lines=table.lines)
    _not_before(table, fixations.end_frame_index, fixations.start_frame_index, last, first)
    return _take(fixations, _confident(table, fixations.confidence, min_confidence))


@dataclasses.dataclass(frozen=True)
class Blinks:
    """``blinks.csv``: N blinks. Times in s (Pupil time); confidence is the detector's."""

    path: Path
    id: np.ndarray
    start_timestamp: np.ndarray
    duration_s: np.ndarray
    end_timestamp: np.ndarray
    start_frame_index: np.ndarray
    index: np.ndarray
    end_frame_index: np.ndarray
    confidence: np.ndarray
    lines: np.ndarray

    def __len__(self) -> int:
        return int(self.id.size)

    def contains(self, t: np.ndarray) -> np.ndarray:
        """Whether each time t lies within a blink [start, end]."""
        t = np.asarray(t, dtype=float)
        inside = (t[..., None] >= self.start_timestamp) & (t[..., None] <= self.end_timestamp)
        return np.any(inside, axis=-1)


def read_blinks(path: Path | str, min_confidence: float = 0.0) -> Blinks:
    """Reads ``blinks.csv``. Blink confidence is not gaze confidence, so all are kept by default."""
    table = read_csv_table(path)
    start = table.require(["start_timestamp", "timestamp"])
    blinks = Blinks(
        path=table.path,
        id=table.ints("id"),
        start_timestamp=check_order(table, check_finite(table, table.floats(start), start),
                                    start),
        duration_s=_non_negative(table, table.floats("duration"), "duration"),
        end_timestamp=check_finite(table, table.floats("end_timestamp"), "end_timestamp"),
        start_frame_index=table.ints("start_frame_index"),
        index=table.ints(["index", "world_index"]),
        end_frame_index=table.ints("end_frame_index"),
        confidence=check_confidence(table, table.floats("confidence")),
        lines=table.lines)
    _not_before(table, blinks.end_timestamp, blinks.start_timestamp, "end_timestamp", start)
    _not_before(table, blinks.end_frame_index, blinks.start_frame_index, "end_frame_index",
                "start_frame_index")
    return _take(blinks, _confident(table, blinks.confidence, min_confidence))


# ---------------------------------------------------------------------------------------------
# Surface tracker exports
# ---------------------------------------------------------------------------------------------

_SURFACE_FILE = re.compile(r"gaze_positions_on_surface_(?P<name>.+)\.csv")


def surface_name(path: Path | str) -> str:
    """``gaze_positions_on_surface_<name>.csv`` → ``<name>``."""
    match = _SURFACE_FILE.fullmatch(Path(path).name)
    if not match:
        raise DataFileError(path, None, None, "not a gaze_positions_on_surface_<name>.csv file")
    return match.group("name")


@dataclasses.dataclass(frozen=True)
class SurfaceGaze:
    """``gaze_positions_on_surface_<name>.csv``: N gaze samples mapped onto a tracked surface.

    world_timestamp, gaze_timestamp (N,) s; world_index (N,); norm_pos (N, 2) in surface
    coordinates, origin bottom-left of the surface; scaled (N, 2) = norm_pos × the surface's size
    (in the user's units); on_surface (N,) bool; confidence (N,).
    """

    path: Path
    name: str
    world_timestamp: np.ndarray
    world_index: np.ndarray
    gaze_timestamp: np.ndarray
    norm_pos: np.ndarray
    scaled: np.ndarray
    on_surface: np.ndarray
    confidence: np.ndarray
    lines: np.ndarray

    def __len__(self) -> int:
        return int(self.gaze_timestamp.size)


def read_surface_gaze(path: Path | str, min_confidence: float = DEFAULT_MIN_CONFIDENCE,
                      on_surface_only: bool = False) -> SurfaceGaze:
    """Reads a surface gaze export, keeping confidence ≥ threshold (and on-surface rows only)."""
    path = Path(path)
    match = _SURFACE_FILE.fullmatch(path.name)
    name = match.group("name") if match else path.stem
    table = read_csv_table(path)
    numbers = {c: table.floats(c, allow_empty=c != "world_timestamp")
               for c in ("world_timestamp", "gaze_timestamp", "confidence", "x_norm", "y_norm",
                         "x_scaled", "y_scaled")}
    numbers = NumberTable(table.path, table.header, numbers, table.lines)
    t, confidence, norm_pos = gaze_columns(numbers, ("gaze_timestamp",), ("x_norm", "y_norm"))
    gaze = SurfaceGaze(
        path=table.path, name=name,
        world_timestamp=check_finite(table, numbers.values["world_timestamp"], "world_timestamp"),
        world_index=table.ints(["world_index", "world_frame_idx"]),
        gaze_timestamp=t, norm_pos=norm_pos,
        scaled=check_no_gaze_positions(
            table, np.column_stack([numbers.values["x_scaled"], numbers.values["y_scaled"]]),
            confidence, ("x_scaled", "y_scaled")),
        on_surface=table.bools(["on_surf", "on_srf"]),
        confidence=confidence,
        lines=table.lines)
    keep = _confident(table, gaze.confidence, min_confidence)
    if on_surface_only:
        keep &= gaze.on_surface
    return _take(gaze, keep)


_MARKER_UID = re.compile(r".*:(?P<id>[0-9]+)")


def marker_id(uid: str) -> int | None:
    """``apriltag_v3:tag36h11:7`` → 7 (the number after the last colon), else None."""
    match = _MARKER_UID.fullmatch(uid.strip())
    return int(match.group("id")) if match else None


@dataclasses.dataclass(frozen=True)
class MarkerDetections:
    """``marker_detections.csv``: N fiducial detections in world frames.

    world_index (N,); marker_uid (N,) str such as ``apriltag_v3:tag36h11:7``; corners (N, 4, 2) in
    world-image pixels (origin top-left; Pupil writes image coordinates here, not normalised ones).
    """

    path: Path
    world_index: np.ndarray
    marker_uid: np.ndarray
    corners: np.ndarray
    lines: np.ndarray

    def __len__(self) -> int:
        return int(self.world_index.size)

    @property
    def centres(self) -> np.ndarray:
        """The mean of the four corners (N, 2)."""
        return self.corners.mean(axis=1)

    @property
    def marker_ids(self) -> np.ndarray:
        """The numeric id of each uid (N,), −1 where the uid has none."""
        return np.array([(-1 if (m := marker_id(u)) is None else m) for u in self.marker_uid],
                        dtype=np.int64)


def read_marker_detections(path: Path | str) -> MarkerDetections:
    """Reads the surface tracker's ``marker_detections.csv``."""
    table = read_csv_table(path)
    corners = np.stack([np.column_stack([check_finite(table, table.floats(name), name)
                                         for name in (f"corner_{c}_x", f"corner_{c}_y")])
                        for c in range(4)], axis=1).reshape(len(table), 4, 2)
    return MarkerDetections(path=table.path, world_index=table.ints(["world_index", "world_frame_idx"]),
                            marker_uid=np.array(table.texts("marker_uid"), dtype=object),
                            corners=corners, lines=table.lines)


# ---------------------------------------------------------------------------------------------
# Recording files: world timestamps, info.player.json, world video
# ---------------------------------------------------------------------------------------------

def read_world_timestamps(path: Path | str) -> np.ndarray:
    """``world_timestamps.npy``: one Pupil time [s] per world frame, (F,) float, finite and
    non-decreasing (an error names the first bad index)."""
    path = Path(path)
    try:
        values = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as e:
        raise DataFileError(path, None, None, f"not a readable .npy array ({e})") from None
    if values.ndim != 1 or not np.issubdtype(values.dtype, np.number):
        raise DataFileError(path, None, None, f"expected a 1-D array of numbers, got shape "
                            f"{values.shape} of {values.dtype}")
    values = values.astype(float)
    bad = np.flatnonzero(~np.isfinite(values))
    if bad.size:
        raise DataFileError(path, None, None, f"index {bad[0]}: expected a finite timestamp, "
                            f"got {values[bad[0]]}")
    back = np.flatnonzero(np.diff(values) < 0) + 1
    if back.size:
        k = int(back[0])
        raise DataFileError(path, None, None, f"index {k}: timestamps must not decrease "
                            f"({values[k].item()!r} after {values[k - 1].item()!r})")
    return values


#: The longest mean frame period a world camera has [s]: Pupil's run at 30-120 Hz, and one in
#: milliseconds (33 for 30 Hz) is what a mean above 1 s most likely is.
MAX_WORLD_FRAME_PERIOD_S = 1.0


def world_timing_problems(world_t: np.ndarray, gaze_t: np.ndarray, world_path: Path | str,
                          gaze_path: Path | str) -> list[str]:
    """What is suspicious in a recording's clocks, as warnings (the data stays usable): world
    timestamps far apart (in ms, not s), and gaze that never falls within the world video's
    time span (another recording's, or another clock's) — each left as it is, the gaze would
    silently meet no frame."""
    problems = []
    if world_t.size > 1:
        period = float(np.mean(np.diff(world_t)))
        if period > MAX_WORLD_FRAME_PERIOD_S:
            problems.append(f"{world_path}: frames {period:.3g} s apart on average (a world "
                            f"camera's are 1/30-1/120 s): are the timestamps in ms?")
    if world_t.size and gaze_t.size:
        first, last = float(world_t[0]), float(world_t[-1])
        inside = (gaze_t >= first) & (gaze_t <= last)
        if not np.any(inside):
            problems.append(f"{gaze_path}: no gaze sample lies within the world video's time "
                            f"span [{first:.6g}, {last:.6g}] s (the gaze spans "
                            f"[{float(np.min(gaze_t)):.6g}, {float(np.max(gaze_t)):.6g}] s): "
                            "another recording's, or another clock's?")
    return problems


@dataclasses.dataclass(frozen=True)
class RecordingInfo:
    """``info.player.json``: the recording's clocks and metadata."""

    path: Path
    start_time_system_s: float
    start_time_synced_s: float
    duration_s: float | None
    recording_name: str
    raw: dict

    def pupil_to_unix(self, t: np.ndarray | float) -> np.ndarray | float:
        """Unix time = Pupil time + start_time_system_s − start_time_synced_s."""
        return np.asarray(t, dtype=float) + (self.start_time_system_s - self.start_time_synced_s)

    def unix_to_pupil(self, t: np.ndarray | float) -> np.ndarray | float:
        """The inverse of :meth:`pupil_to_unix`."""
        return np.asarray(t, dtype=float) - (self.start_time_system_s - self.start_time_synced_s)


def _unique_keys(pairs: list[tuple[str, object]]) -> dict:
    """json's object hook: a key given twice is an error (json would keep the last silently)."""
    data: dict = {}
    for key, value in pairs:
        if key in data:
            raise ValueError(f"the key {key!r} is given twice")
        data[key] = value
    return data


#: The deepest nesting a JSON file we read may have: episode.json and Pupil's info files nest 2
#: levels; json's parser recurses once per level, and 1,000 levels overflowed Python's stack.
MAX_JSON_DEPTH = 64
_JSON_STRING = re.compile(r'"(?:[^"\\]|\\.)*"')


def _too_deep(text: str) -> int | None:
    """The 1-based line where ``text``'s brackets first nest deeper than MAX_JSON_DEPTH, if
    they do (brackets inside strings do not count). Iterative, so it runs before json does."""
    depth = 0
    for line, row in enumerate(_JSON_STRING.sub('""', text).splitlines(), start=1):
        for char in row:
            if char in "[{":
                depth += 1
                if depth > MAX_JSON_DEPTH:
                    return line
            elif char in "]}":
                depth -= 1
    return None


def load_json(path: Path | str) -> dict:
    """A JSON object from a UTF-8 file (a byte-order mark allowed); a syntax error, bytes that
    are not UTF-8, a key given twice or nesting too deep name the file (and line and column)."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as e:
        raise DataFileError(path, None, None, f"cannot read the file ({e.strerror})") from None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        line = raw[:e.start].count(b"\n") + 1
        raise DataFileError(path, line, None, f"not UTF-8 text (byte 0x{raw[e.start]:02x} at "
                            f"offset {e.start})") from None
    deep = _too_deep(text)
    if deep is not None:
        raise DataFileError(path, deep, None, f"nested more than {MAX_JSON_DEPTH} levels deep "
                            "(an episode's or a recording's description nests 2)")
    try:
        data = json.loads(text, object_pairs_hook=_unique_keys)
    except json.JSONDecodeError as e:
        raise DataFileError(path, e.lineno, None, f"column {e.colno}: invalid JSON ({e.msg})") from None
    except ValueError as e:                      # _unique_keys
        raise DataFileError(path, None, None, str(e)) from None
    if not isinstance(data, dict):
        raise DataFileError(path, 1, None, "expected a JSON object")
    return data


def _json_number(data: dict, key: str, path: Path, required: bool = True) -> float | None:
    value = data.get(key)
    if value is None and not required:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        got = "nothing" if key not in data else repr(value)
        raise DataFileError(path, None, key, f"expected a number, got {got}")
    return float(value)


def read_info(path: Path | str) -> RecordingInfo:
    """Reads ``info.player.json`` (start_time_system_s and start_time_synced_s are required)."""
    path = Path(path)
    data = load_json(path)
    return RecordingInfo(path=path,
                         start_time_system_s=_json_number(data, "start_time_system_s", path),
                         start_time_synced_s=_json_number(data, "start_time_synced_s", path),
                         duration_s=_json_number(data, "duration_s", path, required=False),
                         recording_name=str(data.get("recording_name", "")), raw=data)


def _open_video(path: Path):
    import cv2

    capture = cv2.VideoCapture(str(path))
    if not capture.isOpened():
        raise DataFileError(path, None, None, "OpenCV cannot open this video")
    return capture


def world_video_size(path: Path | str) -> tuple[int, int]:
    """(width, height) of the world video in pixels."""
    import cv2

    capture = _open_video(Path(path))
    try:
        return (int(capture.get(cv2.CAP_PROP_FRAME_WIDTH)),
                int(capture.get(cv2.CAP_PROP_FRAME_HEIGHT)))
    finally:
        capture.release()


def iter_world_frames(path: Path | str, timestamps: np.ndarray | None = None,
                      ) -> Iterator[tuple[int, float, np.ndarray]]:
    """Yields (frame index, Pupil time or NaN, BGR image) for each frame of the world video.

    ``timestamps`` (e.g. from :func:`read_world_timestamps`) gives each frame its time; a video
    longer than the timestamps yields NaN for the extra frames (and logs a warning once).
    """
    capture = _open_video(Path(path))
    warned = False
    try:
        index = 0
        while True:
            ok, frame = capture.read()
            if not ok:
                break
            t = float("nan")
            if timestamps is not None:
                if index < len(timestamps):
                    t = float(timestamps[index])
                elif not warned:
                    _log.warning("%s: more frames than timestamps (%d)", path, len(timestamps))
                    warned = True
            yield index, t, frame
            index += 1
    finally:
        capture.release()


def marker_tracks(detections: MarkerDetections, marker_objects: Mapping[int | str, str],
                  ) -> dict[str, dict[int, np.ndarray]]:
    """Per object name, its marker centre (2,) in each world frame where the marker was detected.

    ``marker_objects`` maps a marker id (7) or uid (``apriltag_v3:tag36h11:7``) to an object name.
    """
    ids = detections.marker_ids
    tracks: dict[str, dict[int, np.ndarray]] = {name: {} for name in marker_objects.values()}
    centres = detections.centres
    for k in range(len(detections)):
        uid = str(detections.marker_uid[k])
        name = marker_objects.get(uid, marker_objects.get(int(ids[k])))
        if name is not None:
            tracks[name][int(detections.world_index[k])] = centres[k]
    return tracks
