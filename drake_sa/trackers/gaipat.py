"""GAIPAT table recordings → gaze episodes in cm on the table plane (numpy only, no Drake).

GAIPAT records people assembling Lego Duplo figures on a 76 × 38 cm table, their gaze tracked by
Pupil Core glasses (configuration ``head_mounted``) or by remote eye trackers at the table
(``remote``); ``setup/participants.csv`` says which for each participant. A dataset folder holds
``setup/`` (``blocks.csv``, ``participants.csv``) and ``participants/ID/FIGURE/table/``
recordings with ``gazepoints.csv``, ``pupil_info.csv``, ``events.csv`` and ``states.csv``.
:func:`load_recording` turns one recording into a :class:`drake_sa.trackers.episodes.Episode`
with one event per grasp of a block from the stock.

Rules:

Clock
    Every file's ``timestamp`` is in ms on one clock; episode time is
    t = (timestamp − the ``start`` event's timestamp) / 1000 s.
Gaze (``gazepoints.csv``: timestamp, x, y)
    x, y are relative to the table: x_cm = 76·x, y_cm = 38·y (the blocks' axes). ``nan`` or an
    empty cell is no gaze on the table (mostly the instruction screen); x and y are both or
    neither. Timestamps increase (after the repairs below).
Confidence (``pupil_info.csv``: timestamp, confidence_right, confidence_left)
    On the tracker's scale: Pupil's [0, 1] (head-mounted), the remote trackers' [0, 3], divided
    by 3 (CONFIDENCE_TOP says why). The eyes combine as Pupil's binocular mapper does: both
    ≥ 0.6, their mean; else the larger finite one; neither finite, NaN (no evidence). A gaze
    sample takes the row with its timestamp, else the nearest within half the median gaze
    interval, else NaN.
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
    Kinds ``start`` (first), ``grasp``, ``release``, ``end`` (last), one start and one end; a
    grasp or release names a block 0..23. One episode event per grasp of a block in the stock in
    the scene just before it (the previous event's states row); re-grasps of placed blocks are
    not events. Its candidates are the blocks in the stock and not held just before the grasp.
Repairs (REPAIR_KINDS; each recorded in the episode's ``repairs``, file, rows and first line)
    Where the intent is clear: gaze and pupil rows sorted by time (a sample carries its own
    time); exact copies of a row dropped (any file); a sample without data beside one with it at
    the same timestamp dropped; events out of time order put in the one order, the file's or the
    time's, that states.csv's holding columns agree with (a grasp makes its block held, a release
    makes it not, nothing else changes hands): sorted with their states rows, or kept in the
    file's order with the fewest stamps moved (:func:`retime`; a grasp so moved is not scored,
    the gaze before it being unknown); an outline a rectangle but for one corner, completed
    (:func:`complete_rectangle`). Anything else, e.g. two different samples with gaze at one
    timestamp, events that neither order explains, a states row missing, is an error naming the
    file, line and column: ``drake-sa import`` skips that recording. With ``strict``, every
    defect, repairable or not, is that error.
episode.json
    units "cm", source "GAIPAT", the licence (LGPL-2.1), the participant and the recording
    (``ID/FIGURE``), the configuration and its tracker, the repairs.

Malformed input raises :class:`drake_sa.errors.DataFileError` naming the file, line and column;
data that breaks the dataset's own conventions (no ``setup/participants.csv``, a participant it
does not list, timestamps in seconds) a :class:`drake_sa.errors.DatasetError`, which no repair
or skip hides.
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from drake_sa.errors import DataFileError, DatasetError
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
#: (FOVIO and Tobii, whose files follow other conventions).
HEAD_MOUNTED = "head_mounted"
REMOTE = "remote"
SETUPS = (HEAD_MOUNTED, REMOTE)
TRACKERS = {HEAD_MOUNTED: "Pupil Labs Core glasses (head-mounted)",
            REMOTE: "remote eye trackers at the table (FOVIO, Tobii)"}
#: The top of each configuration's pupil_info.csv confidence scale. Pupil's is 0-1; the remote
#: trackers' is 0-3 (the dataset's README: "not on Pupil's 0-1 scale"; their files hold only 0,
#: no eye found, and 3, eye found). Dividing by the top keeps both ends' meaning (0 none, the
#: top full) and the order, and needs no guess about the middle, which these files never use.
CONFIDENCE_TOP = {HEAD_MOUNTED: 1.0, REMOTE: 3.0}
#: Sample files (gaze, pupil) whose median interval is below this many "ms" are in seconds: no
#: tracker here samples faster than 1 kHz (Pupil Core 120-200 Hz, the remote ones about 60 Hz).
MIN_SAMPLE_INTERVAL_MS = 1.0
#: events.csv spanning less than this many "ms" from first to last is in seconds: assembling a
#: figure of 4 to 12 blocks takes minutes, not under a second.
MIN_RECORDING_MS = 1000.0
#: A Duplo block's sides (cube 3.2 x 3.2, brick 3.2 x 6.3 cm; the dataset's README), and how far
#: an outline's may be from them for one bad corner to be repaired from the other three.
DUPLO_SIDES_CM = (3.2, 6.3)
SIDE_TOLERANCE_CM = 0.3
#: What each kind of repair is (a recording's repairs are in its episode.json, the import's
#: summary counts them).
REPAIR_KINDS = {
    "confidence_rescaled": "a remote tracker's 0-3 confidence divided by 3",
    "duplicate_rows_dropped": "an exact copy of an earlier row (every cell equal) dropped",
    "empty_duplicates_dropped": "a sample without gaze (or without an eye) that shares its "
                                "timestamp with another, dropped (the one with gaze is kept, "
                                "if there is one)",
    "rows_sorted": "gaze or pupil rows out of time order, sorted by timestamp",
    "events_sorted": "events (with their states.csv rows) out of time order, sorted: the time "
                     "order agrees with states.csv's holding columns, the file's does not",
    "events_retimed": "events stamped out of order while the file's order agrees with "
                      "states.csv's holding columns (the time order does not): the order kept, "
                      "the stamps moved to the nearest the order allows; a grasp so moved is "
                      "not scored",
    "outline_completed": "a block outline that is a rectangle of a block's sides but for one "
                         "corner: that corner set from the other three",
}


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


@dataclasses.dataclass(frozen=True)
class Repair:
    """One repair of one file of a recording: its kind (REPAIR_KINDS), the file's name, how many
    rows it touched and the first one's line."""

    kind: str
    file: str
    rows: int
    line: int

    def record(self) -> dict[str, str | int]:
        """As episode.json's ``repairs`` keep it."""
        return dataclasses.asdict(self)


@dataclasses.dataclass
class RepairLog:
    """Collects a recording's repairs; with ``strict``, a defect is an error instead (the one
    the reader would raise without repairs)."""

    strict: bool = False
    repairs: list[Repair] = dataclasses.field(default_factory=list)

    def defect(self, kind: str, table: CsvTable, lines: np.ndarray, line: int,
               column: str | None, message: str) -> None:
        """A repairable defect of the rows on ``lines``, named by ``line`` (the first place it
        shows): recorded, or with strict raised."""
        if self.strict:
            raise DataFileError(table.path, int(line), column, message)
        self.repairs.append(Repair(kind, table.path.name, int(np.size(lines)), int(line)))

    def convention(self, kind: str, table: CsvTable, lines: np.ndarray) -> None:
        """A tracker's own convention converted (no defect, so also under strict)."""
        self.repairs.append(Repair(kind, table.path.name, int(np.size(lines)),
                                   int(np.min(lines))))


def _read(path: Path, columns: Sequence[str]) -> CsvTable:
    table = read_csv_table(path)
    for column in columns:
        table.require(column)
    return table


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


def _row_texts(table: CsvTable, rows: Sequence[int]) -> list[tuple[str, ...]]:
    """The rows' cells (stripped), for telling an exact copy of a row from another row."""
    return [tuple(table.cells[c][k].strip() for c in table.header) for k in rows]


def _sample_order(table: CsvTable, t: np.ndarray, has_data: np.ndarray,
                  log: RepairLog) -> np.ndarray:
    """The rows of a sample file (gaze or pupil) to keep, in time order (indices).

    A sample carries its own timestamp, so rows out of order are sorted (nothing else depends on
    their place in the file). Of rows sharing a timestamp, exact copies are dropped, and so is a
    sample without data (no gaze, no eye) beside one with it (it adds nothing at that instant);
    two different samples with data at one instant cannot both be true, and which one is meant
    is unclear: an error naming the second.
    """
    order = np.argsort(t, kind="stable")
    back = np.flatnonzero(np.diff(t) < 0)
    if back.size:
        k = int(back[0]) + 1
        log.defect("rows_sorted", table, np.flatnonzero(order != np.arange(t.size)),
                   table.lines[k], "timestamp",
                   f"timestamps must increase ({t[k]:.0f} after {t[k - 1]:.0f})")
    ts = t[order]
    keep = np.ones(t.size, dtype=bool)
    copies, empties = [], []
    _, first, counts = np.unique(ts, return_index=True, return_counts=True)
    for i in np.flatnonzero(counts > 1):
        group = sorted(order[first[i]:first[i] + counts[i]].tolist())    # in the file's order
        distinct: dict[tuple[str, ...], int] = {}
        for row, text in zip(group, _row_texts(table, group)):
            if text in distinct:
                copies.append(row)
            else:
                distinct[text] = row
        with_data = [r for r in distinct.values() if has_data[r]]
        if len(with_data) > 1:
            a, b = (int(table.lines[r]) for r in with_data[:2])
            raise DataFileError(table.path, b, "timestamp",
                                f"two different samples at timestamp {t[with_data[0]]:.0f} "
                                f"(lines {a} and {b}): which is meant is unclear")
        kept = with_data[0] if with_data else next(iter(distinct.values()))
        empties += [r for r in distinct.values() if r != kept]
    for kind, rows, what in (("duplicate_rows_dropped", copies, "an exact copy of an earlier row"),
                             ("empty_duplicates_dropped", empties,
                              "a sample without data beside one with it")):
        if rows:
            rows = sorted(rows)
            line = int(table.lines[rows[0]])
            log.defect(kind, table, rows, line, "timestamp",
                       f"timestamps must increase ({t[rows[0]]:.0f} after {t[rows[0]]:.0f}; "
                       f"line {line} is {what})")
            keep[rows] = False
    order = order[keep[order]]
    if order.size > 1:
        interval = float(np.median(np.diff(t[order])))
        if interval < MIN_SAMPLE_INTERVAL_MS:
            raise DatasetError(table.path, None, "timestamp",
                               f"timestamps in seconds? consecutive samples are a median "
                               f"{interval:g} apart, but GAIPAT's timestamps are in ms")
    return order


def _read_gaze(folder: Path, setup: str, log: RepairLog,
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(timestamps ms (N,), relative xy (N, 2), combined confidence (N,))."""
    gaze = _read(folder / "gazepoints.csv", ("timestamp", "x", "y"))
    gaze_ms = _numbers(gaze, "timestamp")
    xy = np.column_stack([_numbers(gaze, "x", True), _numbers(gaze, "y", True)]).reshape(-1, 2)
    half = np.flatnonzero(np.isnan(xy[:, 0]) != np.isnan(xy[:, 1]))
    if half.size:
        k = int(half[0])
        raise DataFileError(gaze.path, int(gaze.lines[k]), "x" if np.isnan(xy[k, 0]) else "y",
                            "x and y must both be numbers or both be nan")
    keep = _sample_order(gaze, gaze_ms, np.isfinite(xy[:, 0]), log)
    gaze_ms, xy = gaze_ms[keep], xy[keep]
    pupil = _read(folder / "pupil_info.csv", ("timestamp", "confidence_right", "confidence_left"))
    pupil_ms = _numbers(pupil, "timestamp")
    top = CONFIDENCE_TOP[setup]
    eyes = []
    for column in ("confidence_right", "confidence_left"):
        c = _numbers(pupil, column, True)
        bad = np.flatnonzero((c < 0) | (c > top))
        if bad.size:
            scale = "" if setup == HEAD_MOUNTED else f" (the {setup} trackers' scale)"
            raise DataFileError(pupil.path, int(pupil.lines[bad[0]]), column,
                                f"confidence must be in [0, {top:g}]{scale}, got {c[bad[0]]:g}")
        eyes.append(c / top)
    if top != 1.0 and len(pupil):
        log.convention("confidence_rescaled", pupil, pupil.lines)
    # an eye found (confidence > 0) is the data of a pupil row
    keep = _sample_order(pupil, pupil_ms, (eyes[0] > 0) | (eyes[1] > 0), log)
    confidence = combine_confidence(eyes[0][keep], eyes[1][keep])
    return gaze_ms, xy, match_confidence(gaze_ms, pupil_ms[keep], confidence)


def _drop_copies(table: CsvTable, log: RepairLog) -> np.ndarray:
    """Row indices of a table without exact copies of an earlier row (each dropped, counted)."""
    seen, copies = set(), []
    for k, text in enumerate(_row_texts(table, range(len(table)))):
        (copies.append(k) if text in seen else seen.add(text))
    if copies:
        log.defect("duplicate_rows_dropped", table, copies, table.lines[copies[0]], None,
                   "an exact copy of an earlier row")
    return np.setdiff1d(np.arange(len(table)), copies)


@dataclasses.dataclass(frozen=True)
class _Events:
    """events.csv's rows kept (E,), in the order they happened: timestamps ms, kinds, block ids
    (−1 for start and end), file lines; and which grasps keep their time (a moved stamp: not)."""

    ms: np.ndarray
    kinds: list[str]
    ids: np.ndarray
    lines: np.ndarray
    timed: np.ndarray


def _read_events(folder: Path, log: RepairLog) -> tuple[CsvTable, _Events]:
    events = _read(folder / "events.csv", ("timestamp", "event", "block_id"))
    rows = _drop_copies(events, log)
    event_ms = _numbers(events, "timestamp")[rows]
    kinds = [events.texts("event")[k] for k in rows]
    blocks = _numbers(events, "block_id", True)[rows]
    lines = events.lines[rows]
    ids = np.full(len(kinds), -1, dtype=np.int64)
    for k, kind in enumerate(kinds):
        line = int(lines[k])
        if kind not in EVENT_KINDS:
            raise DataFileError(events.path, line, "event",
                                f"expected one of {', '.join(EVENT_KINDS)}, got {kind!r}")
        if kind in ("grasp", "release"):
            b = blocks[k]
            if not (np.isfinite(b) and b == round(b) and 0 <= b < NUM_BLOCKS):
                cell = events.cells["block_id"][rows[k]]
                raise DataFileError(events.path, line, "block_id", f"a {kind} needs a block id "
                                    f"0..{NUM_BLOCKS - 1}, got {cell!r}")
            ids[k] = int(b)
    for kind, where in (("start", "first"), ("end", "last")):
        at = [k for k, name in enumerate(kinds) if name == kind]
        if not at:
            raise DataFileError(events.path, int(lines[0 if where == "first" else -1])
                                if kinds else 1, "event", f"the {where} event must be {kind!r}")
        if len(at) > 1:
            raise DataFileError(events.path, int(lines[at[1]]), "event",
                                f"a second {kind!r} event (the first on line {int(lines[at[0]])})")
    if len(event_ms) > 1 and np.ptp(event_ms) < MIN_RECORDING_MS:
        raise DatasetError(events.path, None, "timestamp",
                           f"timestamps in seconds? the events span {np.ptp(event_ms):g} from "
                           f"first to last, but GAIPAT's timestamps are in ms")
    return events, _Events(event_ms, kinds, ids, lines, np.ones(len(kinds), dtype=bool))


def _read_states(folder: Path, events: CsvTable, ev: _Events, log: RepairLog,
                 ) -> tuple[CsvTable, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(table, rows kept (S,), corners cm (S, 24, 4, 2), level (S, 24), holding (S, 24)); row j
    is the scene after the j-th event that is not ``end``, in the file's order."""
    states = _read(folder / "states.csv", ("timestamp",))
    rows = _drop_copies(states, log)
    state_ms = _numbers(states, "timestamp")[rows]
    scenes = np.flatnonzero(np.array(ev.kinds) != "end")
    if rows.size != scenes.size:
        raise DataFileError(states.path, None, None, f"expected one row per event but 'end' "
                            f"({scenes.size}), got {rows.size}")
    mismatch = np.flatnonzero(state_ms != ev.ms[scenes])
    if mismatch.size:
        k = int(mismatch[0])
        raise DataFileError(states.path, int(states.lines[rows[k]]), "timestamp",
                            f"expected the timestamp of {events.path.name} line "
                            f"{int(ev.lines[scenes[k]])} ({ev.ms[scenes[k]]:.0f}), got "
                            f"{state_ms[k]:.0f}")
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
    corners, level, holding = corners[rows], level[rows], holding[rows]
    bad = np.argwhere(~is_rectangle(corners))
    fixed = []
    for k, b in bad.tolist():
        message = (f"block {b}'s corners are not a rectangle "
                   f"({np.round(corners[k, b], 2).tolist()} cm)")
        outline = complete_rectangle(corners[k, b])
        if outline is None:
            raise DataFileError(states.path, int(states.lines[rows[k]]), f"{b}_x0", message)
        log.defect("outline_completed", states, [k], states.lines[rows[k]], f"{b}_x0", message)
        fixed.append((k, b, outline))
    for k, b, outline in fixed:
        corners[k, b] = outline
    return states, rows, corners, level, holding


def complete_rectangle(corners: np.ndarray, sides: Sequence[float] = DUPLO_SIDES_CM,
                       tol: float = SIDE_TOLERANCE_CM) -> np.ndarray | None:
    """An outline (4, 2) in cm that is a rectangle but for one corner, repaired: the corner whose
    two edges meet at a right angle, each a block's side (``sides`` within ``tol``), fixes the
    one opposite it (the parallelogram's fourth corner). Only when exactly one corner does that,
    else None (which corner is wrong would be a guess)."""
    corners = np.asarray(corners, dtype=float)
    found = []
    for i in range(4):
        a, o, c = corners[(i - 1) % 4], corners[i], corners[(i + 1) % 4]
        u, v = a - o, c - o
        lengths = np.array([np.linalg.norm(u), np.linalg.norm(v)])
        cosine = abs(float(u @ v)) / max(float(lengths.prod()), 1e-12)
        if cosine > 1e-3 or not np.all(np.min(np.abs(lengths[:, None] - np.asarray(sides)),
                                              axis=1) <= tol):
            continue
        out = corners.copy()
        out[(i + 2) % 4] = a + c - o
        if is_rectangle(out):
            found.append(out)
    return found[0] if len(found) == 1 else None


def agrees_with_holding(kinds: Sequence[str], ids: np.ndarray, holding: np.ndarray) -> bool:
    """Whether events in this order (``start`` first, ``end`` last) match the scenes after them,
    ``holding`` (E − 1, 24), each event's but ``end``'s: a grasp makes its block held and a
    release makes it not, and nothing else changes hands."""
    kinds = list(kinds)
    if not kinds or kinds[0] != "start" or kinds[-1] != "end" or "end" in kinds[:-1]:
        return False
    for k in range(1, len(kinds) - 1):
        changed = np.flatnonzero(holding[k] != holding[k - 1])
        if changed.tolist() != [ids[k]] or holding[k, ids[k]] != (kinds[k] == "grasp"):
            return False
    return True


def retime(ms: np.ndarray) -> np.ndarray:
    """Stamps (E,) made non-decreasing by moving the fewest: each one lifted to the latest before
    it (a stale stamp, the remote tracker's repeated ones), or each lowered to the earliest after
    it (a stamp written late, a ``start`` after the first grasps), whichever moves fewer (lifted
    on a tie)."""
    lifted = np.maximum.accumulate(ms)
    lowered = np.minimum.accumulate(ms[::-1])[::-1]
    return lowered if np.sum(lowered != ms) < np.sum(lifted != ms) else lifted


def _order_events(events: CsvTable, ev: _Events, scenes: tuple[np.ndarray, ...],
                  log: RepairLog) -> tuple[_Events, tuple[np.ndarray, ...]]:
    """The events in the order they happened, with their scenes (corners, level, holding; each
    (E − 1, ...)) in the same order: the file's when its stamps do not decrease; else the one of
    file and time order that agrees with states.csv's holding (REPAIR_KINDS' events_sorted,
    events_retimed); neither or both: unclear, an error."""
    back = np.flatnonzero(np.diff(ev.ms) < 0)
    if not back.size:
        for k, kind, where in ((0, "start", "first"), (-1, "end", "last")):
            if ev.kinds[k] != kind:
                raise DataFileError(events.path, int(ev.lines[k]), "event",
                                    f"the {where} event must be {kind!r}")
        return ev, scenes
    k = int(back[0]) + 1
    message = f"timestamps must not decrease ({ev.ms[k]:.0f} after {ev.ms[k - 1]:.0f})"
    holding = scenes[2]
    in_file = agrees_with_holding(ev.kinds, ev.ids, holding)   # its scenes are in file order
    by_time = np.argsort(ev.ms, kind="stable")
    scene_of = np.cumsum(np.array(ev.kinds) != "end") - 1      # event → its scene row
    time_scenes = scene_of[by_time[:-1]]
    in_time = ev.kinds[by_time[-1]] == "end" and agrees_with_holding(
        [ev.kinds[i] for i in by_time], ev.ids[by_time], holding[time_scenes])
    if in_time and not in_file:
        log.defect("events_sorted", events, np.flatnonzero(by_time != np.arange(by_time.size)),
                   ev.lines[k], "timestamp", message)
        moved = _Events(ev.ms[by_time], [ev.kinds[i] for i in by_time], ev.ids[by_time],
                        ev.lines[by_time], ev.timed[by_time])
        return moved, tuple(s[time_scenes] for s in scenes)
    if in_file and not in_time:
        ms = retime(ev.ms)
        changed = ms != ev.ms
        log.defect("events_retimed", events, np.flatnonzero(changed),
                   ev.lines[np.flatnonzero(changed)[0]], "timestamp", message)
        return dataclasses.replace(ev, ms=ms, timed=ev.timed & ~changed), scenes
    why = ("both the file's order and the time order agree with states.csv's holding columns"
           if in_file else "neither the file's order nor the time order agrees with "
           "states.csv's holding columns")
    raise DataFileError(events.path, int(ev.lines[k]), "timestamp", f"{message}, and {why}: "
                        "which order is meant is unclear")


def _check_hands(events: CsvTable, ev: _Events) -> None:
    """A release must be of a block a grasp before it took and no release since let go: else
    the events are not a record of hands (a grasp lost, or a block id mistyped)."""
    grasped_on: dict[int, int] = {}
    for kind, block, line in zip(ev.kinds, ev.ids.tolist(), ev.lines.tolist()):
        if kind == "grasp":
            grasped_on[block] = int(line)
        elif kind == "release" and grasped_on.pop(block, None) is None:
            raise DataFileError(events.path, int(line), "block_id",
                                f"a release of block {block}, which no grasp before it took")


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
                   participant: str | None = None, recording: str | None = None,
                   setup: str = HEAD_MOUNTED, strict: bool = False) -> Episode:
    """One ``participants/ID/FIGURE/table`` folder → an episode (the module's rules), read with
    the conventions of its eye-tracker configuration ``setup`` (SETUPS; setup/participants.csv
    says which, :func:`participant_setups`). Defects whose intent is clear are repaired (the
    episode's ``repairs``); with ``strict`` the first is an error instead."""
    folder = Path(folder)
    if setup not in SETUPS:
        raise ValueError(f"setup must be one of {', '.join(SETUPS)}, got {setup!r}")
    if not folder.is_dir():
        raise DataFileError(folder, None, None, "not a GAIPAT recording (no such directory)")
    participant = participant if participant is not None else folder.parent.parent.name
    recording = recording if recording is not None else f"{participant}/{folder.parent.name}"
    names = tuple(names) if names is not None else block_names()
    log = RepairLog(strict)
    gaze_ms, gaze_rel, confidence = _read_gaze(folder, setup, log)
    events, ev = _read_events(folder, log)
    corners, level, holding = _read_states(folder, events, ev, log)[2:]
    ev, (corners, level, holding) = _order_events(events, ev, (corners, level, holding), log)
    _check_hands(events, ev)
    event_ms, kinds, block_ids = ev.ms, ev.kinds, ev.ids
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
            raise DataFileError(folder / "states.csv", int(ev.lines[k]), f"{b}_holding",
                                f"block {b} is grasped at {event_ms[k]:.0f} while already held")
        if not ev.timed[k]:
            continue              # its stamp was moved: the gaze before it is not known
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
        repairs=tuple(r.record() for r in log.repairs),
        metadata={"source": "GAIPAT", "licence": LICENCE, "participant": participant,
                  "recording": recording, "configuration": setup, "tracker": TRACKERS[setup],
                  "description": "gaze and Lego block positions on the 76 x 38 cm table plane; "
                                 "one event per grasp of a block from the stock"})
    _log.debug("%s: %d gaze samples, %d grasps from the stock, %d repairs", folder,
               gaze_ms.size, len(ev_t), len(log.repairs))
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
    dataset's ``setup/participants.csv``; without it, a :class:`DatasetError` (each
    configuration's files follow their own conventions, so none can be guessed)."""
    path = Path(root) / "setup" / "participants.csv"
    if not path.is_file():
        raise DatasetError(path, None, None, "missing: the dataset's setup/ names each "
                           "participant's eye-tracker configuration")
    table = read_csv_table(path)
    ids, setups = table.texts("id"), table.texts("setup")
    for k, setup in enumerate(setups):
        if setup not in SETUPS:
            raise DataFileError(path, int(table.lines[k]), "setup",
                                f"must be one of {', '.join(SETUPS)}, got {setup!r}")
    return dict(zip(ids, setups))


def recording_setups(root: Path | str, folders: Sequence[Path]) -> list[str]:
    """Each recording folder's configuration; a participant that setup/participants.csv does
    not list is a :class:`DatasetError` (an ID that does not exist in the study)."""
    setups = participant_setups(root)
    out = []
    for folder in folders:
        person = folder.parent.parent.name
        if person not in setups:
            raise DatasetError(Path(root) / "setup" / "participants.csv", None, "id",
                               f"no participant {person} (participants/{person}/ has "
                               "recordings): not an ID of this study")
        out.append(setups[person])
    return out


def load_dataset(root: Path | str, participants: Sequence[str] | None = None,
                 setup: str | None = None, strict: bool = False) -> list[Episode]:
    """Every recording of a GAIPAT folder (or of the given participants), as episodes, each with
    its configuration's conventions; with ``setup``, only the participants of that eye-tracker
    configuration (``SETUPS``). A recording that cannot be read is an error here (``drake-sa
    import`` skips it instead)."""
    root = Path(root)
    if setup is not None and setup not in SETUPS:
        raise ValueError(f"setup must be one of {', '.join(SETUPS)}, got {setup!r}")
    names = block_names(root / "setup" / "blocks.csv")
    folders = recording_folders(root, participants)
    setups = recording_setups(root, folders)
    return [load_recording(f, names, setup=s, strict=strict) for f, s in zip(folders, setups)
            if setup is None or s == setup]
