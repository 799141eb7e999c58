"""Tests of RecordedPupilGaze: a synthetic Pupil Core recording played back into the gaze pipeline.

The recording is made here with OpenCV: 40 frames of 640x480 at 30 Hz (``world.mp4``, 'mp4v'),
each a grey image with three tag36h11 markers (ids 10, 11, 13, the objects "a", "b", "c") at
known places, ``world_timestamps.npy`` and a ``gaze_positions.csv`` in Pupil Player's format
whose gaze sits on marker 11 for the first half and on marker 10 for the second.
"""

from __future__ import annotations

import shutil

import cv2
import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from drake_sa.gaze.systems.fiducial_localizer import FiducialLocalizer
from drake_sa.gaze.systems.fixation_likelihood import FixationGoalLikelihood
from drake_sa.gaze.systems.gaze_source import NO_GAZE
from drake_sa.trackers.pupil import DataFileError
from drake_sa.trackers.systems.recorded_gaze import RecordedPupilGaze

W, H, FPS, NUM_FRAMES = 640, 480, 30.0, 40
T0 = 8123.25  # the first frame's Pupil time
CELL_PX = 20  # a tag36h11 marker is 8 cells across with its border: 160 px
SIDE = 8 * CELL_PX
# marker id -> the top-left pixel of its image; its centre (OpenCV's convention, pixel centres
# at integers) is that + (SIDE - 1) / 2.
MARKER_TOPLEFT = {10: (50, 40), 11: (430, 40), 13: (240, 280)}
CENTRES = {i: np.array([x + (SIDE - 1) / 2, y + (SIDE - 1) / 2])
           for i, (x, y) in MARKER_TOPLEFT.items()}
OBJECTS = ["a", "b", "c"]
MARKER_TO_OBJECT = {10: "a", 11: "b", 13: "c"}
K = np.array([[500.0, 0.0, (W - 1) / 2], [0.0, 500.0, (H - 1) / 2], [0.0, 0.0, 1.0]])
GAZE_HZ = 120.0
HALF = NUM_FRAMES // 2 / FPS  # the gaze moves from marker 11 to marker 10 at this time [s]
HEADER = ["gaze_timestamp", "world_index", "confidence", "norm_pos_x", "norm_pos_y",
          "base_data", "gaze_point_3d_x", "gaze_point_3d_y", "gaze_point_3d_z"]


def _frame() -> np.ndarray:
    dictionary = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11)
    image = np.full((H, W, 3), 128, np.uint8)
    for marker_id, (x, y) in MARKER_TOPLEFT.items():
        margin = CELL_PX
        image[y - margin:y + SIDE + margin, x - margin:x + SIDE + margin] = 255
        tag = cv2.aruco.generateImageMarker(dictionary, marker_id, SIDE)
        image[y:y + SIDE, x:x + SIDE] = tag[:, :, None]
    return image


def _frame_times() -> np.ndarray:
    # Pupil's frame times jitter; a steady 30 Hz with ±2 ms keeps each frame in its slot.
    jitter = np.random.default_rng(3).uniform(-0.002, 0.002, NUM_FRAMES)
    jitter[0] = 0.0
    return T0 + np.arange(NUM_FRAMES) / FPS + jitter


def _gaze_rows():
    """(Pupil time, pixel (2,), confidence) of each gaze sample, in the file's order."""
    rows = []
    for k in range(int((NUM_FRAMES / FPS) * GAZE_HZ) + 1):
        t = k / GAZE_HZ
        pixel = CENTRES[11] if t < HALF else CENTRES[10]
        pixel = pixel + 1.5 * np.array([np.sin(7.0 * t), np.cos(5.0 * t)])  # fixational drift
        confidence = 0.3 if k in (9, 10) else 0.95  # a short dip below the threshold
        rows.append((T0 + t, pixel, confidence))
    return rows


def _write_gaze_csv(path, rows, truncate: bool = False) -> None:
    times = _frame_times()
    lines = [",".join(HEADER)]
    for t, (x, y), confidence in rows:
        world_index = max(int(np.searchsorted(times, t, side="right")) - 1, 0)
        lines.append(f"{float(t)!r},{world_index},{float(confidence)!r},{float(x / W)!r},"
                     f"{float(1.0 - y / H)!r},"
                     f"{world_index}-0,,,")
    if truncate:
        lines[-1] = lines[-1][:lines[-1].index(",", lines[-1].index(",") + 1)]
    path.write_text("\n".join(lines) + "\n")


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    directory = tmp_path_factory.mktemp("recording")
    writer = cv2.VideoWriter(str(directory / "world.mp4"), cv2.VideoWriter_fourcc(*"mp4v"),
                             FPS, (W, H))
    assert writer.isOpened()
    frame = _frame()
    for _ in range(NUM_FRAMES):
        writer.write(frame)
    writer.release()
    np.save(directory / "world_timestamps.npy", _frame_times())
    _write_gaze_csv(directory / "gaze_positions.csv", _gaze_rows())
    return directory


def _pipeline(recording):
    builder = DiagramBuilder()
    source = builder.AddNamedSystem("recording", RecordedPupilGaze(recording, K))
    localizer = builder.AddNamedSystem("localizer", FiducialLocalizer(
        OBJECTS, MARKER_TO_OBJECT, {}, np.zeros((3, 3)), K, W, H, mode="detected",
        period=source.period))
    likelihood = builder.AddNamedSystem("likelihood", FixationGoalLikelihood(
        3, K, filter="hmm", period=source.period))
    builder.Connect(source.GetOutputPort("color_image"), localizer.GetInputPort("image"))
    builder.Connect(source.GetOutputPort("gaze_point"), likelihood.GetInputPort("gaze_point"))
    builder.Connect(localizer.GetOutputPort("object_centres"),
                    likelihood.GetInputPort("object_centres"))
    builder.Connect(localizer.GetOutputPort("object_visible"),
                    likelihood.GetInputPort("object_visible"))
    return builder.Build(), source, localizer, likelihood


def test_the_pipeline_finds_the_objects_and_follows_the_gaze(recording):
    diagram, source, localizer, likelihood = _pipeline(recording)
    assert source.period == pytest.approx(1.0 / FPS, abs=2e-4)
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    simulator.Initialize()
    argmax = []
    step = 1.0 / FPS
    t = 0.0
    while t < 1.3:
        t = min(t + step, 1.3)
        simulator.AdvanceTo(t)
        belief = likelihood.GetOutputPort("gaze_belief").Eval(
            likelihood.GetMyContextFromRoot(context))
        argmax.append((t, OBJECTS[int(np.argmax(belief))]))
        seen = localizer.GetOutputPort("object_visible").Eval(
            localizer.GetMyContextFromRoot(context))
        np.testing.assert_array_equal(seen, [1, 1, 1], err_msg=f"t = {t:.3f} s")

    loc_context = localizer.GetMyContextFromRoot(context)
    visible = localizer.GetOutputPort("object_visible").Eval(loc_context)
    centres = localizer.GetOutputPort("object_centres").Eval(loc_context).reshape(3, 2)
    np.testing.assert_array_equal(visible, [1, 1, 1])
    for g, marker_id in enumerate([10, 11, 13]):
        assert np.linalg.norm(centres[g] - CENTRES[marker_id]) < 2.0, (marker_id, centres[g])
    assert localizer.GetOutputPort("camera_pose_valid").Eval(loc_context)[0] == 0.0

    # The belief holds "b" while the gaze is on marker 11, and turns to "a" after it moves.
    first = [name for t, name in argmax if 0.2 <= t < HALF]
    assert first and all(name == "b" for name in first), argmax
    last = [name for t, name in argmax if t >= 1.1]
    assert last and all(name == "a" for name in last), argmax
    assert likelihood.GetOutputPort("rejected_frames").Eval(
        likelihood.GetMyContextFromRoot(context))[0] < 5


def test_outputs_follow_the_recording_clock(recording):
    source = RecordedPupilGaze(recording, K)
    context = source.CreateDefaultContext()
    times = _frame_times()
    rows = _gaze_rows()
    gaze_times = np.array([r[0] for r in rows]) - T0
    np.testing.assert_allclose(source.frame_times(), times - T0)
    np.testing.assert_array_equal(source.GetOutputPort("intrinsics").Eval(context), K.ravel())
    reference = _frame()
    for t in np.linspace(0.0, 1.35, 55):
        context.SetTime(t)
        expected_frame = int(np.searchsorted(times - T0, t + 1e-9, side="right")) - 1
        assert source.GetOutputPort("frame_index").Eval(context)[0] == expected_frame
        image = source.GetOutputPort("color_image").Eval(context)
        assert (image.width(), image.height()) == (W, H)
        rgba = np.asarray(image.data)
        assert np.all(rgba[:, :, 3] == 255)
        # mp4v is lossy; the frame is the drawn one (RGB = BGR of a grey image) up to that.
        assert np.mean(np.abs(rgba[:, :, 0].astype(float) - reference[:, :, 2])) < 4.0

        gaze = source.GetOutputPort("gaze_point").Eval(context)
        k = int(np.searchsorted(gaze_times, t + 1e-9, side="right")) - 1
        _, pixel, confidence = rows[k]
        if confidence < 0.6:
            np.testing.assert_array_equal(np.isnan(gaze), np.isnan(NO_GAZE))
            assert gaze[2] == 0.0
            continue
        np.testing.assert_allclose(gaze[:2], pixel, atol=1e-6)
        assert gaze[2] == confidence
        assert gaze[3] == pytest.approx(gaze_times[k], abs=1e-9)  # mapped to simulation time
        assert gaze[3] <= t + 1e-6
        if t <= gaze_times[-1]:
            assert t - gaze[3] < 1.0 / GAZE_HZ + 1e-6

    # Time going backwards reopens the video; the first frame again.
    context.SetTime(0.0)
    assert source.GetOutputPort("frame_index").Eval(context)[0] == 0
    # Past the gaze's end by more than 0.1 s: no gaze; the last frame is held.
    context.SetTime(1.6)
    np.testing.assert_array_equal(np.isnan(source.GetOutputPort("gaze_point").Eval(context)),
                                  [True, True, False, True])
    assert source.GetOutputPort("frame_index").Eval(context)[0] == NUM_FRAMES - 1


def test_start_time_shifts_the_clock(recording):
    source = RecordedPupilGaze(recording, K, start_time=T0 + 0.5)
    context = source.CreateDefaultContext()
    expected = int(np.searchsorted(_frame_times(), T0 + 0.5, side="right")) - 1
    assert expected in (14, 15)
    assert source.GetOutputPort("frame_index").Eval(context)[0] == expected
    gaze = source.GetOutputPort("gaze_point").Eval(context)
    assert gaze[3] == pytest.approx(0.0, abs=1e-9)  # the sample at T0 + 0.5
    early = RecordedPupilGaze(recording, K, start_time=T0 - 1.0)
    early_context = early.CreateDefaultContext()
    assert early.GetOutputPort("frame_index").Eval(early_context)[0] == -1
    assert np.all(np.asarray(early.GetOutputPort("color_image").Eval(early_context).data)
                  == 0)
    assert np.isnan(early.GetOutputPort("gaze_point").Eval(early_context)[0])


def test_a_video_shorter_than_its_timestamps_holds_its_last_frame(recording, tmp_path):
    shutil.copy(recording / "world.mp4", tmp_path / "world.mp4")
    shutil.copy(recording / "gaze_positions.csv", tmp_path / "gaze_positions.csv")
    times = np.concatenate([_frame_times(), T0 + np.arange(NUM_FRAMES, NUM_FRAMES + 5) / FPS])
    np.save(tmp_path / "world_timestamps.npy", times)
    source = RecordedPupilGaze(tmp_path, K)
    context = source.CreateDefaultContext()
    context.SetTime(float(times[-1] - T0) + 0.01)
    assert source.GetOutputPort("frame_index").Eval(context)[0] == NUM_FRAMES - 1
    assert np.asarray(source.GetOutputPort("color_image").Eval(context).data).any()


def test_clocks_that_cannot_match_are_warned_about(recording, tmp_path, caplog):
    import logging

    shutil.copy(recording / "world.mp4", tmp_path / "world.mp4")
    shutil.copy(recording / "gaze_positions.csv", tmp_path / "gaze_positions.csv")
    with caplog.at_level(logging.WARNING):
        RecordedPupilGaze(recording, K)
    assert caplog.text == ""                               # the good recording: no warning
    # World timestamps in ms: frames 33 "s" apart, and no gaze (in s) within their span.
    np.save(tmp_path / "world_timestamps.npy", _frame_times() * 1000.0)
    with caplog.at_level(logging.WARNING):
        RecordedPupilGaze(tmp_path, K)
    assert (f"{tmp_path / 'world_timestamps.npy'}: frames 33.3 s apart on average (a world "
            "camera's are 1/30-1/120 s): are the timestamps in ms?") in caplog.text
    assert (f"{tmp_path / 'gaze_positions.csv'}: no gaze sample lies within the world video's "
            "time span [8.12325e+06, ") in caplog.text
    # Another recording's gaze: an hour later.
    caplog.clear()
    np.save(tmp_path / "world_timestamps.npy", _frame_times() + 3600.0)
    with caplog.at_level(logging.WARNING):
        RecordedPupilGaze(tmp_path, K)
    assert "world_timestamps.npy: frames" not in caplog.text
    assert "gaze_positions.csv: no gaze sample lies within the world video's time span" \
        in caplog.text


def test_bad_files_raise_the_readers_errors(recording, tmp_path):
    shutil.copy(recording / "world.mp4", tmp_path / "world.mp4")
    shutil.copy(recording / "world_timestamps.npy", tmp_path / "world_timestamps.npy")
    _write_gaze_csv(tmp_path / "gaze_positions.csv", _gaze_rows(), truncate=True)
    with pytest.raises(DataFileError, match=r"gaze_positions\.csv:\d+: .*truncated row"):
        RecordedPupilGaze(tmp_path, K)

    (tmp_path / "gaze_positions.csv").unlink()
    with pytest.raises(DataFileError, match=r"gaze_positions\.csv"):
        RecordedPupilGaze(tmp_path, K)

    shutil.copy(recording / "gaze_positions.csv", tmp_path / "gaze_positions.csv")
    (tmp_path / "world_timestamps.npy").write_bytes(b"not numpy")
    with pytest.raises(DataFileError, match=r"world_timestamps\.npy"):
        RecordedPupilGaze(tmp_path, K)

    shutil.copy(recording / "world_timestamps.npy", tmp_path / "world_timestamps.npy")
    (tmp_path / "world.mp4").unlink()
    with pytest.raises(DataFileError, match=r"world\.mp4"):
        RecordedPupilGaze(tmp_path, K)
    (tmp_path / "world.mp4").write_bytes(b"not a video")
    with pytest.raises(DataFileError, match=r"world\.mp4"):
        RecordedPupilGaze(tmp_path, K)

    with pytest.raises(ValueError, match="3x3"):
        RecordedPupilGaze(recording, np.eye(2))


def test_a_recording_stands_in_for_the_simulated_head_in_the_trial_diagram(recording):
    # The synthetic recording carries the scene's object tags 10 (jar), 11 (phone), 13 (cup);
    # its gaze rests on the phone's tag, then on the jar's.
    import logging

    from drake_sa.sim.scenario import load_scenario
    from drake_sa.sim.trial import run_trial

    scenario = load_scenario()
    scenario.user.goal = "jar"
    scenario.duration = 1.3
    scenario.gaze.source = "recording"
    scenario.gaze.recording = str(recording)
    scenario.gaze.recording_intrinsics = [K[0, 0], K[1, 1], K[0, 2], K[1, 2]]
    logging.disable(logging.WARNING)
    try:
        result = run_trial(scenario, "shared_gaze")
    finally:
        logging.disable(logging.NOTSET)
    header = result.trace_header
    gaze = result.trace[:, [header.index(f"gaze_p_{n}") for n in ("jar", "phone", "pitcher",
                                                                   "cup")]]
    t = result.trace[:, 0]
    on_phone = gaze[np.searchsorted(t, 0.5)]
    assert np.argmax(on_phone) == 1                          # on the phone
    # then on the jar: the default filter does not forget the phone (the goal is assumed not to
    # change within a trial), so the jar gains on it rather than leaping ahead.
    assert gaze[-1, 0] > 0.4 and gaze[-1, 0] > 4 * on_phone[0]   # 0.09 → 0.44
    assert gaze[-1, 1] < on_phone[1]
    assert "goal_fixation_share" not in result.metrics      # a recording has no labels
    assert result.metrics["unknown_markers"] == 0


def test_the_readers_rules_hold_in_a_recording(recording, tmp_path):
    """Confidence outside [0, 1] and timestamps going backwards are errors naming the line (or
    the index), not samples played back."""
    for name in ("world.mp4", "world_timestamps.npy"):
        shutil.copy(recording / name, tmp_path / name)
    rows = _gaze_rows()
    rows[5] = (rows[5][0], rows[5][1], 1.7)                        # line 7
    _write_gaze_csv(tmp_path / "gaze_positions.csv", rows)
    with pytest.raises(DataFileError, match=r"gaze_positions\.csv:7: column 'confidence': "
                       r"confidence must be in \[0, 1\], got 1\.7$"):
        RecordedPupilGaze(tmp_path, K)
    rows = _gaze_rows()
    rows[5], rows[6] = rows[6], rows[5]                            # line 8 before line 7's time
    _write_gaze_csv(tmp_path / "gaze_positions.csv", rows)
    with pytest.raises(DataFileError, match=r"gaze_positions\.csv:8: column 'gaze_timestamp': "
                       r"times must not decrease"):
        RecordedPupilGaze(tmp_path, K)
    shutil.copy(recording / "gaze_positions.csv", tmp_path / "gaze_positions.csv")
    times = _frame_times()
    times[3] = times[1]
    np.save(tmp_path / "world_timestamps.npy", times)
    with pytest.raises(DataFileError, match=r"world_timestamps\.npy: index 3: timestamps must "
                       r"not decrease"):
        RecordedPupilGaze(tmp_path, K)
