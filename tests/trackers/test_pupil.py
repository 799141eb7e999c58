"""Tests of the Pupil Core readers (drake_sa.trackers.pupil) on the real export sample and synthetic files."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from drake_sa.trackers.pupil import (
    DataFileError,
    iter_world_frames,
    marker_id,
    normalized_to_pixels,
    read_blinks,
    read_fixations,
    read_gaze_positions,
    read_info,
    read_marker_detections,
    read_surface_gaze,
    read_world_timestamps,
    surface_name,
    world_video_size,
)
from tests.support import SHARED_DATA

SAMPLE = SHARED_DATA / "pupil_core_export_sample"

needs_sample = pytest.mark.skipif(
    not (SAMPLE / "gaze_positions.csv").exists(),
    reason=f"the Pupil Core export sample is not at {SAMPLE} (it is not part of the repository)")


def _raw_rows(name: str) -> tuple[list[str], list[list[str]]]:
    with (SAMPLE / name).open(newline="") as f:
        rows = list(csv.reader(f))
    return rows[0], rows[1:]


def _write_rows(path: Path, header: list[str], rows: list[list[str]]) -> Path:
    with path.open("w", newline="") as f:
        csv.writer(f).writerows([header] + rows)
    return path


# ---------------------------------------------------------------------------------------------
# The real sample
# ---------------------------------------------------------------------------------------------

@needs_sample
def test_sample_gaze_counts_and_confidence_filter():
    everything = read_gaze_positions(SAMPLE / "gaze_positions.csv", min_confidence=0.0)
    confident = read_gaze_positions(SAMPLE / "gaze_positions.csv")
    assert len(everything) == 2054
    assert len(confident) == 1613  # confidence >= 0.6, as Pupil's own tools
    header, rows = _raw_rows("gaze_positions.csv")
    c = header.index("confidence")
    assert sum(float(r[c]) >= 0.6 for r in rows) == 1613
    assert np.all(confident.confidence >= 0.6)
    assert np.all(np.diff(everything.timestamp) >= 0)


@needs_sample
def test_sample_gaze_known_rows_and_pixel_flip():
    gaze = read_gaze_positions(SAMPLE / "gaze_positions.csv", min_confidence=0.0)
    # Line 2 (first data row): 329367.897894, 417, 0.98005..., 0.501013401785833, 0.48943624382641693
    assert gaze.lines[0] == 2
    assert gaze.timestamp[0] == pytest.approx(329367.897894)
    assert gaze.world_index[0] == 417
    assert gaze.confidence[0] == pytest.approx(0.9800581474643524)
    np.testing.assert_allclose(gaze.norm_pos[0], [0.501013401785833, 0.48943624382641693])
    np.testing.assert_allclose(gaze.gaze_point_3d[0], [-2.9948113387549924, -0.9121150791401673,
                                                       133.25728783909278])
    # Bottom-left origin: y_px = (1 - y)·H.
    np.testing.assert_allclose(gaze.pixels(1280, 720)[0],
                               [0.501013401785833 * 1280, (1 - 0.48943624382641693) * 720])
    # Line 1001: 329371.25977500004, 517, conf 0.99923..., 0.49031931256383976, 0.46171530309509645
    k = int(np.flatnonzero(gaze.lines == 1001)[0])
    assert gaze.world_index[k] == 517
    np.testing.assert_allclose(gaze.norm_pos[k], [0.49031931256383976, 0.46171530309509645])
    # The last row (line 2055) has confidence 0.4076: dropped at the default threshold.
    assert gaze.lines[-1] == 2055 and gaze.confidence[-1] == pytest.approx(0.40758491124924684)
    assert 2055 not in read_gaze_positions(SAMPLE / "gaze_positions.csv").lines


@needs_sample
def test_sample_fixations_and_blinks():
    fixations = read_fixations(SAMPLE / "fixations.csv", min_confidence=0.0)
    assert len(fixations) == 36
    assert fixations.id[0] == 65 and fixations.start_frame_index[0] == 417
    assert fixations.duration_s[0] == pytest.approx(0.2027644999907352)  # 202.76 ms
    np.testing.assert_allclose(fixations.norm_pos[0], [0.5006076206214289, 0.489283007793768])
    assert fixations.dispersion_deg[0] == pytest.approx(1.3250615347918457)
    blinks = read_blinks(SAMPLE / "blinks.csv")
    assert len(blinks) == 3
    assert blinks.id[0] == 5 and blinks.index[0] == 442
    assert blinks.start_timestamp[0] == pytest.approx(329368.551824)
    assert blinks.end_timestamp[0] == pytest.approx(329368.927313)
    assert blinks.contains(np.array([329368.7, 329368.0])).tolist() == [True, False]


@needs_sample
def test_old_column_names(tmp_path):
    header, rows = _raw_rows("gaze_positions.csv")
    old = ["timestamp" if h == "gaze_timestamp" else "index" if h == "world_index" else h
           for h in header]
    path = _write_rows(tmp_path / "gaze_positions.csv", old, rows[:50])
    new = read_gaze_positions(SAMPLE / "gaze_positions.csv", 0.0)
    gaze = read_gaze_positions(path, 0.0)
    np.testing.assert_array_equal(gaze.timestamp, new.timestamp[:50])
    np.testing.assert_array_equal(gaze.world_index, new.world_index[:50])


# ---------------------------------------------------------------------------------------------
# Malformed copies
# ---------------------------------------------------------------------------------------------

@needs_sample
def test_truncated_row(tmp_path):
    header, rows = _raw_rows("gaze_positions.csv")
    rows = [list(r) for r in rows[:20]]
    rows[8] = rows[8][:3]  # line 10 ends after the confidence
    path = _write_rows(tmp_path / "gaze_positions.csv", header, rows)
    with pytest.raises(DataFileError, match=r"gaze_positions\.csv:10: column 'norm_pos_x': "
                       r"truncated row: 3 of 21 cells"):
        read_gaze_positions(path)


@needs_sample
def test_text_in_number_column(tmp_path):
    header, rows = _raw_rows("gaze_positions.csv")
    rows = [list(r) for r in rows[:20]]
    rows[3][header.index("confidence")] = "high"  # line 5
    path = _write_rows(tmp_path / "gaze_positions.csv", header, rows)
    with pytest.raises(DataFileError) as info:
        read_gaze_positions(path)
    assert str(info.value) == (f"{path}:5: column 'confidence': expected a number, got 'high'")
    assert (info.value.line, info.value.column) == (5, "confidence")


@needs_sample
def test_missing_column(tmp_path):
    header, rows = _raw_rows("fixations.csv")
    j = header.index("norm_pos_y")
    path = _write_rows(tmp_path / "fixations.csv", header[:j] + header[j + 1:],
                       [r[:j] + r[j + 1:] for r in rows])
    with pytest.raises(DataFileError, match=r"fixations\.csv:1: column 'norm_pos_y': missing column"):
        read_fixations(path)


def test_unreadable_file(tmp_path):
    with pytest.raises(DataFileError, match="cannot read the file"):
        read_blinks(tmp_path / "blinks.csv")


# ---------------------------------------------------------------------------------------------
# Surface tracker, world timestamps, info.player.json, video
# ---------------------------------------------------------------------------------------------

def test_surface_gaze(tmp_path):
    header = ["world_timestamp", "world_index", "gaze_timestamp", "x_norm", "y_norm", "x_scaled",
              "y_scaled", "on_surf", "confidence"]
    rows = [["10.0", "0", "10.01", "0.25", "0.75", "10.0", "30.0", "True", "0.9"],
            ["10.0", "0", "10.02", "1.5", "0.5", "60.0", "20.0", "False", "0.95"],
            ["10.03", "1", "10.04", "0.5", "0.5", "20.0", "20.0", "True", "0.3"]]
    path = _write_rows(tmp_path / "gaze_positions_on_surface_table.csv", header, rows)
    assert surface_name(path) == "table"
    gaze = read_surface_gaze(path)
    assert gaze.name == "table" and len(gaze) == 2
    assert gaze.on_surface.tolist() == [True, False]
    np.testing.assert_allclose(gaze.scaled[0], [10.0, 30.0])
    assert len(read_surface_gaze(path, on_surface_only=True)) == 1
    old = ["world_frame_idx" if h == "world_index" else "on_srf" if h == "on_surf" else h
           for h in header]
    assert len(read_surface_gaze(_write_rows(tmp_path / "old.csv", old, rows), 0.0)) == 3
    rows[1][7] = "maybe"
    with pytest.raises(DataFileError, match=r":3: column 'on_surf': expected True or False"):
        read_surface_gaze(_write_rows(path, header, rows))


def test_marker_detections(tmp_path):
    header = ["world_index", "marker_uid"] + [f"corner_{c}_{a}" for c in range(4) for a in "xy"]
    rows = [["3", "apriltag_v3:tag36h11:7", "10", "20", "30", "20", "30", "40", "10", "40"],
            ["4", "apriltag_v3:tag36h11:12", "0", "0", "2", "0", "2", "2", "0", "2"]]
    det = read_marker_detections(_write_rows(tmp_path / "marker_detections.csv", header, rows))
    assert det.world_index.tolist() == [3, 4]
    assert det.marker_ids.tolist() == [7, 12]
    np.testing.assert_allclose(det.centres, [[20, 30], [1, 1]])
    assert marker_id("apriltag_v3:tag36h11:7") == 7 and marker_id("nonsense") is None


def test_world_timestamps_and_info(tmp_path):
    np.save(tmp_path / "world_timestamps.npy", np.array([1.0, 1.5, 2.0]))
    np.testing.assert_array_equal(read_world_timestamps(tmp_path / "world_timestamps.npy"),
                                  [1.0, 1.5, 2.0])
    np.save(tmp_path / "bad.npy", np.zeros((2, 2)))
    with pytest.raises(DataFileError, match="1-D array"):
        read_world_timestamps(tmp_path / "bad.npy")
    info_path = tmp_path / "info.player.json"
    info_path.write_text(json.dumps({"start_time_system_s": 1_600_000_000.5,
                                     "start_time_synced_s": 1000.25, "duration_s": 12.0,
                                     "recording_name": "r1"}, indent=2))
    info = read_info(info_path)
    assert info.pupil_to_unix(1001.25) == pytest.approx(1_600_000_001.5)
    assert info.unix_to_pupil(info.pupil_to_unix(1234.5)) == pytest.approx(1234.5)
    info_path.write_text('{\n  "start_time_system_s": 1,\n  "start_time_synced_s": ,\n}')
    with pytest.raises(DataFileError, match=r"info\.player\.json:3: column 26: invalid JSON"):
        read_info(info_path)
    info_path.write_text('{"start_time_system_s": 1}')
    with pytest.raises(DataFileError, match="'start_time_synced_s': expected a number"):
        read_info(info_path)


def test_normalized_to_pixels_corners():
    np.testing.assert_allclose(normalized_to_pixels([[0, 0], [1, 1], [0.5, 0.25]], 100, 50),
                               [[0, 50], [100, 0], [50, 37.5]])


def test_world_video_frames(tmp_path):
    cv2 = pytest.importorskip("cv2")
    path = tmp_path / "world.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 30.0, (64, 48))
    if not writer.isOpened():
        pytest.skip("this OpenCV build cannot write MJPG video")
    for k in range(5):
        writer.write(np.full((48, 64, 3), 40 * k, dtype=np.uint8))
    writer.release()
    assert world_video_size(path) == (64, 48)
    frames = list(iter_world_frames(path, timestamps=np.arange(4) * 0.1))
    assert [f[0] for f in frames] == [0, 1, 2, 3, 4]
    assert frames[2][1] == pytest.approx(0.2) and np.isnan(frames[4][1])
    assert frames[0][2].shape == (48, 64, 3)
    with pytest.raises(DataFileError, match="OpenCV cannot open"):
        world_video_size(tmp_path / "missing.mp4")
