"""Closed loop with gaze: the paper's system (joystick + gaze) on the default scenario."""

import logging

import cv2
import numpy as np
import pytest

from drake_sa.humans.eye_params import GazeLabel
from drake_sa.sim.scenario import load_scenario
from drake_sa.sim.trial import run_trial


@pytest.fixture(autouse=True)
def quiet():
    logging.disable(logging.WARNING)
    yield
    logging.disable(logging.NOTSET)


def test_shared_gaze_with_projected_fiducials_reaches_the_goal():
    scenario = load_scenario()
    scenario.user.goal = "jar"
    scenario.gaze.localization = "projected"
    result = run_trial(scenario, "shared_gaze")
    m = result.metrics
    assert m["success"] and m["p_true_final"] > 0.9
    assert 0.0 <= m["goal_fixation_share"] <= 1.0
    # 30 Hz frames over the trial; blinks and low-confidence samples are rejected, not used.
    assert m["gaze_frames"] == pytest.approx(30 * m["sim_time_s"], abs=2)
    assert 0 < m["gaze_rejected_frames"] < 0.5 * m["gaze_frames"]
    header = result.trace_header
    gaze = result.trace[:, [i for i, h in enumerate(header) if h.startswith("gaze_p_")]]
    assert gaze.shape[1] == 4 and np.all(np.isfinite(gaze))
    np.testing.assert_allclose(gaze.sum(axis=1), 1.0, atol=1e-9)


def test_detected_fiducials_render_and_write_the_heatmap_video(tmp_path):
    scenario = load_scenario()
    scenario.duration = 1.0
    video = tmp_path / "gaze_heatmap.mp4"
    result = run_trial(scenario, "shared_gaze", video_path=video)
    m = result.metrics
    assert m["unknown_markers"] == 0
    # H.264 where OpenCV has it, else VP9 in WebM: both play in a browser.
    assert result.video is not None and result.video.suffix in (".mp4", ".webm")
    capture = cv2.VideoCapture(str(result.video))
    # One frame per 1/30 s at half-frame offsets: 30 frames in 1 s, at the camera's 1280×720.
    assert int(capture.get(cv2.CAP_PROP_FRAME_COUNT)) == 30
    ok, frame = capture.read()
    assert ok and frame.shape == (720, 1280, 3)
    assert frame.std() > 10  # a real picture, not a blank frame


#: Eyes that never look at the goal: no initial glance, no lead before the grasp, no free
#: fixation on it; most fixations on the other objects, so the gaze belief is sure of the wrong
#: one all trial long.
EYES_ELSEWHERE = {"goal_fixation_share": 0.0, "no_goal_fixation_trial_rate": 0.0,
                  "other_objects_share": 0.6, "end_effector_share": 0.2, "table_share": 0.1,
                  "robot_share": 0.1, "initial_glance_s": 0.0, "grasp_lead_s": 0.0}


@pytest.mark.parametrize("override", [True, False])
def test_a_user_who_wants_the_jar_while_the_eyes_look_elsewhere(override):
    """gaze_only with the eyes on the other objects: the assistance pulls toward them all trial.
    With the override the user's sustained push wins and the arm reaches the jar (9.6 s here);
    without it the pull holds the hand away and the trial runs out (it does at 30 s too)."""
    scenario = load_scenario()
    scenario.user.goal = "jar"
    scenario.duration = 15.0
    scenario.gaze.localization = "projected"
    scenario.gaze.user = EYES_ELSEWHERE
    # The attention filter follows the eyes most closely, so its belief is the surest of the
    # wrong objects and its pull the strongest (fixation_bayes ends at p(jar) 0.17 here).
    scenario.gaze.filter = "attention"
    scenario.controller.override = override
    m = run_trial(scenario, "gaze_only").metrics
    assert m["p_true_final"] < 0.1          # the belief was wrong to the end
    assert m["success"] == override
    # The user overrode for part of the trial, and only where the override is on.
    assert (0.0 < m["overridden_fraction"] < 1.0) if override else m["overridden_fraction"] == 0.0


def test_a_user_that_chooses_first_looks_before_it_pushes():
    """With a decision time of 1 s the arm stays put and the user gives no input for 1 s; the
    eyes look the objects over, then glance at the goal in the 0.5 s before the first input
    (planned one control period after the choice, when the joystick passes it on); the input
    then moves the hand."""
    scenario = load_scenario()
    scenario.gaze.localization = "projected"
    scenario.user.decision_time = 1.0
    scenario.duration = 2.0
    scenario.seed = 1  # a trial whose eyes do fixate the goal (not one of the tenth without)

    def logged(trial, context, goal, arrival):
        def log(name):
            found = trial.logs[name].FindLog(context)
            return found.sample_times(), found.data().T
        return {name: log(name) for name in ("user", "ee_pose", "gaze_label")}

    logs = run_trial(scenario, "shared_gaze", inspect=logged).inspected
    t, user = logs["user"]
    pushing = np.flatnonzero(np.any(user != 0.0, axis=1))
    assert pushing.size and 1.0 < t[pushing[0]] < 1.0 + 0.025 + 0.3  # a mode switch may follow
    t_ee, ee = logs["ee_pose"]
    still = t_ee < t[pushing[0]]
    # Held by the servo: it settles by under a millimetre under gravity, and nothing pushes it.
    assert np.abs(ee[still, :3] - ee[0, :3]).max() < 0.002
    assert np.ptp(ee[:, :3], axis=0).max() > 0.01  # and then it moves
    t_gaze, labels = logs["gaze_label"]
    labels = labels[:, 0].astype(int)
    choice = labels[t_gaze < 0.45]
    on_objects = np.isin(choice, [GazeLabel.GOAL, GazeLabel.OTHER_OBJECT])
    assert on_objects.mean() > 0.5  # the choice looks at the objects ...
    glance = labels[(t_gaze > 0.55) & (t_gaze < 1.0)]
    assert np.mean((glance == GazeLabel.GOAL) | (glance == GazeLabel.BLINK)) > 0.9  # ... the goal
