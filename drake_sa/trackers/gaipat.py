"""GAIPAT table recordings → gaze episodes in cm on the table plane (numpy only, no Drake).

GAIPAT records people assembling Lego Duplo figures on a 76 × 38 cm table while wearing Pupil
Core glasses. A dataset folder holds ``setup/`` (``blocks.csv``, ``participants.csv``) and
``participants/ID/FIGURE/table/`` recordings with ``gazepoints.csv``, ``pupil_info.csv``,
``events.csv`` and ``states.csv``. :func:`load_recording` turns one recording into a
:class:`drake_sa.trackers.episodes.Episode` with one event per grasp of a block from the stock.

Rules:

Clock
    Every file's ``timestamp`` is in ms on one clock; episode time is
    t = (timestamp − the ``start`` event's timestamp) / 1000 s.
Gaze (``gazepoints.csv``: timestamp, x, y)
    x, y are relative to the table: x_cm = 76·x, y_cm = 38·y (the blocks' axes). ``nan`` or an empty
    cell is no gaze on the table (mostly the instruction screen); x and y are both or neither.
    Timestamps must increase.
Confidence (``pupil_info.csv``: timestamp, confidence_right, confidence_left, each in [0, 1])
    The eyes combine as Pupil's binocular mapper does: both ≥ 0.6, their mean; else the larger
    finite one; neither finite, NaN (no evidence). A gaze sample takes the row with its timestamp,
    else the nearest within half the median gaze interval, else NaN.
Blocks (``states.csv``: timestamp and per block b = 0..23, b_x0..b_y3, b_level, b_holding)
    One row per event but ``end``, with that event's timestamp: the scene right after it. Corners
    are relative (scaled like the gaze) and must form a rectangle; level is a whole number ≥ 0
    (0: on the table); holding is 0 or 1 (in the hand). objects.csv gets a row per block at t = 0,
    an unknown-position row when it is grasped (it is in the hand), and a row with its new outline
    when it is released or otherwise moves. The position is the centre, the mean of the corners.
The stock
    A block is in the stock when it lies at level 0 with centre x < 19 cm or x > 57 cm: 23 of a
    figure's 24 blocks start on two 3 × 4 slot grids at x ∈ [0, 15.8] and [60.2, 76] cm, the 24th
    starts in the assembly area in the middle, and every release into the assembly lands at
    x ∈ [31.7, 49.1] cm.
Events (``events.csv``: timestamp, event, block_id)
    Kinds ``start`` (first), ``grasp``, ``release``, ``end`` (last); a grasp or release names a block
    0..23. One episode event per grasp of a block in the stock in the scene just before it (the
    previous event's states row); re-grasps of placed blocks are not events. Its candidates are
    the blocks in the stock and not held just before the grasp.
episode.json
    units "cm", source "GAIPAT", the licence (LGPL-2.1), the participant and the recording
    (``ID/FIGURE``).

Malformed input raises :class:`drake_sa.errors.DataFileError` naming the file, line and column.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from drake_sa.errors import DataFileError
from drake_sa.trackers.csv_table import CsvTable, read_csv_table
from drake_sa.trackers.episodes import Episode

_log = logging.getLogger(__name__)

TABLE_CM = (76.0, 38.0)          #: relative (1, 1) on the table is (76 cm, 38 cm)
NUM_BLOCKS = 24                  #: blocks 0..23
MIN_BINOCULAR_CONFIDENCE = 0.6   #: Pupil's binocular-pairing threshold
STOCK_LEFT_MAX_X_CM = 19.0       #: the stock areas: centre x below this ...
STOCK_RIGHT_MIN_X_CM = 57.0      #: ... or above this (at level 0)
EVENT_KINDS = ("start", "grasp", "release", "end")
LICENCE = "GAIPAT dataset, GNU LGPL 2.1"
#: setup/participants.csv's configurations: Pupil Core glasses, or remote trackers at the table
#: (whose files follow other conventions; this reader knows the glasses').
HEAD_MOUNTED = "head_mounted"
SETUPS = (HEAD_MOUNTED, "remote")


def combine_confidence(right: np.ndarray, left: np.ndarray,
                       threshold: float = MIN_BINOCULAR_CONFIDENCE) -> np.ndarray:
    """Both eyes ≥ threshold: their mean; else the larger finite one; NaN if neither (N,)."""
    right, left = np.asarray(right, dtype=float), np.asarray(left, dtype=float)
    both = (right >= threshold) & (left >= threshold)
    return np.where(both, 0.5 * (right + left), np.fmax(right, left))


def match_confidence(gaze_ms: np.ndarray, pupil_ms: np.ndarray,
                     confidence: np.ndarray) -> np.ndarray:
    """Per gaze sample, the confidence of the pupil row at its timestamp (nearest within half the
    median gaze interval), else NaN."""
    gaze_ms, pupil_ms = np.asarray(gaze_ms, dtype=float), np.asarray(pupil_ms, dtype=float)
    if pupil_ms.size == 0 or gaze_ms.size == 0:
        return np.full(gaze_ms.size, np.nan)
    tolerance = 0.5 * float(np.median(np.diff(gaze_ms))) if gaze_ms.size > 1 else 0.0
    right = np.clip(np.searchsorted(pupil_ms, gaze_ms), 0, pupil_ms.size - 1)
    left = np.maximum(right - 1, 0)
    k = np.where(np.abs(pupil_ms[left] - gaze_ms) <= np.abs(pupil_ms[right] - gaze_ms), left, right)
    return np.where(np.abs(pupil_ms[k] - gaze_ms) <= tolerance, confidence[k], np.nan)


def in_stock(centres_cm: np.ndarray, level: np.ndarray) -> np.ndarray:
    """The stock rule: at level 0 with centre x in one of the two stock areas (...,)."""
    x = centres_cm[..., 0]
    return (level == 0) & ((x < STOCK_LEFT_MAX_X_CM) | (x > STOCK_RIGHT_MIN_X_CM))


def _read(path: Path, columns: Sequence[str]) -> CsvTable:
    table = read_csv_table(path)
    for column in columns:
        table.require(column)
    return table


def _increasing(table: CsvTable, t: np.ndarray, strict: bool) -> None:
    bad = np.flatnonzero(np.diff(t) <= 0 if strict else np.diff(t) < 0)
    if bad.size:
        k = int(bad[0]) + 1
        raise DataFileError(table.path, int(table.lines[k]), "timestamp",
                            f"timestamps must {'increase' if strict else 'not decrease'} "
                            f"({t[k]:.0f} after {t[k - 1]:.0f})")


def _numbers(table: CsvTable, column: str, allow_nan: bool = False) -> np.ndarray:
    """A number column; ``nan`` or empty only with allow_nan; ±inf never."""
    values = table.floats(column, allow_empty=allow_nan)
    bad = np.flatnonzero(np.isinf(values) | (np.isnan(values) & (not allow_nan)))
    if bad.size:
        k = int(bad[0])
        raise DataFileError(table.path, int(table.lines[k]), column,
                            f"expected a finite number, got {table.cells[column][k]!r}")
    return values


def _whole(table: CsvTable, column: str, upper: int | None) -> np.ndarray:
    values = _numbers(table, column)
    bad = np.flatnonzero((values != np.round(values)) | (values < 0)
                         | ((values > upper) if upper is not None else False))
    if bad.size:
        k = int(bad[0])
        allowed = "0 or 1" if upper == 1 else "a whole number >= 0"
        raise DataFileError(table.path, int(table.lines[k]), column,
                            f"expected {allowed}, got {table.cells[column][k]!r}")
    return values.astype(np.int64)


def _read_gaze(folder: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(timestamps ms (N,), relative xy (N, 2), combined confidence (N,))."""
    gaze = _read(folder / "gazepoints.csv", ("timestamp", "x", "y"))
    gaze_ms = _numbers(gaze, "timestamp")
    _increasing(gaze, gaze_ms, strict=True)
    xy = np.column_stack([_numbers(gaze, "x", True), _numbers(gaze, "y", True)])
    half = np.flatnonzero(np.isnan(xy[:, 0]) != np.isnan(xy[:, 1]))
    if half.size:
        k = int(half[0])
        raise DataFileError(gaze.path, int(gaze.lines[k]), "x" if np.isnan(xy[k, 0]) else "y",
                            "x and y must both be numbers or both be nan")
    pupil = _read(folder / "pupil_info.csv", ("timestamp", "confidence_right", "confidence_left"))
    pupil_ms = _numbers(pupil, "timestamp")
    _increasing(pupil, pupil_ms, strict=True)
    eyes = []
    for column in ("confidence_right", "confidence_left"):
        c = _numbers(pupil, column, True)
        bad = np.flatnonzero((c < 0) | (c > 1))
        if bad.size:
            raise DataFileError(pupil.path, int(pupil.lines[bad[0]]), column,
                                f"confidence must be in [0, 1], got {c[bad[0]]:g}")
        eyes.append(c)
    return gaze_ms, xy, match_confidence(gaze_ms, pupil_ms, combine_confidence(*eyes))


def _read_events(folder: Path) -> tuple[CsvTable, np.ndarray, list[str], np.ndarray]:
    """(table, timestamps ms (E,), kinds, block ids (E,) with −1 for start/end)."""
    events = _read(folder / "events.csv", ("timestamp", "event", "block_id"))
    event_ms = _numbers(events, "timestamp")
    _increasing(events, event_ms, strict=False)
    kinds = events.texts("event")
    blocks = _numbers(events, "block_id", True)
    ids = np.full(len(kinds), -1, dtype=np.int64)
    for k, kind in enumerate(kinds):
        line = int(events.lines[k])
        if kind not in EVENT_KINDS:
            raise DataFileError(events.path, line, "event",
                                f"expected one of {', '.join(EVENT_KINDS)}, got {kind!r}")
        if kind in ("grasp", "release"):
            b = blocks[k]
            if not (np.isfinite(b) and b == round(b) and 0 <= b < NUM_BLOCKS):
                raise DataFileError(events.path, line, "block_id", f"a {kind} needs a block id "
                                    f"0..{NUM_BLOCKS - 1}, got {events.cells['block_id'][k]!r}")
            ids[k] = int(b)
    if not kinds or kinds[0] != "start":
        raise DataFileError(events.path, int(events.lines[0]) if kinds else 1, "event",
                            "the first event must be 'start'")
    if kinds[-1] != "end":
        raise DataFileError(events.path, int(events.lines[-1]), "event",
                            "the last event must be 'end'")
    return events, event_ms, kinds, ids


def _read_states(folder: Path, events: CsvTable, event_ms: np.ndarray,
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(corners cm (S, 24, 4, 2), level (S, 24), holding (S, 24)), S = events − 1."""
    states = _read(folder / "states.csv", ("timestamp",))
    state_ms = _numbers(states, "timestamp")
    if len(states) != event_ms.size - 1:
        raise DataFileError(states.path, None, None, f"expected one row per event but 'end' "
                            f"({event_ms.size - 1}), got {len(states)}")
    mismatch = np.flatnonzero(state_ms != event_ms[:-1])
    if mismatch.size:
        k = int(mismatch[0])
        raise DataFileError(states.path, int(states.lines[k]), "timestamp",
                            f"expected the timestamp of {events.path.name} line "
                            f"{int(events.lines[k])} ({event_ms[k]:.0f}), got {state_ms[k]:.0f}")
    size = np.asarray(TABLE_CM)
    corners = np.empty((len(states), NUM_BLOCKS, 4, 2))
    level = np.empty((len(states), NUM_BLOCKS), dtype=np.int64)
    holding = np.empty((len(states), NUM_BLOCKS), dtype=bool)
    for b in range(NUM_BLOCKS):
        for i in range(4):
            corners[:, b, i, 0] = _numbers(states, f"{b}_x{i}") * size[0]
            corners[:, b, i, 1] = _numbers(states, f"{b}_y{i}") * size[1]
        level[:, b] = _whole(states, f"{b}_level", None)
        holding[:, b] = _whole(states, f"{b}_holding", 1).astype(bool)
    bad = np.argwhere(~is_rectangle(corners))
    if bad.size:
        k, b = (int(v) for v in bad[0])
        raise DataFileError(states.path, int(states.lines[k]), f"{b}_x0",
                            f"block {b}'s corners are not a rectangle "
                            f"({np.round(corners[k, b], 2).tolist()} cm)")
    return corners, level, holding


def is_rectangle(corners: np.ndarray, tol: float = 0.05) -> np.ndarray:
    """Whether 4 corners (..., 4, 2) in order form a rectangle: opposite edges equal within tol
    (same unit) and a right angle (cosine ≤ 1e-3) at corner 1 (...,)."""
    e = np.roll(corners, -1, axis=-2) - corners                # edges 0→1, 1→2, 2→3, 3→0
    opposite = (np.linalg.norm(e[..., 0, :] + e[..., 2, :], axis=-1)
                + np.linalg.norm(e[..., 1, :] + e[..., 3, :], axis=-1))
    lengths = np.linalg.norm(e[..., 0, :], axis=-1) * np.linalg.norm(e[..., 1, :], axis=-1)
    cosine = np.abs(np.sum(e[..., 0, :] * e[..., 1, :], axis=-1)) / np.maximum(lengths, 1e-12)
    return (opposite <= tol) & (cosine <= 1e-3)


def block_names(blocks_csv: Path | str | None = None) -> tuple[str, ...]:
    """Object names ``07-red-cube`` from setup/blocks.csv (id, shape, color), else ``block07``."""
    names = [f"block{b:02d}" for b in range(NUM_BLOCKS)]
    if blocks_csv is None or not Path(blocks_csv).exists():
        return tuple(names)
    table = _read(Path(blocks_csv), ("id", "shape", "color"))
    ids = _whole(table, "id", NUM_BLOCKS - 1)
    for b, shape, color in zip(ids, table.texts("shape"), table.texts("color")):
        names[int(b)] = f"{int(b):02d}-{color}-{shape}"
    return tuple(names)


def load_recording(folder: Path | str, names: Sequence[str] | None = None,
                   participant: str | None = None, recording: str | None = None) -> Episode:
    """One ``participants/ID/FIGURE/table`` folder → an episode (the module's rules)."""
    folder = Path(folder)
    if not folder.is_dir():
        raise DataFileError(folder, None, None, "not a GAIPAT recording (no such directory)")
    participant = participant if participant is not None else folder.parent.parent.name
    recording = recording if recording is not None else f"{participant}/{folder.parent.name}"
    names = tuple(names) if names is not None else block_names()
    gaze_ms, gaze_rel, confidence = _read_gaze(folder)
    events, event_ms, kinds, block_ids = _read_events(folder)
    corners, level, holding = _read_states(folder, events, event_ms)
    t0 = float(event_ms[0])
    centres = corners.mean(axis=-2)
    stock = in_stock(centres, level)                            # (S, 24)

    rows_t, rows_b, rows_c = [np.zeros(NUM_BLOCKS)], [np.arange(NUM_BLOCKS)], [corners[0]]
    for k in range(1, corners.shape[0]):
        grasped = holding[k] & ~holding[k - 1]
        moved = ~np.all(np.isclose(corners[k], corners[k - 1], atol=1e-6), axis=(-2, -1))
        placed = ~holding[k] & (holding[k - 1] | moved)
        changed = np.flatnonzero(grasped | placed)
        if changed.size:
            c = corners[k, changed].copy()
            c[grasped[changed]] = np.nan
            rows_t.append(np.full(changed.size, (event_ms[k] - t0) / 1000.0))
            rows_b.append(changed)
            rows_c.append(c)
    object_t, object_index = np.concatenate(rows_t), np.concatenate(rows_b).astype(np.int64)
    object_corners = np.concatenate(rows_c)

    ev_t, ev_obj, ev_cands = [], [], []
    for k in range(1, len(kinds) - 1):
        b = int(block_ids[k])
        if kinds[k] != "grasp" or not stock[k - 1, b]:
            continue                                            # not a grasp from the stock
        if holding[k - 1, b]:
            raise DataFileError(folder / "states.csv", int(events.lines[k]), f"{b}_holding",
                                f"block {b} is grasped at {event_ms[k]:.0f} while already held")
        ev_t.append((event_ms[k] - t0) / 1000.0)
        ev_obj.append(b)
        ev_cands.append(tuple(int(c) for c in np.flatnonzero(stock[k - 1] & ~holding[k - 1])))
    size = np.asarray(TABLE_CM)
    episode = Episode(
        gaze_t=(gaze_ms - t0) / 1000.0, gaze_xy=gaze_rel * size, gaze_confidence=confidence,
        objects=names, object_t=object_t, object_index=object_index,
        object_xy=object_corners.mean(axis=1), event_t=np.asarray(ev_t, dtype=float),
        event_object=np.asarray(ev_obj, dtype=np.int64), event_candidates=tuple(ev_cands),
        units="cm", name=recording.replace("/", "_"), object_corners=object_corners,
        metadata={"source": "GAIPAT", "licence": LICENCE, "participant": participant,
                  "recording": recording,
                  "description": "gaze and Lego block positions on the 76 x 38 cm table plane; "
                                 "one event per grasp of a block from the stock"})
    _log.debug("%s: %d gaze samples, %d grasps from the stock", folder, gaze_ms.size, len(ev_t))
    return episode


def recording_folders(root: Path | str, participants: Sequence[str] | None = None) -> list[Path]:
    """ROOT/participants/*/*/table folders, sorted; only the given participant ids if any."""
    root = Path(root)
    if not root.is_dir():
        raise DataFileError(root, None, None, "no such folder" if not root.exists()
                            else "is a file, not the dataset's folder")
    if not (root / "participants").is_dir():
        raise DataFileError(root, None, None, "has no participants/ folder: not a GAIPAT "
                            "dataset (the folder holding setup/ and participants/)")
    folders = sorted((root / "participants").glob("*/*/table"))
    if participants is not None:
        wanted = set(participants)
        unknown = wanted - {f.parent.parent.name for f in folders}
        if unknown:
            raise DataFileError(root / "participants", None, None,
                                f"no recordings of participant(s) {', '.join(sorted(unknown))}")
        folders = [f for f in folders if f.parent.parent.name in wanted]
    if not folders:
        raise DataFileError(root / "participants", None, None, "no */*/table recordings")
    return folders


def participant_setups(root: Path | str) -> dict[str, str]:
    """participant id → eye-tracker configuration (``head_mounted`` or ``remote``), from the
    dataset's ``setup/participants.csv``."""
    path = Path(root) / "setup" / "participants.csv"
    if not path.is_file():
        raise DataFileError(path, None, None, "missing: the dataset's setup/ names each "
                            "participant's eye-tracker configuration")
    table = read_csv_table(path)
    ids, setups = table.texts("id"), table.texts("setup")
    for k, setup in enumerate(setups):
        if setup not in SETUPS:
            raise DataFileError(path, int(table.lines[k]), "setup",
                                f"must be one of {', '.join(SETUPS)}, got {setup!r}")
    return dict(zip(ids, setups))


def load_dataset(root: Path | str, participants: Sequence[str] | None = None,
                 setup: str | None = None) -> list[Episode]:
    """Every recording of a GAIPAT folder (or of the given participants), as episodes; with
    ``setup``, only the participants of that eye-tracker configuration (``SETUPS``)."""
    root = Path(root)
    names = block_names(root / "setup" / "blocks.csv")
    folders = recording_folders(root, participants)
    if setup is not None:
        if setup not in SETUPS:
            raise ValueError(f"setup must be one of {', '.join(SETUPS)}, got {setup!r}")
        setups = participant_setups(root)
        folders = [f for f in folders if setups.get(f.parent.parent.name) == setup]
    return [load_recording(f, names) for f in folders]
