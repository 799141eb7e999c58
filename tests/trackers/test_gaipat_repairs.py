"""The GAIPAT reader's repairs, one small hand-made recording per kind of defect; the import's
summary and exit status; and the whole shared dataset (both configurations) if present."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from drake_sa.cli import main
from drake_sa.errors import DataFileError, DatasetError
from drake_sa.trackers.gaipat import (
    REMOTE,
    complete_rectangle,
    load_recording,
    retime,
)
from tests.support import SHARED_DATA
from tests.trackers.test_gaipat import HEAD_MOUNTED, write_recording, write_setup

GAIPAT = SHARED_DATA / "gaipat"
MS = 1_000_000 + 50 * np.arange(200)        # write_recording's sample times


def _edit(path: Path, edit) -> None:
    """Rewrites a CSV file's lines (header included) with ``edit(lines) -> lines``."""
    path.write_text("\n".join(edit(path.read_text().splitlines())) + "\n")


def _set_stamp(folder: Path, line: int, ms: int) -> None:
    """Gives events.csv's and states.csv's rows on ``line`` the timestamp ``ms``."""
    def edit(lines):
        if line <= len(lines):                      # states.csv has no row for 'end'
            lines[line - 1] = ",".join([str(ms)] + lines[line - 1].split(",")[1:])
        return lines
    for name in ("events.csv", "states.csv"):
        _edit(folder / name, edit)


def _kinds(episode) -> dict[str, tuple[str, int, int]]:
    return {r["kind"]: (r["file"], r["rows"], r["line"]) for r in episode.repairs}


@pytest.fixture
def clean(tmp_path):
    return load_recording(write_recording(tmp_path / "clean" / "car" / "table"))


@pytest.fixture
def folder(tmp_path):
    return write_recording(tmp_path / "P1" / "car" / "table")


def _same_episode(a, b) -> None:
    for field in ("gaze_t", "gaze_xy", "gaze_confidence", "object_t", "object_index",
                  "object_xy", "event_t", "event_object"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field), err_msg=field)
    assert a.event_candidates == b.event_candidates


def test_a_clean_recording_has_no_repairs_and_says_its_configuration(clean):
    assert clean.repairs == ()
    assert clean.configuration == HEAD_MOUNTED
    assert clean.metadata["tracker"] == "Pupil Labs Core glasses (head-mounted)"


def test_the_remote_trackers_0_to_3_confidence_is_divided_by_3(tmp_path):
    folder = write_recording(tmp_path / "R1" / "car" / "table",
                             pupil_rows=[f"{t},{3 if k % 2 else 0},0" for k, t in enumerate(MS)])
    ep = load_recording(folder, setup=REMOTE)
    # odd samples: right eye 3 → 1, left 0; even: no eye (0)
    np.testing.assert_array_equal(ep.gaze_confidence[:4], [0.0, 1.0, 0.0, 1.0])
    assert ep.configuration == REMOTE
    assert _kinds(ep) == {"confidence_rescaled": ("pupil_info.csv", 200, 2)}
    # a convention, not a defect: strict reads it too
    assert _kinds(load_recording(folder, setup=REMOTE, strict=True)) == _kinds(ep)
    # the same file as head-mounted is off Pupil's scale; a 4 is off the remote scale too
    with pytest.raises(DataFileError, match=r"pupil_info\.csv:3: column 'confidence_right': "
                       r"confidence must be in \[0, 1\], got 3"):
        load_recording(folder)
    _edit(folder / "pupil_info.csv", lambda lines: lines[:5] + [f"{MS[4]},4,0"] + lines[6:])
    with pytest.raises(DataFileError, match=r"pupil_info\.csv:6: column 'confidence_right': "
                       r"confidence must be in \[0, 3\] \(the remote trackers' scale\), got 4"):
        load_recording(folder, setup=REMOTE)


def test_an_exact_copy_of_a_sample_row_is_dropped(folder, clean):
    _edit(folder / "gazepoints.csv", lambda lines: lines[:11] + [lines[10]] + lines[11:])
    _edit(folder / "pupil_info.csv", lambda lines: lines[:11] + [lines[10]] + lines[11:])
    ep = load_recording(folder)
    _same_episode(ep, clean)
    assert ep.repairs == ({"kind": "duplicate_rows_dropped", "file": "gazepoints.csv", "rows": 1,
                           "line": 12},
                          {"kind": "duplicate_rows_dropped", "file": "pupil_info.csv",
                           "rows": 1, "line": 12})
    with pytest.raises(DataFileError, match=r"gazepoints\.csv:12: column 'timestamp': "
                       r"timestamps must increase \(1000450 after 1000450; line 12 is an exact "
                       r"copy of an earlier row\)"):
        load_recording(folder, strict=True)


def test_an_empty_sample_beside_one_with_gaze_is_dropped_two_with_gaze_are_unclear(folder,
                                                                                  clean):
    # line 3 is sample 1 (with gaze); a no-gaze sample at its timestamp before it
    _edit(folder / "gazepoints.csv", lambda lines: lines[:2] + [f"{MS[1]},nan,nan"] + lines[2:])
    ep = load_recording(folder)
    _same_episode(ep, clean)
    assert _kinds(ep) == {"empty_duplicates_dropped": ("gazepoints.csv", 1, 3)}
    _edit(folder / "gazepoints.csv", lambda lines: lines[:2] + [f"{MS[1]},0.5,0.5"] + lines[3:])
    with pytest.raises(DataFileError, match=r"gazepoints\.csv:4: column 'timestamp': two "
                       r"different samples at timestamp 1000050 \(lines 3 and 4\): which is "
                       r"meant is unclear"):
        load_recording(folder)


def test_sample_rows_out_of_order_are_sorted(folder, clean):
    for name in ("gazepoints.csv", "pupil_info.csv"):
        _edit(folder / name, lambda lines: lines[:5] + [lines[6], lines[5]] + lines[7:])
    ep = load_recording(folder)
    _same_episode(ep, clean)
    assert ep.repairs[0] == {"kind": "rows_sorted", "file": "gazepoints.csv", "rows": 2,
                             "line": 7}
    with pytest.raises(DataFileError, match=r"gazepoints\.csv:7: column 'timestamp': "
                       r"timestamps must increase \(1000200 after 1000250\)"):
        load_recording(folder, strict=True)


def test_events_out_of_order_that_sort_into_agreement_with_the_states_are_sorted(folder, clean):
    # 'end' on line 3 (not last) and release 13 before grasp 13, with its states row
    _edit(folder / "events.csv", lambda lines: lines[:2] + [lines[6]] + lines[2:4]
          + [lines[5], lines[4]])
    _edit(folder / "states.csv", lambda lines: lines[:4] + [lines[5], lines[4]])
    ep = load_recording(folder)
    _same_episode(ep, clean)
    assert _kinds(ep) == {"events_sorted": ("events.csv", 4, 4)}   # 4 rows change place
    with pytest.raises(DataFileError, match=r"events\.csv:4: column 'timestamp': timestamps "
                       r"must not decrease \(1002000 after 1009950\)"):
        load_recording(folder, strict=True)


def test_a_release_stamped_before_its_grasp_is_lifted_to_it(folder, clean):
    # release 4 (line 4) stamped at 1.5 s, before grasp 4 at 2 s: the file's order agrees
    # with the states, the time order does not
    _set_stamp(folder, 4, MS[30])
    ep = load_recording(folder)
    assert _kinds(ep) == {"events_retimed": ("events.csv", 1, 4)}
    np.testing.assert_allclose(ep.event_t, clean.event_t)              # both grasps scored
    placed = np.flatnonzero((ep.object_index == 4) & np.isfinite(ep.object_xy[:, 0]))
    np.testing.assert_allclose(ep.object_t[placed], [0.0, 2.0])         # placed at the grasp


def test_a_grasp_with_a_stale_stamp_keeps_its_place_but_is_not_scored(folder, clean):
    _set_stamp(folder, 5, MS[40])                 # grasp 13 stamped like grasp 4
    ep = load_recording(folder)
    assert _kinds(ep) == {"events_retimed": ("events.csv", 1, 5)}
    assert ep.event_object.tolist() == [4]
    held = np.flatnonzero((ep.object_index == 13) & np.isnan(ep.object_xy[:, 0]))
    np.testing.assert_allclose(ep.object_t[held], [3.0])   # in the hand from release 4's time


def test_a_start_stamped_after_the_first_grasp_and_release_is_lowered(folder, clean):
    _set_stamp(folder, 2, MS[70])
    ep = load_recording(folder)
    assert _kinds(ep) == {"events_retimed": ("events.csv", 1, 2)}
    np.testing.assert_allclose(ep.event_t, [0.0, 3.0])     # t0 is grasp 4's time now
    assert ep.event_object.tolist() == [4, 13]


def test_retime_moves_the_fewest_stamps():
    np.testing.assert_array_equal(retime(np.array([0, 40, 30, 50])), [0, 40, 40, 50])
    np.testing.assert_array_equal(retime(np.array([70, 40, 60, 100])), [40, 40, 60, 100])
    np.testing.assert_array_equal(retime(np.array([50, 40, 60])), [50, 50, 60])    # tie: lift


def test_events_out_of_order_that_no_order_explains_skip_the_recording(folder):
    _set_stamp(folder, 4, MS[30])

    def hold_13_too(lines):
        header = lines[0].split(",")
        cells = lines[3].split(",")
        cells[header.index("13_holding")] = "1"
        lines[3] = ",".join(cells)
        return lines
    _edit(folder / "states.csv", hold_13_too)
    with pytest.raises(DataFileError, match=r"events\.csv:4: column 'timestamp': timestamps must "
                       r"not decrease \(1001500 after 1002000\), and neither the file's order nor "
                       r"the time order agrees with states.csv's holding columns"):
        load_recording(folder)


def test_a_copied_event_row_is_dropped_so_the_states_match(folder, clean):
    _edit(folder / "events.csv", lambda lines: lines[:3] + [lines[2]] + lines[3:])
    ep = load_recording(folder)
    _same_episode(ep, clean)
    assert _kinds(ep) == {"duplicate_rows_dropped": ("events.csv", 1, 4)}
    _edit(folder / "states.csv", lambda lines: lines[:-1])             # and a row missing
    with pytest.raises(DataFileError, match=r"states\.csv: expected one row per event but "
                       r"'end' \(5\), got 4"):
        load_recording(folder)


def test_an_outline_off_by_one_corner_is_completed_two_are_unclear(folder, clean):
    def move(column, value):
        def edit(lines):
            header = lines[0].split(",")
            cells = lines[1].split(",")
            cells[header.index(column)] = value
            lines[1] = ",".join(cells)
            return lines
        return edit
    _edit(folder / "states.csv", move("7_x3", "0.2"))
    ep = load_recording(folder)
    _same_episode(ep, clean)
    assert _kinds(ep) == {"outline_completed": ("states.csv", 1, 2)}
    _edit(folder / "states.csv", move("7_y2", "0.9"))
    with pytest.raises(DataFileError, match=r"states\.csv:2: column '7_x0': block 7's corners "
                       r"are not a rectangle"):
        load_recording(folder)
    square = np.array([[0, 0], [3.2, 0], [3.2, 3.2], [1.0, 3.2]])
    np.testing.assert_allclose(complete_rectangle(square)[3], [0, 3.2])
    assert complete_rectangle(np.array([[0, 0], [5.0, 0], [5.0, 5.0], [1.0, 5.0]])) is None


def test_the_import_lists_repairs_by_kind_and_records_them_per_episode(tmp_path, capsys):
    src = tmp_path / "src"
    write_recording(src / "participants" / "P1" / "car" / "table")
    write_recording(src / "participants" / "R1" / "car" / "table",
                    pupil_rows=[f"{t},3,0" for t in MS])
    _set_stamp(src / "participants" / "R1" / "car" / "table", 4, MS[30])
    write_setup(src, {"P1": HEAD_MOUNTED, "R1": REMOTE})
    assert main(["import", "gaipat", str(src), "--out", str(tmp_path / "out")]) == 0
    assert capsys.readouterr().out == (
        f"2 episodes of 2 participants, 4 events -> {tmp_path / 'out'} (head_mounted 1 of 1, "
        "remote 1 of 1)\n"
        "repaired 1 recordings, by kind:\n"
        "  confidence_rescaled: 200 rows in 1 recordings\n"
        "  events_retimed: 1 rows in 1 recordings\n"
        "skipped 0 recordings\n")
    meta = json.loads((tmp_path / "out" / "R1_car" / "episode.json").read_text())
    assert meta["configuration"] == REMOTE and meta["repairs"] == [
        {"kind": "confidence_rescaled", "file": "pupil_info.csv", "rows": 200, "line": 2},
        {"kind": "events_retimed", "file": "events.csv", "rows": 1, "line": 4}]
    assert "repairs" not in json.loads((tmp_path / "out" / "P1_car" / "episode.json").read_text())
    # --strict stops at the first defect (the remote scale is no defect)
    assert main(["import", "gaipat", str(src), "--out", str(tmp_path / "strict"),
                 "--strict"]) == 2
    assert "events.csv:4: column 'timestamp': timestamps must not decrease" in (
        capsys.readouterr().err)


@pytest.mark.parametrize("break_it, message", [
    (lambda src: (src / "setup" / "participants.csv").unlink(),
     r"setup/participants\.csv: missing: the dataset's setup/ names each participant's"),
    (lambda src: write_setup(src, {"P2": HEAD_MOUNTED}),
     r"setup/participants\.csv: column 'id': no participant P1 \(participants/P1/ has "
     r"recordings\): not an ID of this study"),
    (lambda src: _edit(src / "participants" / "P1" / "car" / "table" / "gazepoints.csv",
                       lambda lines: [lines[0]] + [f"{(1_000_000 + 50 * k) / 1000},0.1,0.2"
                                                   for k in range(len(lines) - 1)]),
     r"gazepoints\.csv: column 'timestamp': timestamps in seconds\? consecutive samples are a "
     r"median 0\.05 apart, but GAIPAT's timestamps are in ms"),
    (lambda src: [_set_stamp(src / "participants" / "P1" / "car" / "table", line, 1000 + line)
                  for line in range(2, 8)],
     r"events\.csv: column 'timestamp': timestamps in seconds\? the events span 5 from first "
     r"to last"),
])
def test_data_that_cannot_be_anything_stops_the_import(tmp_path, capsys, break_it, message):
    src = tmp_path / "src"
    write_recording(src / "participants" / "P1" / "car" / "table")
    write_recording(src / "participants" / "P3" / "car" / "table")
    write_setup(src, {"P1": HEAD_MOUNTED, "P3": HEAD_MOUNTED})
    break_it(src)
    assert main(["import", "gaipat", str(src), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and err.startswith("drake-sa: error: ")
    assert pytest.importorskip("re").search(message, err), err


def test_a_dataset_error_is_a_data_file_error():
    assert issubclass(DatasetError, DataFileError)


@pytest.mark.skipif(not GAIPAT.is_dir(), reason=f"the GAIPAT dataset is not at {GAIPAT}")
def test_every_recording_of_both_configurations_imports(tmp_path, capsys):
    """All 25 participants: the 21 head-mounted ones as before, and every recording of the 4
    remote ones repaired (none skipped)."""
    assert main(["import", "gaipat", str(GAIPAT), "--out", str(tmp_path / "out")]) == 0
    out = capsys.readouterr().out
    assert out.startswith(f"146 episodes of 25 participants, 1272 events -> {tmp_path / 'out'} "
                          "(head_mounted 125 of 21, remote 21 of 4)\n")
    assert out.endswith("  confidence_rescaled: 81560 rows in 21 recordings\n"
                        "  duplicate_rows_dropped: 8 rows in 4 recordings\n"
                        "  events_retimed: 2 rows in 2 recordings\n"
                        "  empty_duplicates_dropped: 2 rows in 1 recordings\n"
                        "  outline_completed: 1 rows in 1 recordings\n"
                        "skipped 0 recordings\n")
    remote = [json.loads(p.read_text()) for p in sorted((tmp_path / "out").glob("*/episode.json"))]
    remote = [m for m in remote if m["configuration"] == REMOTE]
    assert sorted({m["participant"] for m in remote}) == ["10383544", "48302448", "71095083",
                                                          "87891249"]
    assert all("confidence_rescaled" in {r["kind"] for r in m["repairs"]} for m in remote)
