"""The readers' rules on bad recorded data (drake_sa.trackers.pupil and its CSV readers): each
broken rule is an error naming the file, the line and the column, with hand-written tiny files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from drake_sa.trackers.csv_table import read_csv_table, read_number_table
from drake_sa.trackers.pupil import (
    DataFileError,
    read_blinks,
    read_fixations,
    read_gaze_positions,
    read_surface_gaze,
    read_world_timestamps,
)
from drake_sa.trackers.pupil_network import load_gaze_csv
from tests.support import SHARED_DATA

GAZE = "gaze_timestamp,world_index,confidence,norm_pos_x,norm_pos_y"
FIXATIONS = ("id,start_timestamp,duration,start_frame_index,end_frame_index,norm_pos_x,"
             "norm_pos_y,dispersion,confidence")
BLINKS = ("id,start_timestamp,duration,end_timestamp,start_frame_index,index,end_frame_index,"
          "confidence")
SURFACE = ("world_timestamp,world_index,gaze_timestamp,x_norm,y_norm,x_scaled,y_scaled,on_surf,"
           "confidence")
SAMPLE = SHARED_DATA / "pupil_core_export_sample"


def _file(tmp_path: Path, name: str, header: str, *rows: str, encoding: str = "utf-8") -> Path:
    path = tmp_path / name
    path.write_text("\n".join((header,) + rows) + "\n", encoding=encoding)
    return path


def _raises(read, path: Path, line: int | None, column: str | None, message: str) -> None:
    with pytest.raises(DataFileError) as info:
        read(path)
    where = f"{path}:{line}" if line is not None else str(path)
    what = f"column {column!r}: " if column else ""
    assert str(info.value) == f"{where}: {what}{message}"
    assert (info.value.line, info.value.column) == (line, column)


# ---------------------------------------------------------------------------------------------
# gaze_positions.csv: read_gaze_positions and the live stand-in's load_gaze_csv, one rule
# ---------------------------------------------------------------------------------------------

GOOD = "10.0,1,0.9,0.5,0.5"
GAZE_CASES = [
    # confidence outside [0, 1]: an error in both readers (1.7 was kept, -0.5 dropped by one)
    (["10.1,1,1.7,0.5,0.5"], 3, "confidence", "confidence must be in [0, 1], got 1.7"),
    (["10.1,1,-0.5,0.5,0.5"], 3, "confidence", "confidence must be in [0, 1], got -0.5"),
    (["10.1,1,nan,0.5,0.5"], 3, "confidence", "confidence must be in [0, 1], got nan"),
    # inf anywhere, a NaN timestamp
    (["10.1,1,0.9,inf,0.5"], 3, "norm_pos_x", "expected a finite number, got inf"),
    (["10.1,1,0.9,0.5,-inf"], 3, "norm_pos_y", "expected a finite number, got -inf"),
    (["inf,1,0.9,0.5,0.5"], 3, "gaze_timestamp", "expected a finite number, got inf"),
    (["nan,1,0.9,0.5,0.5"], 3, "gaze_timestamp", "expected a finite number, got nan"),
    # a NaN position is a blink only with confidence 0
    (["10.1,1,0.9,nan,nan"], 3, "norm_pos_x",
     "no position (empty or nan: a blink) needs confidence 0, got 0.9"),
    (["10.1,1,0.5,0.5,"], 3, "norm_pos_y",
     "no position (empty or nan: a blink) needs confidence 0, got 0.5"),
    # timestamps going backwards
    (["10.2,1,0.9,0.5,0.5", "10.1,1,0.9,0.5,0.5"], 4, "gaze_timestamp",
     "times must not decrease (10.1 after 10.2)"),
    # a truncated row: a bare TypeError in load_gaze_csv before
    (["10.1,1,0.9"], 3, "norm_pos_x", "truncated row: 3 of 5 cells"),
    (["10.1,1,0.9,0.5,0.5,7"], 3, None, "row has 6 cells, the header 5"),
]


@pytest.mark.parametrize("rows, line, column, message", GAZE_CASES)
@pytest.mark.parametrize("read", [read_gaze_positions, load_gaze_csv],
                         ids=["read_gaze_positions", "load_gaze_csv"])
def test_bad_gaze_rows_name_file_line_and_column(tmp_path, read, rows, line, column, message):
    path = _file(tmp_path, "gaze_positions.csv", GAZE, GOOD, *rows)
    _raises(read, path, line, column, message)


def test_a_blink_is_kept_as_no_gaze_and_equal_timestamps_are_allowed(tmp_path):
    path = _file(tmp_path, "gaze_positions.csv", GAZE, GOOD, "10.1,2,0,nan,nan", "10.1,2,0,,",
                 "10.2,3,0.95,0.25,0.75")
    everything = read_gaze_positions(path, min_confidence=0.0)
    np.testing.assert_array_equal(everything.timestamp, [10.0, 10.1, 10.1, 10.2])
    assert np.isnan(everything.norm_pos[1:3]).all() and everything.confidence[1] == 0.0
    assert read_gaze_positions(path).lines.tolist() == [2, 5]     # below 0.6: dropped
    samples = load_gaze_csv(path)
    assert [s.timestamp for s in samples] == [10.0, 10.1, 10.1, 10.2]
    assert np.isnan(samples[1].norm_x) and samples[1].confidence == 0.0


def test_gaze_point_3d_may_be_empty_but_not_inf(tmp_path):
    header = GAZE + ",gaze_point_3d_x,gaze_point_3d_y,gaze_point_3d_z"
    path = _file(tmp_path, "gaze_positions.csv", header, GOOD + ",,,", GOOD[:2] + ".5" + GOOD[4:]
                 + ",1,2,3")
    gaze = read_gaze_positions(path)
    assert np.isnan(gaze.gaze_point_3d[0]).all() and gaze.gaze_point_3d[1].tolist() == [1, 2, 3]
    path = _file(tmp_path, "gaze_positions.csv", header, GOOD + ",1,inf,3")
    _raises(read_gaze_positions, path, 2, "gaze_point_3d_y", "expected a finite number, got inf")


def test_a_byte_order_mark_is_not_part_of_the_header(tmp_path):
    plain = read_gaze_positions(_file(tmp_path, "a.csv", GAZE, GOOD, "10.1,2,0.7,0.1,0.2"))
    bom = read_gaze_positions(_file(tmp_path, "b.csv", GAZE, GOOD, "10.1,2,0.7,0.1,0.2",
                                    encoding="utf-8-sig"))
    assert (tmp_path / "b.csv").read_bytes()[:3] == b"\xef\xbb\xbf"
    np.testing.assert_array_equal(bom.timestamp, plain.timestamp)
    np.testing.assert_array_equal(bom.norm_pos, plain.norm_pos)
    table = read_csv_table(tmp_path / "b.csv")
    assert table.header[0] == "gaze_timestamp" and table.cells["gaze_timestamp"][0] == "10.0"
    assert [s.timestamp for s in load_gaze_csv(tmp_path / "b.csv")] == [10.0, 10.1]


# ---------------------------------------------------------------------------------------------
# fixations.csv, blinks.csv, surface gaze, world_timestamps.npy
# ---------------------------------------------------------------------------------------------

FIX = "65,329367.87,202.7,417,423,0.5,0.49,1.3,0.99"


@pytest.mark.parametrize("row, line, column, message", [
    ("66,329368.07,-5,423,428,0.5,0.46,0.6,0.99", 3, "duration", "must be >= 0, got -5"),
    ("66,329368.07,172.7,423,428,0.5,0.46,0.6,1.2", 3, "confidence",
     "confidence must be in [0, 1], got 1.2"),
    ("66,329367.07,172.7,423,428,0.5,0.46,0.6,0.99", 3, "start_timestamp",
     "times must not decrease (329367.07 after 329367.87)"),
    ("66,329368.07,172.7,428,423,0.5,0.46,0.6,0.99", 3, "end_frame_index",
     "423 is before start_frame_index 428"),
    ("66,329368.07,172.7,423,428,nan,0.46,0.6,0.99", 3, "norm_pos_x",
     "expected a finite number, got nan"),
    ("66,329368.07,172.7,423,428,0.5,0.46,-0.1,0.99", 3, "dispersion", "must be >= 0, got -0.1"),
])
def test_bad_fixations(tmp_path, row, line, column, message):
    _raises(read_fixations, _file(tmp_path, "fixations.csv", FIXATIONS, FIX, row), line, column,
            message)


BLINK = "5,329368.551824,0.375489,329368.927313,437,442,448,0.42"


@pytest.mark.parametrize("row, line, column, message", [
    ("6,329372.5,0.45,329372.0,541,548,555,0.46", 3, "end_timestamp",
     "329372.0 is before start_timestamp 329372.5"),
    ("6,329372.0,-0.45,329372.5,541,548,555,0.46", 3, "duration", "must be >= 0, got -0.45"),
    ("6,329372.0,0.45,329372.5,541,548,555,1.5", 3, "confidence",
     "confidence must be in [0, 1], got 1.5"),
    ("6,329372.0,0.45,329372.5,555,548,541,0.46", 3, "end_frame_index",
     "541 is before start_frame_index 555"),
    ("6,329368.0,0.45,329368.5,541,548,555,0.46", 3, "start_timestamp",
     "times must not decrease (329368.0 after 329368.551824)"),
])
def test_bad_blinks(tmp_path, row, line, column, message):
    _raises(read_blinks, _file(tmp_path, "blinks.csv", BLINKS, BLINK, row), line, column, message)


def test_bad_surface_gaze(tmp_path):
    good = "1.0,0,1.001,0.2,0.8,10,40,True,0.9"
    path = _file(tmp_path, "gaze_positions_on_surface_table.csv", SURFACE, good,
                 "1.0,0,1.002,0.2,0.8,10,40,True,2")
    _raises(read_surface_gaze, path, 3, "confidence", "confidence must be in [0, 1], got 2")
    path = _file(tmp_path, "gaze_positions_on_surface_table.csv", SURFACE, good,
                 "1.0,0,1.002,inf,0.8,10,40,True,0.9")
    _raises(read_surface_gaze, path, 3, "x_norm", "expected a finite number, got inf")
    path = _file(tmp_path, "gaze_positions_on_surface_table.csv", SURFACE, good,
                 "1.0,0,1.002,,,,,False,0")                               # a blink: kept
    assert np.isnan(read_surface_gaze(path, min_confidence=0.0).scaled[1]).all()


def test_bad_world_timestamps(tmp_path):
    path = tmp_path / "world_timestamps.npy"
    np.save(path, np.array([1.0, 2.0, np.nan]))
    _raises(read_world_timestamps, path, None, None, "index 2: expected a finite timestamp, "
            "got nan")
    np.save(path, np.array([1.0, 3.0, 2.0]))
    _raises(read_world_timestamps, path, None, None,
            "index 2: timestamps must not decrease (2.0 after 3.0)")


@pytest.mark.skipif(not (SAMPLE / "gaze_positions.csv").exists(),
                    reason=f"the Pupil Core export sample is not at {SAMPLE}")
def test_the_real_sample_follows_every_rule():
    gaze = read_gaze_positions(SAMPLE / "gaze_positions.csv", min_confidence=0.0)
    assert len(gaze) == 2054 and np.all((gaze.confidence >= 0) & (gaze.confidence <= 1))
    assert len(read_fixations(SAMPLE / "fixations.csv", 0.0)) == 36
    assert len(read_blinks(SAMPLE / "blinks.csv")) == 3
    assert len(load_gaze_csv(SAMPLE / "gaze_positions.csv")) == 2054


# ---------------------------------------------------------------------------------------------
# read_number_table: numpy's C reader and the row-by-row reader agree
# ---------------------------------------------------------------------------------------------

def test_both_number_readers_give_the_same_values_and_lines(tmp_path):
    rows = [f"{k / 120!r},{k % 7 - 3.5!r},{'' if k % 5 == 0 else repr(k / 3)}"
            for k in range(500)]
    fast = read_number_table(_file(tmp_path, "fast.csv", "t,x,y", *rows), ["t", "x", "y"])
    assert fast.lines.tolist() == list(range(2, 502))
    # a blank line and an extra column send it to the row-by-row reader
    text = "t,x,y,note\n" + "\n".join(r + ",a" for r in rows[:250]) + "\n\n" + "\n".join(
        r + ",b" for r in rows[250:]) + "\n"
    (tmp_path / "rows.csv").write_text(text)
    slow = read_number_table(tmp_path / "rows.csv", ["t", "x", "y"])
    for name in "txy":
        np.testing.assert_array_equal(fast.values[name], slow.values[name])
    assert slow.lines.tolist() == list(range(2, 252)) + list(range(253, 503))
    assert np.isnan(fast.values["y"][::5]).all() and not np.isnan(fast.values["y"][1::5]).any()


def test_a_bad_cell_deep_in_a_long_file_is_named(tmp_path):
    rows = [f"{k / 120!r},1.0,2.0" for k in range(100_000)]
    rows[99_990] = rows[99_990].replace(",1.0,", ",oops,")
    path = _file(tmp_path, "gaze.csv", "t,x,y", *rows)
    _raises(lambda p: read_number_table(p, ["t", "x", "y"]), path, 99_992, "x",
            "expected a number, got 'oops'")
