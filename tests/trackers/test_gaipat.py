"""The GAIPAT importer on small synthetic recordings, and once on the real dataset if present."""

from __future__ import annotations

import json
import logging
import re
from pathlib import Path

import numpy as np
import pytest

from drake_sa.cli import main
from drake_sa.errors import DataFileError
from drake_sa.trackers.episodes import read_episode, write_episode
from drake_sa.trackers.gaipat import (
    HEAD_MOUNTED,
    combine_confidence,
    is_rectangle,
    load_dataset,
    load_recording,
    match_confidence,
    participant_setups,
)
from tests.support import SHARED_DATA

GAIPAT = SHARED_DATA / "gaipat"
CELL = (1 / 24, 1 / 12)                        # 3.1667 cm x 3.1667 cm


def _start_corners() -> np.ndarray:
    """Relative corners (24, 4, 2): blocks 0..11 on a left stock grid, 12..22 on a right one,
    23 pre-placed in the middle (x 0.5, y 0.4)."""
    w, h = CELL
    corners = np.zeros((24, 4, 2))
    for b in range(24):
        col, row = b % 3, (b // 3) % 4
        x0, y0 = 2 * col * w + (0.0 if b < 12 else 0.79), row * h
        if b == 23:
            x0, y0 = 0.5, 0.4
        corners[b] = [[x0, y0], [x0 + w, y0], [x0 + w, y0 + h], [x0, y0 + h]]
    return corners


DEFAULT_EVENTS = [(0, "start", "nan"), (40, "grasp", "4"), (60, "release", "4"),
                  (100, "grasp", "13"), (120, "release", "13"), (199, "end", "nan")]


def write_recording(folder: Path, gaze_rows=None, pupil_rows=None, events=None,
                    edit_states=None) -> Path:
    """A valid recording at 20 Hz from t = 1000 s: gaze x = 0.05 + 0.001 k, y = 0.3 (every third
    sample nan); confidences right 0.9, left 0.7 (nan every fifth); grasp 4 at 2 s, released into
    the assembly at 3 s, grasp 13 at 5 s, released at 6 s, end at 9.95 s."""
    folder.mkdir(parents=True, exist_ok=True)
    ms = 1_000_000 + 50 * np.arange(200)
    if gaze_rows is None:
        gaze_rows = [f"{t},nan,nan" if k % 3 == 0 else f"{t},{0.05 + 0.001 * k:.4f},0.3"
                     for k, t in enumerate(ms)]
    (folder / "gazepoints.csv").write_text("timestamp,x,y\n" + "\n".join(gaze_rows) + "\n")
    if pupil_rows is None:
        pupil_rows = [f"{t},0.9,{'nan' if k % 5 == 0 else '0.7'}" for k, t in enumerate(ms)]
    (folder / "pupil_info.csv").write_text("timestamp,confidence_right,confidence_left\n"
                                           + "\n".join(pupil_rows) + "\n")
    events = [(ms[k], kind, b) for k, kind, b in (events or DEFAULT_EVENTS)]
    (folder / "events.csv").write_text("timestamp,event,block_id\n"
                                       + "".join(f"{a},{b},{c}\n" for a, b, c in events))
    start = _start_corners()
    state, holding = start.copy(), np.zeros(24, dtype=int)
    header = ["timestamp"]
    for b in range(24):
        header += [f"{b}_{a}{i}" for i in range(4) for a in "xy"] + [f"{b}_level", f"{b}_holding"]
    rows = []
    for t, kind, block in events[:-1]:
        if kind == "grasp" and 0 <= int(block) < 24:
            holding[int(block)] = 1
        elif kind == "release":
            b = int(block)
            holding[b] = 0
            state[b] = start[23] + [0.05 * (b % 3), 0.0]             # into the assembly
        cells = [str(t)]
        for b in range(24):
            cells += [repr(float(v)) for v in state[b].reshape(-1)] + ["0", str(holding[b])]
        rows.append(cells)
    if edit_states is not None:
        edit_states(header, rows)
    (folder / "states.csv").write_text(",".join(header) + "\n"
                                       + "".join(",".join(r) + "\n" for r in rows))
    return folder


@pytest.fixture
def recording(tmp_path: Path) -> Path:
    return write_recording(tmp_path / "P1" / "car" / "table")


def test_a_recording_follows_the_rules(recording):
    ep = load_recording(recording)
    assert ep.units == "cm" and ep.name == "P1_car"
    assert ep.metadata["participant"] == "P1" and ep.metadata["recording"] == "P1/car"
    np.testing.assert_allclose(ep.event_t, [2.0, 5.0])
    assert ep.event_object.tolist() == [4, 13]
    # the stock just before each grasp: all but the pre-placed 23; then also not 4 (placed)
    assert ep.event_candidates[0] == tuple(range(23))
    assert ep.event_candidates[1] == tuple(b for b in range(23) if b != 4)
    # gaze in cm on the table: sample 1 is x = 0.051 * 76 = 3.876, y = 0.3 * 38 = 11.4
    np.testing.assert_allclose(ep.gaze_xy[1], [3.876, 11.4])
    assert np.all(np.isnan(ep.gaze_xy[0]))
    np.testing.assert_allclose(ep.gaze_t[:2], [0.0, 0.05])
    # both eyes >= 0.6: (0.9 + 0.7) / 2; left eye nan (sample 5): the right eye's 0.9
    np.testing.assert_allclose(ep.gaze_confidence[[1, 5]], [0.8, 0.9])
    # block 4: its slot (column 1, row 1: centre 2 * 3.1667 + 1.5833 = 7.917 cm, 4.75 cm), in the
    # hand, then placed
    pos = ep.positions_at(np.array([1.0, 2.5, 3.5]))[:, 4]
    np.testing.assert_allclose(pos[0], [7.916666666666667, 4.75])
    assert np.all(np.isnan(pos[1]))
    np.testing.assert_allclose(pos[2], [(0.5 + 0.05 + 1 / 48) * 76, (0.4 + 1 / 24) * 38])
    # 24 rows at t = 0, then two rows (held, placed) for each of the two grasped blocks
    assert ep.object_t.size == 28 and ep.object_corners.shape == (28, 4, 2)
    np.testing.assert_allclose(ep.object_corners.mean(axis=1)[:24], ep.object_xy[:24])


def test_the_episode_folder_round_trips(recording, tmp_path):
    ep = load_recording(recording)
    back = read_episode(write_episode(ep, tmp_path / "out" / ep.name))
    for field in ("gaze_t", "gaze_xy", "gaze_confidence", "object_t", "object_index",
                  "object_xy", "object_corners", "event_t", "event_object"):
        np.testing.assert_array_equal(getattr(back, field), getattr(ep, field), err_msg=field)
    assert back.event_candidates == ep.event_candidates and back.objects == ep.objects
    assert back.metadata == ep.metadata and back.participant == "P1" and back.units == "cm"


def test_a_re_grasp_of_a_placed_block_is_not_an_event(tmp_path):
    events = DEFAULT_EVENTS[:3] + [(80, "grasp", "4"), (90, "release", "4")] + DEFAULT_EVENTS[3:]
    ep = load_recording(write_recording(tmp_path / "P2" / "tb" / "table", events=events))
    assert ep.event_object.tolist() == [4, 13]


def test_a_release_of_a_block_never_grasped_names_its_line(tmp_path):
    # DEFAULT_EVENTS with a release of block 9 that no grasp took, on events.csv's line 5.
    events = DEFAULT_EVENTS[:3] + [(70, "release", "9")] + DEFAULT_EVENTS[3:]
    with pytest.raises(DataFileError, match=r"events\.csv:5: column 'block_id': a release of "
                                            r"block 9, which no grasp before it took"):
        load_recording(write_recording(tmp_path / "P2" / "tb" / "table", events=events))


def test_confidence_rules_hand_checked():
    c = combine_confidence(np.array([0.9, 0.9, 0.5, np.nan, 0.3]),
                           np.array([0.7, np.nan, 0.4, np.nan, 0.65]))
    np.testing.assert_allclose(c, [0.8, 0.9, 0.5, np.nan, 0.65])
    # gaze at 0, 10, 20 ms; pupil rows at 0, 14, 40: 10 → 14 (|4| <= 5), 20 → none within 5
    np.testing.assert_allclose(match_confidence(np.array([0.0, 10, 20]), np.array([0.0, 14, 40]),
                                                np.array([0.1, 0.2, 0.3])), [0.1, 0.2, np.nan])


def test_is_rectangle():
    square = np.array([[0, 0], [2, 0], [2, 1], [0, 1.0]])
    skew = np.array([[0, 0], [2, 0], [2.5, 1], [0.5, 1.0]])
    assert is_rectangle(np.stack([square, skew])).tolist() == [True, False]


def _set(row: int, column: str, value: str):
    def edit(header, rows):
        rows[row][header.index(column)] = value
    return edit


@pytest.mark.parametrize("kwargs, file, line, column, message", [
    (dict(gaze_rows=["1000000,0.1,0.2", "1000050,abc,0.2"]), "gazepoints.csv", 3, "x",
     "expected a number, got 'abc'"),
    (dict(gaze_rows=["1000050,0.1,0.2", "1000000,0.1,0.2"]), "gazepoints.csv", 3, "timestamp",
     "timestamps must increase"),
    (dict(gaze_rows=["1000000,0.1,nan"]), "gazepoints.csv", 2, "y", "both be numbers or both"),
    (dict(pupil_rows=["1000000,0.9,0.7", "1000050,1.2,0.7"]), "pupil_info.csv", 3,
     "confidence_right", "confidence must be in [0, 1], got 1.2"),
    (dict(events=[(0, "start", "nan"), (40, "grasp", "30"), (199, "end", "nan")]), "events.csv", 3,
     "block_id", "a grasp needs a block id 0..23, got '30'"),
    (dict(events=[(0, "start", "nan"), (40, "jump", "3"), (199, "end", "nan")]), "events.csv", 3,
     "event", "expected one of start, grasp, release, end, got 'jump'"),
    (dict(events=[(0, "start", "nan"), (40, "grasp", "3")]), "events.csv", 3, "event",
     "the last event must be 'end'"),
    (dict(edit_states=_set(1, "timestamp", "5")), "states.csv", 3, "timestamp",
     "expected the timestamp of events.csv line 3 (1002000), got 5"),
    (dict(edit_states=_set(0, "7_x1", "0.9")), "states.csv", 2, "7_x0",
     "block 7's corners are not a rectangle"),
    (dict(edit_states=_set(2, "3_holding", "2")), "states.csv", 4, "3_holding",
     "expected 0 or 1, got '2'"),
    (dict(edit_states=_set(0, "3_level", "-1")), "states.csv", 2, "3_level",
     "expected a whole number >= 0, got '-1'"),
])
def test_malformed_input_names_file_line_and_column(tmp_path, kwargs, file, line, column, message):
    """Strict: the first defect, repairable or not, is the error."""
    folder = write_recording(tmp_path / "P1" / "car" / "table", **kwargs)
    with pytest.raises(DataFileError) as err:
        load_recording(folder, strict=True)
    assert (err.value.path.name, err.value.line, err.value.column) == (file, line, column)
    assert message in str(err.value)
    assert str(err.value).startswith(f"{folder / file}:{line}: column '{column}': ")


def test_a_missing_column_is_named(tmp_path):
    folder = write_recording(tmp_path / "P1" / "car" / "table")
    (folder / "pupil_info.csv").write_text("timestamp,confidence_right\n1000000,0.9\n")
    with pytest.raises(DataFileError, match=r"pupil_info\.csv:1: column 'confidence_left': "
                       r"missing column"):
        load_recording(folder)


def test_episode_json_keeps_known_keys_warns_on_unknown_and_rejects_wrong_types(
        recording, tmp_path, caplog):
    folder = write_episode(load_recording(recording), tmp_path / "ep")
    meta = json.loads((folder / "episode.json").read_text())
    (folder / "episode.json").write_text(json.dumps({**meta, "colour": "blue"}))
    with caplog.at_level(logging.WARNING):
        ep = read_episode(folder)
    assert ep.metadata["source"] == "GAIPAT" and "colour" not in ep.metadata
    assert re.search(r"unknown key 'colour' ignored", caplog.text)
    (folder / "episode.json").write_text(json.dumps({**meta, "participant": 7}))
    with pytest.raises(DataFileError, match=r"episode\.json: column 'participant': expected text"):
        read_episode(folder)


def test_an_outline_needs_all_eight_corner_columns(recording, tmp_path):
    folder = write_episode(load_recording(recording), tmp_path / "ep")
    lines = (folder / "objects.csv").read_text().splitlines()
    cut = [",".join(line.split(",")[:-1]) for line in lines]          # drop y3
    (folder / "objects.csv").write_text("\n".join(cut) + "\n")
    with pytest.raises(DataFileError, match=r"objects\.csv:1: column 'y3': an outline needs all"):
        read_episode(folder)


def write_setup(src: Path, setups: dict[str, str]) -> Path:
    """The dataset's setup/participants.csv listing these participants' configurations."""
    (src / "setup").mkdir(parents=True, exist_ok=True)
    path = src / "setup" / "participants.csv"
    path.write_text("id,setup\n" + "".join(f"{p},{s}\n" for p, s in setups.items()))
    return path


def test_import_command_writes_the_chosen_participants(tmp_path, capsys):
    write_recording(tmp_path / "src" / "participants" / "P1" / "car" / "table")
    write_recording(tmp_path / "src" / "participants" / "P2" / "car" / "table")
    write_setup(tmp_path / "src", {"P1": HEAD_MOUNTED, "P2": HEAD_MOUNTED})
    assert main(["import", "gaipat", str(tmp_path / "src"), "--out", str(tmp_path / "out"),
                 "--participants", "P2"]) == 0
    assert [p.name for p in (tmp_path / "out").iterdir()] == ["P2_car"]
    assert "1 episodes of 1 participants, 2 events" in capsys.readouterr().out
    assert main(["import", "gaipat", str(tmp_path / "src"), "--out", str(tmp_path / "out"),
                 "--participants", "P9"]) == 2


@pytest.mark.skipif(not GAIPAT.is_dir(), reason=f"the GAIPAT dataset is not at {GAIPAT}")
def test_the_real_dataset():
    setups = participant_setups(GAIPAT)  # the whole study's, not only the ones here
    here = {f.name for f in (GAIPAT / "participants").iterdir()}
    assert sorted(p for p in here if setups[p] == "remote") == [
        "10383544", "48302448", "71095083", "87891249"]
    episodes = load_dataset(GAIPAT, setup=HEAD_MOUNTED)
    assert len(episodes) == 125
    assert len({ep.participant for ep in episodes}) == 21
    assert sum(ep.num_events for ep in episodes) == 1087
    sizes = np.array([len(c) for ep in episodes for c in ep.event_candidates])
    assert sizes.min() == 12 and sizes.max() == 23
    for ep in episodes:
        for e in range(ep.num_events):
            assert ep.event_object[e] in ep.event_candidates[e]


def test_an_out_path_that_is_a_file_is_refused_before_reading(tmp_path, capsys):
    taken = tmp_path / "out.txt"
    taken.write_text("")
    assert main(["import", "gaipat", str(tmp_path / "no-such-dataset"), "--out",
                 str(taken / "episodes")]) == 2
    assert capsys.readouterr().err.strip() == (f"drake-sa: error: --out {taken / 'episodes'}: "
                                               f"{taken} is a file, not a folder")


def test_a_byte_order_mark_in_a_recording_changes_nothing(recording, tmp_path):
    plain = load_recording(recording)
    for name in ("gazepoints.csv", "pupil_info.csv", "events.csv", "states.csv"):
        path = recording / name
        path.write_text(path.read_text(), encoding="utf-8-sig")
    bom = load_recording(recording)
    np.testing.assert_array_equal(bom.gaze_xy, plain.gaze_xy)
    np.testing.assert_array_equal(bom.gaze_confidence, plain.gaze_confidence)
    assert bom.event_candidates == plain.event_candidates


def test_only_the_asked_configuration_is_read(tmp_path):
    for person in ("P1", "P2"):
        write_recording(tmp_path / "participants" / person / "car" / "table")
    (tmp_path / "setup").mkdir()
    listing = tmp_path / "setup" / "participants.csv"
    listing.write_text("id,setup\nP1,head_mounted\nP2,remote\n")
    assert participant_setups(tmp_path) == {"P1": "head_mounted", "P2": "remote"}
    assert [ep.participant for ep in load_dataset(tmp_path, setup=HEAD_MOUNTED)] == ["P1"]
    assert [ep.participant for ep in load_dataset(tmp_path, setup="remote")] == ["P2"]
    assert len(load_dataset(tmp_path)) == 2
    with pytest.raises(ValueError, match="setup must be one of head_mounted, remote, got 'glasses'"):
        load_dataset(tmp_path, setup="glasses")
    listing.write_text("id,setup\nP1,head_mounted\nP2,desk\n")
    with pytest.raises(DataFileError, match=r"participants.csv:3: column 'setup': must be one of "
                       r"head_mounted, remote, got 'desk'"):
        participant_setups(tmp_path)
    listing.unlink()
    with pytest.raises(DataFileError, match="participants.csv: missing"):
        load_dataset(tmp_path, setup=HEAD_MOUNTED)


def test_import_skips_a_recording_it_cannot_read_and_says_why(tmp_path, capsys):
    src = tmp_path / "src"
    write_recording(src / "participants" / "P1" / "car" / "table")
    # P2's glasses report confidence 3, off Pupil's 0-1 scale: not clear, so skipped.
    ms = 1_000_000 + 50 * np.arange(200)
    write_recording(src / "participants" / "P2" / "car" / "table",
                    pupil_rows=[f"{t},3,2" for t in ms])
    write_setup(src, {"P1": HEAD_MOUNTED, "P2": HEAD_MOUNTED})
    assert main(["import", "gaipat", str(src), "--out", str(tmp_path / "out")]) == 0
    captured = capsys.readouterr()
    assert [p.name for p in (tmp_path / "out").iterdir()] == ["P1_car"]
    assert "1 episodes of 1 participants, 2 events" in captured.out
    assert (f"skipped 1 recordings (the reason of each above):\n  "
            f"{src / 'participants' / 'P2' / 'car' / 'table'}\n") in captured.out
    assert (f"skipped {src / 'participants' / 'P2' / 'car' / 'table'}: " in captured.err
            and "pupil_info.csv:2: column 'confidence_right': confidence must be in [0, 1], "
                "got 3" in captured.err)
    # --strict stops at it; an import of nothing readable fails.
    assert main(["import", "gaipat", str(src), "--out", str(tmp_path / "strict"),
                 "--strict"]) == 2
    assert "pupil_info.csv:2" in capsys.readouterr().err
    assert main(["import", "gaipat", str(src), "--out", str(tmp_path / "none"),
                 "--participants", "P2"]) == 2
    assert "none of its 1 recordings could be read" in capsys.readouterr().err
    # --setup keeps one configuration (setup/participants.csv).
    write_setup(src, {"P1": HEAD_MOUNTED, "P2": "remote"})
    assert main(["import", "gaipat", str(src), "--out", str(tmp_path / "hm"),
                 "--setup", "head_mounted"]) == 0
    captured = capsys.readouterr()
    assert "skipped 0 recordings" in captured.out and "skipped" not in captured.err
    assert [p.name for p in (tmp_path / "hm").iterdir()] == ["P1_car"]


def test_a_missing_or_wrong_dataset_folder_says_so(tmp_path, capsys):
    out = str(tmp_path / "out")
    assert main(["import", "gaipat", str(tmp_path / "nowhere"), "--out", out]) == 2
    assert capsys.readouterr().err.strip().endswith(f"{tmp_path / 'nowhere'}: no such folder")
    (tmp_path / "a_file").write_text("")
    assert main(["import", "gaipat", str(tmp_path / "a_file"), "--out", out]) == 2
    assert "is a file, not the dataset's folder" in capsys.readouterr().err
    (tmp_path / "empty").mkdir()
    assert main(["import", "gaipat", str(tmp_path / "empty"), "--out", out]) == 2
    assert "has no participants/ folder: not a GAIPAT dataset" in capsys.readouterr().err
    (tmp_path / "empty" / "participants").mkdir()
    assert main(["import", "gaipat", str(tmp_path / "empty"), "--out", out]) == 2
    assert "no */*/table recordings" in capsys.readouterr().err
