"""A generic gaze episode: gaze and candidate objects in one 2D frame, and the goals chosen.

An episode is a folder::

    EPISODE/
      gaze.csv      t, x, y[, confidence]      t in s; confidence default 1;
                                               empty x and y, or confidence: no gaze (a blink)
      objects.csv   t, object, x, y[, x0, y0, x1, y1, x2, y2, x3, y3]
                                               an object's position holds until its next row;
                                               empty x and y: unknown (e.g. out of view, or in the
                                               hand) from t; x0..y3 (optional, all eight or none):
                                               the object's outline as 4 corners in order around
                                               it, empty on a row with unknown position
      events.csv    t, object[, candidates]    the goal chosen at t (e.g. the object grasped);
                                               candidates: ';'-joined names eligible at t, default
                                               every object with a known position at t; the goal
                                               must be one of them
      episode.json  optional JSON object

Rules (each broken one is a :class:`~drake_sa.errors.DataFileError` naming the file, the line
and the column):

- CSV files are UTF-8 with a header row, with or without a byte-order mark; a row with more or
  fewer cells than the header is an error; blank lines are skipped; ``nan`` is an empty cell.
- Every t is a finite number. gaze.csv's times strictly increase: a sample's evidence is
  weighted by the time since the previous one, so a repeated time (all t = 0, say) would carry
  none, silently. objects.csv's and events.csv's times do not decrease (several objects, or
  events, may share one; of two rows of one object at one t, the later holds).
- ±inf is an error in every number column (x, y, x0..y3, confidence).
- confidence lies in [0, 1] (or is empty).
- x and y of a row (gaze or object) are both numbers or both empty.
- A column that is not listed above is ignored with a warning, except one that looks like a
  listed one the file lacks (``confidense``, ``Confidence``): that is an error, since its data
  would be dropped silently.
- candidates: each a known object, none listed twice, the goal among them.
- units ``normalized`` means a surface or image spanning [0, 1]: every object position and
  corner lies in [−1, 2] (NORMALIZED_RANGE), and so does at least half of the gaze (gaze may
  leave the surface, but pixels or cm declared ``normalized`` would put nearly all of it out).
  Likewise positions in ``m`` lie in [−20, 20] (METRE_RANGE: cm or pixels declared ``m`` would
  spread a table over tens of metres).
- A header-only gaze.csv is a valid episode without gaze; ``drake-sa replay`` leaves such an
  episode out of the scores and counts it (``warnings.episodes_without_gaze``).

episode.json's keys (each optional):

    units        "px" | "normalized" | "m" | "cm" (default "px")
    sigma        a positive number: the likelihood's σ in ``units`` (default: the replay's)
    source, description, licence, participant, recording, configuration, tracker
                 text, kept in :attr:`Episode.metadata`; ``participant`` groups episodes for
                 participant-disjoint cross-validation (``drake-sa replay --cv participants``);
                 ``configuration`` names the eye-tracker set-up (``head_mounted``, ``remote``),
                 which ``drake-sa replay --by configuration`` reports separately
    repairs      a list of {"kind", "file", "rows", "line"}: what an importer repaired in the
                 source recording (kind; the source file; how many rows; the first one's line),
                 kept in :attr:`Episode.repairs`

A known key with a value of the wrong type is an error; an unknown key is a warning (and is
dropped). Any source whose gaze and objects share a 2D
frame fits: a world camera image (px), a tracked surface (normalised or scaled), a screen, a table
top in cm (:mod:`drake_sa.trackers.gaipat`). A malformed file raises
:class:`drake_sa.trackers.pupil.DataFileError` naming the file, line and column.
:func:`episode_from_surface` and :func:`episode_from_world` convert Pupil exports to this format.
"""

from __future__ import annotations

import csv
import dataclasses
import difflib
import json
import logging
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from drake_sa.trackers.csv_table import (
    ENCODING,
    CsvTable,
    NumberTable,
    read_csv_table,
    read_number_table,
)
from drake_sa.trackers.pupil import (
    DataFileError,
    GazePositions,
    MarkerDetections,
    SurfaceGaze,
    check_confidence,
    check_finite,
    check_order,
    load_json,
    marker_tracks,
    world_timing_problems,
)

_log = logging.getLogger(__name__)

UNITS = ("px", "normalized", "m", "cm")
DEFAULT_UNITS = "px"
#: Where "normalized" positions may lie: the surface's [0, 1] with one unit of margin each side.
NORMALIZED_RANGE = (-1.0, 2.0)
#: Where positions in metres may lie: a room around the table (cm or pixels labelled m would put
#: a table's objects tens or hundreds of metres apart).
METRE_RANGE = (-20.0, 20.0)
#: The plausible range of each unit's positions, and what a value outside it most likely is
#: (px and cm are left unchecked: their ranges overlap each other's).
UNIT_RANGES = {"normalized": (NORMALIZED_RANGE, "are these pixels or a length?"),
               "m": (METRE_RANGE, "are these cm or pixels?")}
#: episode.json's free-text keys, kept in Episode.metadata.
METADATA_KEYS = ("source", "description", "licence", "participant", "recording", "configuration",
                 "tracker")
#: The keys of each of episode.json's ``repairs``: text, text, a count, a line number.
REPAIR_KEYS = {"kind": str, "file": str, "rows": int, "line": int}
CORNER_COLUMNS = tuple(f"{a}{i}" for i in range(4) for a in "xy")


@dataclasses.dataclass(frozen=True)
class Episode:
    """One episode in memory (see the module docstring for the files).

    gaze_t (N,), gaze_xy (N, 2), gaze_confidence (N,); objects (G,) names; object_t (M,),
    object_index (M,) into ``objects``, object_xy (M, 2) (NaN: unknown from then on); event_t (E,),
    event_object (E,) index of the goal; event_candidates: per event a tuple of object indices, or
    None for "every object with a known position at t"; units; sigma (None: the replay's default);
    name; object_corners (M, 4, 2) per object row, or None when objects.csv has no outlines;
    metadata: episode.json's text keys (METADATA_KEYS); repairs: episode.json's ``repairs``, what
    the importer repaired in the source recording (REPAIR_KEYS each).
    """

    gaze_t: np.ndarray
    gaze_xy: np.ndarray
    gaze_confidence: np.ndarray
    objects: tuple[str, ...]
    object_t: np.ndarray
    object_index: np.ndarray
    object_xy: np.ndarray
    event_t: np.ndarray
    event_object: np.ndarray
    event_candidates: tuple[tuple[int, ...] | None, ...]
    units: str = DEFAULT_UNITS
    sigma: float | None = None
    name: str = ""
    object_corners: np.ndarray | None = None
    metadata: Mapping[str, str] = dataclasses.field(default_factory=dict)
    repairs: tuple[Mapping[str, str | int], ...] = ()

    @property
    def configuration(self) -> str:
        """episode.json's ``configuration`` (the eye-tracker set-up), else ""."""
        return self.metadata.get("configuration", "")

    @property
    def participant(self) -> str:
        """episode.json's ``participant``, else the episode's name (one participant each)."""
        return self.metadata.get("participant") or self.name

    @property
    def num_events(self) -> int:
        """E, the number of events."""
        return int(self.event_t.size)

    def positions_at(self, t: np.ndarray) -> np.ndarray:
        """Object positions (T, G, 2) at times t (T,): each object's last row at or before t.

        NaN before an object's first row and after a row with unknown position.
        """
        t = np.atleast_1d(np.asarray(t, dtype=float))
        out = np.full((t.size, len(self.objects), 2), np.nan)
        for g in range(len(self.objects)):
            out[:, g] = self.position_of(g, t)
        return out

    def position_of(self, g: int, t: np.ndarray) -> np.ndarray:
        """One object's positions (T, 2) at times t (T,), as :meth:`positions_at` (whose
        (T, G, 2) array a long episode may not want at once)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        out = np.full((t.size, 2), np.nan)
        rows = np.flatnonzero(self.object_index == g)
        if rows.size:
            k = np.searchsorted(self.object_t[rows], t, side="right") - 1
            ok = k >= 0
            out[ok] = self.object_xy[rows[k[ok]]]
        return out

    def candidates(self, event: int) -> np.ndarray:
        """The candidate object indices of an event (the default: known positions at its t)."""
        given = self.event_candidates[event]
        if given is not None:
            return np.asarray(given, dtype=np.int64)
        known = np.all(np.isfinite(self.positions_at(self.event_t[event])[0]), axis=1)
        known[self.event_object[event]] = True
        return np.flatnonzero(known)


# ---------------------------------------------------------------------------------------------
# Reading
# ---------------------------------------------------------------------------------------------

def _times(table: CsvTable | NumberTable, strict: bool = False) -> np.ndarray:
    """The t column: finite, in order (strictly increasing with ``strict``)."""
    return check_order(table, check_finite(table, table.floats("t"), "t"), "t", strict)


def _in_range(values: np.ndarray, units: str) -> np.ndarray:
    (low, high), _ = UNIT_RANGES[units]
    return (values >= low) & (values <= high)


def _outside(units: str) -> str:
    """``outside [-1, 2], but the units are 'normalized' (episode.json): are these ...?``"""
    (low, high), hint = UNIT_RANGES[units]
    return f"outside [{low:g}, {high:g}]", f"but the units are {units!r} (episode.json): {hint}"


def _check_unit_positions(table: CsvTable, values: np.ndarray, columns: Sequence[str],
                          units: str) -> None:
    """Every known value (N, C) of ``columns`` within the unit's range (UNIT_RANGES)."""
    bad = np.argwhere(np.isfinite(values) & ~_in_range(values, units))
    if bad.size:
        k, j = (int(v) for v in bad[0])
        where, hint = _outside(units)
        raise DataFileError(table.path, int(table.lines[k]), columns[j],
                            f"{values[k, j]:g} is {where}, {hint}")


def _check_unit_gaze(table: NumberTable, xy: np.ndarray, units: str) -> None:
    """At least half of the gaze positions within the unit's range (gaze may leave a surface)."""
    known = np.all(np.isfinite(xy), axis=1)
    outside = known & ~np.all(_in_range(xy, units), axis=1)
    if outside.sum() * 2 > known.sum():
        k = int(np.flatnonzero(outside)[0])
        j = int(np.flatnonzero(~_in_range(xy[k], units))[0])
        where, hint = _outside(units)
        raise DataFileError(table.path, int(table.lines[k]), "xy"[j],
                            f"{int(outside.sum()):,} of {int(known.sum()):,} gaze positions lie "
                            f"{where}, the first here ({xy[k, j]:g}), {hint}")


#: Each episode file's documented columns (the module docstring): any other is unknown.
GAZE_COLUMNS = ("t", "x", "y", "confidence")
OBJECT_COLUMNS = ("t", "object", "x", "y") + CORNER_COLUMNS
EVENT_COLUMNS = ("t", "object", "candidates")


def check_header(path: Path, header: Sequence[str], documented: Sequence[str]) -> None:
    """A column that is not documented is an error if it looks like a documented one the header
    lacks (a misspelling, another case, stray spaces: its data would be dropped silently, e.g.
    every gaze sample then counting as confidence 1), else a warning naming it (it is ignored)."""
    missing = [c for c in documented if c not in header]
    unknown = [c for c in header if c not in documented]
    for column in unknown:
        spelt = column.strip().lower()
        meant = next((c for c in missing if c == spelt), None) or next(
            iter(difflib.get_close_matches(spelt, missing, n=1, cutoff=0.75)), None)
        if meant is not None:
            raise DataFileError(path, 1, column, f"unknown column; did you mean {meant!r}? "
                                f"(the columns are {', '.join(documented)})")
    if unknown:
        _log.warning("%s:1: column(s) %s are not %s's and are ignored (its columns: %s)", path,
                     ", ".join(repr(c) for c in unknown), path.name, ", ".join(documented))


def _raw_header(path: Path) -> tuple[str, ...]:
    """The header row as written (csv_table strips the spaces around each name)."""
    with path.open(newline="", encoding=ENCODING, errors="replace") as handle:
        return tuple(next(csv.reader(handle), []))


def _checked_header(path: Path, header: Sequence[str], documented: Sequence[str]) -> None:
    """check_header on the header as written: 'confidence ' is a column the reader would take
    as 'confidence', so a stray space is a warning naming it, not an error."""
    check_header(path, header, documented)
    spaced = [c for c in _raw_header(path) if c != c.strip() and c.strip() in documented]
    if spaced:
        _log.warning("%s:1: column name(s) %s have spaces around them; read as %s", path,
                     ", ".join(repr(c) for c in spaced),
                     ", ".join(repr(c.strip()) for c in spaced))


def _read_gaze(path: Path, units: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    table = read_number_table(path, ["t", "x", "y"], optional=["confidence"])
    _checked_header(path, table.header, GAZE_COLUMNS)
    t = _times(table, strict=True)
    xy = np.column_stack([check_finite(table, table.floats(c, allow_empty=True), c,
                                       allow_nan=True) for c in "xy"]).reshape(len(table), 2)
    _check_both_or_neither(table, xy)
    confidence = table.floats("confidence", optional=True, allow_empty=True)
    if confidence is None:
        confidence = np.ones(len(table))
    check_confidence(table, confidence, allow_nan=True)
    if units in UNIT_RANGES:
        _check_unit_gaze(table, xy, units)
    return t, xy, confidence


def _read_corners(table: CsvTable, xy: np.ndarray) -> np.ndarray | None:
    """The optional outline columns x0..y3 as (M, 4, 2); all eight or none."""
    present = [c for c in CORNER_COLUMNS if table.column(c) is not None]
    if not present:
        return None
    if len(present) != len(CORNER_COLUMNS):
        missing = next(c for c in CORNER_COLUMNS if c not in present)
        raise DataFileError(table.path, 1, missing, "an outline needs all of "
                            + ", ".join(CORNER_COLUMNS))
    values = np.column_stack([check_finite(table, table.floats(c, allow_empty=True), c,
                                           allow_nan=True) for c in CORNER_COLUMNS])
    known = np.isfinite(xy[:, 0])
    bad = np.flatnonzero(known[:, None] & ~np.isfinite(values))
    if bad.size:
        k = int(bad[0]) // len(CORNER_COLUMNS)
        column = CORNER_COLUMNS[int(np.flatnonzero(~np.isfinite(values[k]))[0])]
        raise DataFileError(table.path, int(table.lines[k]), column,
                            "a row with a known position needs all 4 corners")
    return values.reshape(len(table), 4, 2)


def _check_both_or_neither(table: CsvTable | NumberTable, xy: np.ndarray) -> None:
    """x and y of each row both numbers or both empty: one alone is a broken row, not a blink
    (a gaze sample with x NaN and y known was taken as no gaze, silently)."""
    half = np.isnan(xy[:, 0]) != np.isnan(xy[:, 1])
    if np.any(half):
        k = int(np.flatnonzero(half)[0])
        raise DataFileError(table.path, int(table.lines[k]), "x" if np.isnan(xy[k, 0]) else "y",
                            "x and y must both be given or both be empty")


def _read_objects(path: Path, units: str) -> tuple[tuple[str, ...], np.ndarray, np.ndarray,
                                                   np.ndarray, np.ndarray | None]:
    table = read_csv_table(path)
    _checked_header(path, table.header, OBJECT_COLUMNS)
    t = _times(table)
    names = table.texts("object")
    for k, name in enumerate(names):
        if not name:
            raise DataFileError(path, int(table.lines[k]), "object", "empty object name")
    xy = np.column_stack([check_finite(table, table.floats(c, allow_empty=True), c,
                                       allow_nan=True) for c in "xy"]).reshape(len(table), 2)
    _check_both_or_neither(table, xy)
    corners = _read_corners(table, xy)
    if units in UNIT_RANGES:
        _check_unit_positions(table, xy, ("x", "y"), units)
        if corners is not None:
            _check_unit_positions(table, corners.reshape(len(table), -1), CORNER_COLUMNS, units)
    objects = tuple(dict.fromkeys(names))
    lookup = {n: i for i, n in enumerate(objects)}
    index = np.array([lookup[n] for n in names], dtype=np.int64)
    return objects, t, index, xy, corners


def _read_events(path: Path, objects: Sequence[str],
                 ) -> tuple[np.ndarray, np.ndarray, tuple[tuple[int, ...] | None, ...]]:
    table = read_csv_table(path)
    _checked_header(path, table.header, EVENT_COLUMNS)
    t = _times(table)
    lookup = {name: i for i, name in enumerate(objects)}

    def index_of(name: str, k: int, column: str) -> int:
        if name not in lookup:
            raise DataFileError(path, int(table.lines[k]), column,
                                f"unknown object {name!r}; objects.csv has {', '.join(objects)}")
        return lookup[name]

    goals = np.array([index_of(n, k, "object") for k, n in enumerate(table.texts("object"))],
                     dtype=np.int64)
    given = table.texts("candidates", optional=True)
    candidates: list[tuple[int, ...] | None] = []
    for k in range(len(table)):
        text = given[k] if given is not None else ""
        if not text:
            candidates.append(None)
            continue
        chosen = tuple(index_of(n.strip(), k, "candidates") for n in text.split(";") if n.strip())
        twice = [objects[c] for c in dict.fromkeys(chosen) if chosen.count(c) > 1]
        if twice:  # a duplicate would count as a second candidate (and a tie) in the scores
            raise DataFileError(path, int(table.lines[k]), "candidates",
                                f"{', '.join(repr(n) for n in twice)} listed more than once")
        if goals[k] not in chosen:
            raise DataFileError(path, int(table.lines[k]), "candidates",
                                f"the chosen object {objects[goals[k]]!r} is not a candidate")
        candidates.append(chosen)
    return t, goals, tuple(candidates)


def _read_repairs(path: Path, value: object) -> tuple[dict[str, str | int], ...]:
    """episode.json's ``repairs``: a list of objects with REPAIR_KEYS' types."""
    if not isinstance(value, list):
        raise DataFileError(path, None, "repairs", f"expected a list, got {value!r}")
    for item in value:
        if (not isinstance(item, dict) or set(item) != set(REPAIR_KEYS) or any(
                not isinstance(item[k], t) or isinstance(item[k], bool)
                for k, t in REPAIR_KEYS.items())):
            raise DataFileError(path, None, "repairs", "expected objects with kind (text), file "
                                f"(text), rows and line (whole numbers), got {item!r}")
    return tuple(dict(item) for item in value)


def _read_meta(path: Path) -> tuple[str, float | None, dict[str, str], tuple]:
    """(units, sigma, metadata, repairs) from episode.json (see the module docstring)."""
    if not path.exists():
        return DEFAULT_UNITS, None, {}, ()
    data = load_json(path)
    known = ("units", "sigma", "repairs") + METADATA_KEYS
    for key in sorted(set(data) - set(known)):
        _log.warning("%s: unknown key %r ignored; expected %s", path, key, ", ".join(known))
    units = data.get("units", DEFAULT_UNITS)
    if units not in UNITS:
        raise DataFileError(path, None, "units", f"expected one of {', '.join(UNITS)}, got {units!r}")
    sigma = data.get("sigma")
    if sigma is not None and (isinstance(sigma, bool) or not isinstance(sigma, (int, float))
                              or not np.isfinite(sigma) or sigma <= 0):
        raise DataFileError(path, None, "sigma", f"expected a positive number, got {sigma!r}")
    metadata = {}
    for key in METADATA_KEYS:
        if key in data:
            if not isinstance(data[key], str):
                raise DataFileError(path, None, key, f"expected text, got {data[key]!r}")
            metadata[key] = data[key]
    repairs = _read_repairs(path, data["repairs"]) if "repairs" in data else ()
    return units, None if sigma is None else float(sigma), metadata, repairs


def read_episode(folder: Path | str) -> Episode:
    """Reads an episode folder; any problem is a :class:`DataFileError` naming file/line/column."""
    folder = Path(folder)
    if not folder.is_dir():
        raise DataFileError(folder, None, None, "not an episode folder (no such directory)")
    units, sigma, metadata, repairs = _read_meta(folder / "episode.json")  # units decide ranges
    gaze_t, gaze_xy, confidence = _read_gaze(folder / "gaze.csv", units)
    objects, object_t, object_index, object_xy, corners = _read_objects(folder / "objects.csv",
                                                                        units)
    if not objects:
        raise DataFileError(folder / "objects.csv", None, None, "no objects")
    event_t, event_object, candidates = _read_events(folder / "events.csv", objects)
    episode = Episode(gaze_t, gaze_xy, confidence, objects, object_t, object_index, object_xy,
                      event_t, event_object, candidates, units, sigma, folder.name, corners,
                      metadata, repairs)
    _log.debug("%s: %d gaze samples, %d objects, %d events", folder, gaze_t.size, len(objects),
               event_t.size)
    return episode


# ---------------------------------------------------------------------------------------------
# Writing
# ---------------------------------------------------------------------------------------------

def _number(value: float) -> str:
    return "" if not np.isfinite(value) else repr(float(value))


def write_episode(episode: Episode, folder: Path | str) -> Path:
    """Writes the four files of an episode into ``folder`` (created); returns the folder."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    with (folder / "gaze.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["t", "x", "y", "confidence"])
        for t, (x, y), c in zip(episode.gaze_t, episode.gaze_xy, episode.gaze_confidence):
            w.writerow([_number(t), _number(x), _number(y), _number(c)])
    with (folder / "objects.csv").open("w", newline="") as f:
        w = csv.writer(f)
        corners = episode.object_corners
        w.writerow(["t", "object", "x", "y"] + (list(CORNER_COLUMNS) if corners is not None else []))
        for k, (t, g, (x, y)) in enumerate(zip(episode.object_t, episode.object_index,
                                               episode.object_xy)):
            outline = [] if corners is None else [_number(v) for v in corners[k].reshape(-1)]
            w.writerow([_number(t), episode.objects[g], _number(x), _number(y)] + outline)
    with (folder / "events.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["t", "object", "candidates"])
        for t, g, cands in zip(episode.event_t, episode.event_object, episode.event_candidates):
            text = "" if cands is None else ";".join(episode.objects[c] for c in cands)
            w.writerow([_number(t), episode.objects[g], text])
    meta: dict = {"units": episode.units}
    if episode.sigma is not None:
        meta["sigma"] = episode.sigma
    meta.update({k: v for k, v in episode.metadata.items() if k in METADATA_KEYS})
    if episode.repairs:
        meta["repairs"] = [dict(r) for r in episode.repairs]
    (folder / "episode.json").write_text(json.dumps(meta, indent=2) + "\n")
    return folder


def make_episode(gaze_t: np.ndarray, gaze_xy: np.ndarray, objects: Mapping[str, np.ndarray],
                 events: Sequence[tuple[float, str]], gaze_confidence: np.ndarray | None = None,
                 units: str = DEFAULT_UNITS, sigma: float | None = None,
                 candidates: Sequence[Sequence[str] | None] | None = None) -> Episode:
    """An episode from arrays; ``objects`` maps a name to a fixed position (2,) or a track.

    A track is an array (M, 3) of rows (t, x, y). ``events`` are (t, object name) pairs.
    """
    names = tuple(objects)
    rows = []
    for g, name in enumerate(names):
        value = np.asarray(objects[name], dtype=float)
        track = value.reshape(1, 2) if value.shape == (2,) else value.reshape(-1, 3)
        if track.shape[1] == 2:
            track = np.column_stack([np.full(len(track), -np.inf), track])
        rows += [(t, g, x, y) for t, x, y in track]
    rows.sort(key=lambda r: r[0])
    table = np.array([(r[0], r[2], r[3]) for r in rows], dtype=float).reshape(-1, 3)
    # A fixed position holds from the start: give it the first gaze time (or 0).
    t0 = float(np.min(gaze_t)) if len(gaze_t) else 0.0
    table[~np.isfinite(table[:, 0]), 0] = t0
    lookup = {n: i for i, n in enumerate(names)}
    cands = tuple(None if c is None else tuple(lookup[n] for n in c)
                  for c in (candidates or [None] * len(events)))
    gaze_t = np.asarray(gaze_t, dtype=float)
    return Episode(gaze_t=gaze_t, gaze_xy=np.asarray(gaze_xy, dtype=float).reshape(-1, 2),
                   gaze_confidence=(np.ones(gaze_t.size) if gaze_confidence is None
                                    else np.asarray(gaze_confidence, dtype=float)),
                   objects=names, object_t=table[:, 0],
                   object_index=np.array([r[1] for r in rows], dtype=np.int64),
                   object_xy=table[:, 1:], event_t=np.array([e[0] for e in events], dtype=float),
                   event_object=np.array([lookup[e[1]] for e in events], dtype=np.int64),
                   event_candidates=cands, units=units, sigma=sigma)


# ---------------------------------------------------------------------------------------------
# Converters from Pupil exports
# ---------------------------------------------------------------------------------------------

def _one_per_time(t: np.ndarray, confidence: np.ndarray, source: Path | str) -> np.ndarray:
    """Indices that order samples by time and keep, of several sharing a timestamp (Pupil's
    readers allow that, gaze.csv does not), the most confident; a warning counts the rest."""
    order = np.lexsort((-np.nan_to_num(confidence, nan=-1.0), t))   # by t, most confident first
    first = np.ones(order.size, dtype=bool)
    first[1:] = t[order][1:] != t[order][:-1]
    if not np.all(first):
        _log.warning("%s: %d gaze samples share a timestamp with a more confident one; kept "
                     "one sample per timestamp (an episode's times must increase)", source,
                     int(np.sum(~first)))
    return order[first]

def episode_from_surface(gaze: SurfaceGaze, objects: Mapping[str, np.ndarray],
                         events: Sequence[tuple[float, str]], scaled: bool = False,
                         units: str | None = None, sigma: float | None = None) -> Episode:
    """An episode from gaze on a tracked surface and fixed object positions on that surface.

    Positions are in the surface's normalised coordinates (origin bottom-left; units
    ``normalized``), or with ``scaled`` in its scaled coordinates (x_scaled, y_scaled: the surface
    size the user gave, e.g. cm; pass ``units``). Times are the gaze timestamps (Pupil time) and
    ``events`` (t, object) must use the same clock. Only confident rows of ``gaze`` are used, so
    filter when reading (:func:`drake_sa.trackers.pupil.read_surface_gaze`).
    """
    order = _one_per_time(gaze.gaze_timestamp, gaze.confidence, gaze.path)
    xy = (gaze.scaled if scaled else gaze.norm_pos)[order]
    return make_episode(gaze.gaze_timestamp[order], xy, objects, events,
                        gaze_confidence=gaze.confidence[order],
                        units=units or ("cm" if scaled else "normalized"), sigma=sigma)


def episode_from_world(gaze: GazePositions, detections: MarkerDetections,
                       world_timestamps: np.ndarray, marker_objects: Mapping[int | str, str],
                       frame_size: tuple[int, int], events: Sequence[tuple[float, str]],
                       sigma: float | None = None) -> Episode:
    """An episode in world-image pixels, with each object at the centre of its marker.

    ``marker_objects`` maps a marker id (7) or uid (``apriltag_v3:tag36h11:7``) to an object name;
    ``frame_size`` is the world image (W, H) for the gaze's normalised → pixel flip. An object's
    position is its marker centre in each world frame where the marker is detected, from that
    frame's timestamp, and unknown (an empty row) from the first frame where it is not.
    """
    for problem in world_timing_problems(np.asarray(world_timestamps, dtype=float),
                                         gaze.timestamp, "world_timestamps", gaze.path):
        _log.warning(problem)
    tracks = marker_tracks(detections, marker_objects)
    object_rows: dict[str, list[tuple[float, float, float]]] = {}
    for name, per_frame in tracks.items():
        rows, visible = [], False
        for frame, t in enumerate(world_timestamps):
            centre = per_frame.get(frame)
            if centre is not None:
                rows.append((float(t), float(centre[0]), float(centre[1])))
                visible = True
            elif visible:
                rows.append((float(t), np.nan, np.nan))
                visible = False
        if not rows:
            _log.warning("no detection of the marker of %r", name)
        object_rows[name] = np.array(rows, dtype=float).reshape(-1, 3)
    order = _one_per_time(gaze.timestamp, gaze.confidence, gaze.path)
    width, height = frame_size
    return make_episode(gaze.timestamp[order], gaze.pixels(width, height)[order], object_rows,
                        events, gaze_confidence=gaze.confidence[order], units="px", sigma=sigma)


def read_events_csv(path: Path | str) -> list[tuple[float, str]]:
    """(t, object) pairs from a CSV with columns t and object (or Pupil's annotations.csv:
    timestamp and label)."""
    table = read_csv_table(path)
    t = table.floats(["t", "timestamp"])
    return list(zip(t.tolist(), table.texts(["object", "label"])))
