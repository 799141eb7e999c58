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
"""

from __future__ import annotations

import csv
import dataclasses
import json
import logging
import re
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path

import numpy as np

from drake_sa.errors import DataFileError

_log = logging.getLogger(__name__)

__all__ = [
    "DEFAULT_MIN_CONFIDENCE",
    "Blinks",
    "CsvTable",
    "DataFileError",
    "Fixations",
    "GazePositions",
    "MarkerDetections",
    "RecordingInfo",
    "SurfaceGaze",
    "iter_world_frames",
    "marker_id",
    "normalized_to_pixels",
    "read_blinks",
    "read_csv_table",
    "read_fixations",
    "read_gaze_positions",
    "read_info",
    "read_marker_detections",
    "read_surface_gaze",
    "read_world_timestamps",
    "surface_name",
    "world_video_size",
]

#: Pupil's own tools drop gaze samples with confidence below 0.6.
DEFAULT_MIN_CONFIDENCE = 0.6



# ---------------------------------------------------------------------------------------------
# CSV tables
# ---------------------------------------------------------------------------------------------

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
        for name in ([names] if isinstance(names, str) else names):
            if name in self.cells:
                return name
        return None

    def require(self, names: str | Sequence[str]) -> str:
        """Like :meth:`column`, but a missing column is a :class:`DataFileError` on line 1."""
        found = self.column(names)
        if found is None:
            aliases = [names] if isinstance(names, str) else list(names)
            alt = f" (or {', '.join(repr(a) for a in aliases[1:])})" if len(aliases) > 1 else ""
            raise DataFileError(self.path, 1, aliases[0], f"missing column{alt}; the header has "
                                f"{', '.join(self.header)}")
        return found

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
        name = self.column(names)
        bad = np.flatnonzero(~np.isfinite(values) | (values != np.round(values)))
        if bad.size:
            k = int(bad[0])
            raise DataFileError(self.path, int(self.lines[k]), name,
                                f"expected a whole number, got {self.cells[name][k]!r}")
        return values.astype(np.int64)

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


def read_csv_table(path: Path | str) -> CsvTable:
    """Reads a CSV file with a header row; a row with more or fewer cells is an error.

    Blank lines are skipped. The error for a short (truncated) row names the first missing column.
    """
    path = Path(path)
    try:
        handle = path.open(newline="", encoding="utf-8")
    except OSError as e:
        raise DataFileError(path, None, None, f"cannot read the file ({e.strerror})") from None
    with handle:
        reader = csv.reader(handle)
        try:
            header = next(reader, None)
            if header is None:
                raise DataFileError(path, 1, None, "empty file: expected a header row")
            header = [h.strip() for h in header]
            rows, lines = [], []
            for row in reader:
                if not row or all(c.strip() == "" for c in row):
                    continue
                if len(row) < len(header):
                    raise DataFileError(path, reader.line_num, header[len(row)],
                                        f"truncated row: {len(row)} of {len(header)} cells")
                if len(row) > len(header):
                    raise DataFileError(path, reader.line_num, None,
                                        f"row has {len(row)} cells, the header {len(header)}")
                rows.append(row)
                lines.append(reader.line_num)
        except csv.Error as e:
            raise DataFileError(path, reader.line_num, None, f"not valid CSV ({e})") from None
        except UnicodeDecodeError as e:
            raise DataFileError(path, None, None, f"not UTF-8 text ({e.reason})") from None
    cells = {name: [row[j] for row in rows] for j, name in enumerate(header)}
    return CsvTable(path, tuple(header), cells, np.asarray(lines, dtype=np.int64))


def normalized_to_pixels(norm_xy: np.ndarray, width: float, height: float) -> np.ndarray:
    """Pupil normalised coordinates (origin bottom-left) → pixels (origin top-left, y down).

    pixels = (x·W, (1 − y)·H); shape (..., 2) in, (..., 2) out.
    """
    norm_xy = np.asarray(norm_xy, dtype=float)
    return np.stack([norm_xy[..., 0] * width, (1.0 - norm_xy[..., 1]) * height], axis=-1)


def _confident(table: CsvTable, confidence: np.ndarray, min_confidence: float) -> np.ndarray:
    keep = confidence >= min_confidence  # NaN confidence is dropped too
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


def read_gaze_positions(path: Path | str,
                        min_confidence: float = DEFAULT_MIN_CONFIDENCE) -> GazePositions:
    """Reads ``gaze_positions.csv``, keeping rows with confidence ≥ ``min_confidence`` (0: all)."""
    table = read_csv_table(path)
    xyz = [table.floats(f"gaze_point_3d_{a}", optional=True, allow_empty=True) for a in "xyz"]
    gaze = GazePositions(
        path=table.path,
        timestamp=table.floats(["gaze_timestamp", "timestamp"]),
        world_index=table.ints(["world_index", "index"]),
        confidence=table.floats("confidence"),
        norm_pos=np.column_stack([table.floats("norm_pos_x"), table.floats("norm_pos_y")]),
        gaze_point_3d=np.column_stack([np.full(len(table), np.nan) if c is None else c
                                       for c in xyz]).reshape(len(table), 3),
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
    fixations = Fixations(
        path=table.path,
        id=table.ints("id"),
        start_timestamp=table.floats(["start_timestamp", "timestamp"]),
        duration_s=table.floats("duration") / 1000.0,
        start_frame_index=table.ints(["start_frame_index", "start_frame"]),
        end_frame_index=table.ints(["end_frame_index", "end_frame"]),
        norm_pos=np.column_stack([table.floats("norm_pos_x"), table.floats("norm_pos_y")]),
        dispersion_deg=table.floats("dispersion"),
        confidence=table.floats("confidence"),
        lines=table.lines)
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
    blinks = Blinks(
        path=table.path,
        id=table.ints("id"),
        start_timestamp=table.floats(["start_timestamp", "timestamp"]),
        duration_s=table.floats("duration"),
        end_timestamp=table.floats("end_timestamp"),
        start_frame_index=table.ints("start_frame_index"),
        index=table.ints(["index", "world_index"]),
        end_frame_index=table.ints("end_frame_index"),
        confidence=table.floats("confidence"),
        lines=table.lines)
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
    gaze = SurfaceGaze(
        path=table.path, name=name,
        world_timestamp=table.floats("world_timestamp"),
        world_index=table.ints(["world_index", "world_frame_idx"]),
        gaze_timestamp=table.floats("gaze_timestamp"),
        norm_pos=np.column_stack([table.floats("x_norm"), table.floats("y_norm")]),
        scaled=np.column_stack([table.floats("x_scaled"), table.floats("y_scaled")]),
        on_surface=table.bools(["on_surf", "on_srf"]),
        confidence=table.floats("confidence"),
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
    corners = np.stack([np.column_stack([table.floats(f"corner_{c}_x"), table.floats(f"corner_{c}_y")])
                        for c in range(4)], axis=1).reshape(len(table), 4, 2)
    return MarkerDetections(path=table.path, world_index=table.ints(["world_index", "world_frame_idx"]),
                            marker_uid=np.array(table.texts("marker_uid"), dtype=object),
                            corners=corners, lines=table.lines)


# ---------------------------------------------------------------------------------------------
# Recording files: world timestamps, info.player.json, world video
# ---------------------------------------------------------------------------------------------

def read_world_timestamps(path: Path | str) -> np.ndarray:
    """``world_timestamps.npy``: one Pupil time [s] per world frame, (F,) float."""
    path = Path(path)
    try:
        values = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as e:
        raise DataFileError(path, None, None, f"not a readable .npy array ({e})") from None
    if values.ndim != 1 or not np.issubdtype(values.dtype, np.number):
        raise DataFileError(path, None, None, f"expected a 1-D array of numbers, got shape "
                            f"{values.shape} of {values.dtype}")
    return values.astype(float)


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


def load_json(path: Path | str) -> dict:
    """A JSON object from a file; a syntax error names the file, line and column."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as e:
        raise DataFileError(path, None, None, f"cannot read the file ({e.strerror})") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as e:
        raise DataFileError(path, e.lineno, None, f"column {e.colno}: invalid JSON ({e.msg})") from None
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
