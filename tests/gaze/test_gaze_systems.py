"""Tests of the gaze LeafSystems (SimulatedEyes, FiducialLocalizer, FixationGoalLikelihood), in
Drake's style: build the system as ``dut``, fix its inputs, run its periodic update (or a
Simulator for a few periods) and compare numbers with the pure modules they wrap."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantValueSource, ConstantVectorSource
from pydrake.systems.sensors import ImageRgba8U

from drake_sa.gaze import fiducials as F
from drake_sa.gaze.attention import AttentionFilter, AttentionState, default_params, votes
from drake_sa.gaze.filters import HmmGoalFilter, KalmanGoalFilter, KalmanState
from drake_sa.gaze.systems.fiducial_localizer import FiducialLocalizer
from drake_sa.gaze.systems.fixation_likelihood import FixationGoalLikelihood
from drake_sa.gaze.systems.gaze_camera import GazeCamera
from drake_sa.humans.eye_params import Forced, GazeLabel, GazeUserParams
from drake_sa.humans.eye_state import GazeContext, GazeState, hand_speeds
from drake_sa.humans.eyes import initial_gaze_state, step_gaze
from drake_sa.humans.head_motion import head_pose, look_at
from drake_sa.humans.systems.simulated_eyes import SimulatedEyes
from drake_sa.humans.tracker_noise import GazeTargets, fixation_point_W, gaze_sample, sample_stream

H = 1.0 / 30.0
P = GazeUserParams()
OBJECTS_W = np.array([[0.50, -0.20, 0.10], [0.55, 0.00, 0.10], [0.50, 0.20, 0.10]])
TABLE_CENTER_W = np.array([0.55, 0.0, 0.0])
TABLE_HALF = np.array([0.25, 0.35])
HAND_W = np.array([0.30, 0.00, 0.40])
SHOULDER_W = np.array([0.0, 0.0, 0.2755])
# A 640×480 world camera (Pupil Core's at half resolution), square pixels.
K = np.array([[500.0, 0.0, 319.5], [0.0, 500.0, 239.5], [0.0, 0.0, 1.0]])
WIDTH, HEIGHT = 640, 480


def translation(p) -> RigidTransform:
    return RigidTransform(np.asarray(p, dtype=float))


def step(dut, context, t: float) -> None:
    """Runs dut's periodic update at time t (the inputs as fixed now)."""
    context.SetTime(t)
    context.SetDiscreteState(dut.EvalUniquePeriodicDiscreteUpdate(context))


# --- SimulatedEyes ---------------------------------------------------------------------------

def make_eyes(seed: int = 3, params: GazeUserParams = P, goal: int = 1, **kwargs):
    dut = SimulatedEyes(params, goal, OBJECTS_W, TABLE_CENTER_W, TABLE_HALF, seed, H, **kwargs)
    context = dut.CreateDefaultContext()
    dut.GetInputPort("X_WE").FixValue(context, translation(HAND_W))
    dut.GetInputPort("V_WE_user").FixValue(context, np.zeros(6))
    return dut, context


def fallback_targets(hand_W) -> GazeTargets:
    hand_W = np.asarray(hand_W, dtype=float)
    robot_W = np.array([hand_W + f * (SHOULDER_W - hand_W) for f in (1 / 3, 2 / 3)])
    return GazeTargets(OBJECTS_W, hand_W, robot_W, TABLE_CENTER_W, TABLE_HALF)


def test_eyes_ports_and_initial_outputs():
    dut, context = make_eyes()
    inputs = [dut.get_input_port(i).get_name() for i in range(dut.num_input_ports())]
    outputs = [dut.get_output_port(i).get_name() for i in range(dut.num_output_ports())]
    assert inputs == ["X_WE", "V_WE_user", "goal", "body_poses"]
    assert outputs == ["X_WH", "gaze_direction_H", "gaze_confidence", "gaze_label",
                       "p_W_fixation"]
    attribute = dut.GetUniquePeriodicDiscreteUpdateAttribute()
    assert (attribute.period_sec(), attribute.offset_sec()) == (H, 0.0)
    # Before any update: the eyes at t = 0, fixation 0 (free, no saccade).
    s0 = initial_gaze_state(3, P, 3, 1)
    np.testing.assert_array_equal(context.get_discrete_state(0).value(), s0.to_vector())
    assert dut.GetOutputPort("gaze_label").Eval(context)[0] == float(s0.label())
    d, confidence, _ = gaze_sample(s0, fallback_targets(HAND_W), head_pose(0.0, P, seed=3),
                                   sample_stream(3, 0), P)
    np.testing.assert_allclose(dut.GetOutputPort("gaze_direction_H").Eval(context), d,
                               atol=1e-15)
    assert dut.GetOutputPort("gaze_confidence").Eval(context)[0] == confidence


def test_eyes_follow_the_pure_model_step_for_step():
    """A hand that starts moving at 0.5 s and reaches the goal at 4 s: the system's states are
    exactly those of stepping gaze_user with the same seed, observed first input and time to
    arrival; the grasp lead puts the eyes on the goal before the hand arrives."""
    seed, goal = 5, 1
    params = GazeUserParams(no_goal_fixation_trial_rate=0.0)
    dut, context = make_eyes(seed, params, goal)
    p_goal = OBJECTS_W[goal]
    t_in, t_arrive = 0.5, 4.0
    speed = np.linalg.norm(p_goal - HAND_W) / (t_arrive - t_in)
    direction = (p_goal - HAND_W) / np.linalg.norm(p_goal - HAND_W)

    def hand(t):
        return HAND_W + max(0.0, min(t, t_arrive) - t_in) * speed * direction

    state = initial_gaze_state(seed, params, 3, goal)
    previous, first_input, speed_sum, frames_moved = None, None, 0.0, 0
    labels, expected_labels, forced = [], [], []
    for k in range(int(round(4.5 / H))):
        t = k * H
        moving = t_in - 1e-9 <= t < t_arrive
        context.SetTime(t)
        dut.GetInputPort("X_WE").FixValue(context, translation(hand(t)))
        dut.GetInputPort("V_WE_user").FixValue(
            context, np.r_[0, 0, 0, speed * direction] if moving else np.zeros(6))
        # The pure model, stepped by hand as gaze_user's docstring says.
        if moving and first_input is None:
            first_input = t
        # The time to arrival at the hand's mean speed over the frames it moved at.
        distance = float(np.linalg.norm(p_goal - hand(t)))
        if previous is not None:
            v, _ = hand_speeds(previous, np.eye(3), hand(t), np.eye(3), H)
            if v > params.hand_moving_speed:
                speed_sum, frames_moved = speed_sum + v, frames_moved + 1
        previous = hand(t)
        info = GazeContext.from_targets(goal, [distance], [0.0],
                                        speed_sum / frames_moved if frames_moved else 0.0, 0.0,
                                        first_input)
        # Compare the outputs at t (before the update at t) with the pure sample.
        labels.append(dut.GetOutputPort("gaze_label").Eval(context)[0])
        expected_labels.append(float(state.label()))
        d, _, _ = gaze_sample(state, fallback_targets(hand(t)), head_pose(t, params, seed=seed),
                              sample_stream(seed, k), params)
        np.testing.assert_allclose(dut.GetOutputPort("gaze_direction_H").Eval(context), d,
                                   atol=1e-12)
        np.testing.assert_allclose(dut.GetOutputPort("p_W_fixation").Eval(context),
                                   fixation_point_W(state, fallback_targets(hand(t)), params),
                                   atol=1e-12)
        step(dut, context, t)
        state = step_gaze(state, seed, params, t, H, info)
        np.testing.assert_allclose(context.get_discrete_state(0).value(), state.to_vector(),
                                   atol=1e-12)
        forced.append(state.forced)
    assert labels == expected_labels
    assert len(set(labels)) >= 3  # fixations on several kinds of target, saccades
    # The first input was observed at 0.5 s and kept in state.
    assert context.get_discrete_state(1).value()[0] == pytest.approx(t_in)
    # The lead fired before the arrival and held until it.
    lead = np.flatnonzero(np.array(forced) == Forced.LEAD) * H
    assert lead.size and lead[0] < t_arrive - P.grasp_lead_s
    # At a steady speed the estimate is exact: the lead starts at the last step that lands the
    # eyes by then (step_gaze), not earlier.
    assert lead[0] >= t_arrive - P.grasp_lead_s - P.saccade_max_s - 2 * H - 1e-9


def test_eyes_are_deterministic_and_unit_in_a_simulator():
    def run(seed):
        dut, context = make_eyes(seed)
        simulator = Simulator(dut, context)
        out = []
        for k in range(1, 46):
            simulator.AdvanceTo(k * H)
            t = context.get_time()
            d = dut.GetOutputPort("gaze_direction_H").Eval(context).copy()
            assert np.linalg.norm(d) == pytest.approx(1.0, abs=1e-12)
            # The head pose is gaze_user's at the context time.
            X_WH = dut.GetOutputPort("X_WH").Eval(context).GetAsMatrix4()
            np.testing.assert_allclose(X_WH, head_pose(t, P, seed=seed), atol=1e-14)
            # The state seen after AdvanceTo(t) is the eyes at t.
            assert GazeState.from_vector(context.get_discrete_state(0).value()).t \
                == pytest.approx(t, abs=1e-12)
            out.append(np.r_[d, dut.GetOutputPort("gaze_confidence").Eval(context),
                             dut.GetOutputPort("gaze_label").Eval(context)])
        return np.array(out)

    a, b, c = run(7), run(7), run(8)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    # Re-evaluation in one context gives the same sample (the frame's own stream).
    dut, context = make_eyes(7)
    context.SetTime(0.5)
    first = dut.GetOutputPort("gaze_direction_H").Eval(context).copy()
    context.SetTime(0.5)  # invalidates the cache
    np.testing.assert_array_equal(dut.GetOutputPort("gaze_direction_H").Eval(context), first)


def robot_only_params() -> GazeUserParams:
    return GazeUserParams(goal_fixation_share=0.0, end_effector_share=0.0,
                          other_objects_share=0.0, table_share=0.0, robot_share=1.0,
                          initial_glance_s=0.0, grasp_lead_s=0.0)


def test_eyes_robot_points_from_body_poses_or_the_fallback():
    params = robot_only_params()
    bodies = [RigidTransform(), translation([0.1, 0.3, 0.6]), translation([0.2, 0.25, 0.5])]
    dut, context = make_eyes(params=params, robot_bodies=[1, 2])
    assert dut.GetOutputPort("gaze_label").Eval(context)[0] == GazeLabel.ROBOT
    # Unconnected body_poses: a point near the hand-shoulder segment's thirds.
    p = dut.GetOutputPort("p_W_fixation").Eval(context)
    fallback = fallback_targets(HAND_W).robot_W
    assert np.min(np.linalg.norm(fallback - p, axis=1)) < 5 * params.robot_fixation_spread_m
    dut.GetInputPort("body_poses").FixValue(context, bodies)
    p = dut.GetOutputPort("p_W_fixation").Eval(context)
    points = np.array([bodies[1].translation(), bodies[2].translation()])
    assert np.min(np.linalg.norm(points - p, axis=1)) < 5 * params.robot_fixation_spread_m


def test_eyes_follow_the_goal_input():
    dut, context = make_eyes(goal=1)
    dut.GetInputPort("goal").FixValue(context, [2.0])
    step(dut, context, 0.0)
    assert GazeState.from_vector(context.get_discrete_state(0).value()).goal == 2
    # A bad goal index keeps the last goal.
    dut.GetInputPort("goal").FixValue(context, [float("nan")])
    step(dut, context, H)
    assert GazeState.from_vector(context.get_discrete_state(0).value()).goal == 2


# --- FiducialLocalizer ---------------------------------------------------------------------

# A camera 1 m above the table looking straight down (image x = world x, image y = −world y),
# so a table point's pixel is affine in its world position and a pasted, axis-aligned tag is
# exactly where a camera would see it.
F_PX = 800.0
K_TOP = np.array([[F_PX, 0.0, 319.5], [0.0, F_PX, 239.5], [0.0, 0.0, 1.0]])
X_WC_TOP = np.eye(4)
X_WC_TOP[:3, :3] = np.diag([1.0, -1.0, -1.0])
X_WC_TOP[:3, 3] = [0.5, 0.0, 1.0]
TABLE_TAG_M = 0.08   # 64 px at 1 m
OBJECT_TAG_M = 0.04  # 32 px
# Table tags (id -> the top-left pixel of the black square) near the image's corners; object
# tags on the table surface (z = 0: the heights do not matter to the detector).
TABLE_TAGS = {0: (40, 40), 1: (520, 40), 2: (40, 360), 3: (520, 360)}
OBJECTS = ["jar", "cup", "bowl"]
OBJECT_TAGS = {10: (200, 200), 11: (400, 220)}  # bowl (12) is not in the image
MARKER_TO_OBJECT = {10: "jar", 11: "cup", 12: "bowl"}


def square_centre_px(top_left, side_px):
    """The centre of a black square whose top-left pixel is ``top_left`` (col, row)."""
    return np.array(top_left, dtype=float) - 0.5 + 0.5 * side_px


def table_point_W(uv) -> np.ndarray:
    """The table point (z = 0) that the top-down camera sees at pixel uv."""
    return np.array([0.5 + (uv[0] - 319.5) / F_PX, -(uv[1] - 239.5) / F_PX, 0.0])


def paste_tag(gray, marker_id, top_left, side_px):
    """Pastes tag ``marker_id`` with its black square's top-left pixel at ``top_left``."""
    cells = cv2.aruco.generateImageMarker(F.DICTIONARY, marker_id, 8, borderBits=1)
    tag = cv2.copyMakeBorder(cells, 1, 1, 1, 1, cv2.BORDER_CONSTANT, value=255)
    cell = side_px // 8
    tag = cv2.resize(tag, (10 * cell, 10 * cell), interpolation=cv2.INTER_NEAREST)
    col, row = top_left[0] - cell, top_left[1] - cell
    gray[row:row + 10 * cell, col:col + 10 * cell] = tag


def rgba(gray) -> ImageRgba8U:
    image = ImageRgba8U(gray.shape[1], gray.shape[0])
    image.mutable_data[:, :, :3] = gray[:, :, None]
    image.mutable_data[:, :, 3] = 255
    return image


def table_corners_W() -> dict[int, np.ndarray]:
    side = TABLE_TAG_M * F_PX
    return {i: F.marker_corners(RigidTransform(table_point_W(square_centre_px(tl, side)))
                                .GetAsMatrix4(), TABLE_TAG_M)
            for i, tl in TABLE_TAGS.items()}


def make_image(table=True, objects=True, extra=()) -> ImageRgba8U:
    gray = np.full((HEIGHT, WIDTH), 150, np.uint8)
    if table:
        for i, tl in TABLE_TAGS.items():
            paste_tag(gray, i, tl, int(TABLE_TAG_M * F_PX))
    if objects:
        for i, tl in OBJECT_TAGS.items():
            paste_tag(gray, i, tl, int(OBJECT_TAG_M * F_PX))
    for i, tl in extra:
        paste_tag(gray, i, tl, 32)
    return rgba(gray)


P_W_MARKERS = np.array([[0.55, -0.20, 0.10], [0.60, 0.05, 0.10], [0.45, 0.15, 0.12]])


def make_localizer(mode, **kwargs):
    dut = FiducialLocalizer(OBJECTS, MARKER_TO_OBJECT, table_corners_W(), P_W_MARKERS, K_TOP,
                            WIDTH, HEIGHT, mode, H, **kwargs)
    return dut, dut.CreateDefaultContext()


def outputs(dut, context) -> dict:
    names = ["object_centres", "object_visible", "camera_pose_valid", "camera_pose_time",
             "camera_pose_error", "unknown_marker_count"]
    out = {name: dut.GetOutputPort(name).Eval(context).copy() for name in names}
    out["X_WC"] = dut.GetOutputPort("X_WC").Eval(context).GetAsMatrix4()
    return out


def test_localizer_ports_and_nothing_before_the_first_frame():
    dut, context = make_localizer("detected")
    assert [dut.get_input_port(i).get_name() for i in range(dut.num_input_ports())] \
        == ["image", "X_WC_true"]
    assert [dut.get_output_port(i).get_name() for i in range(dut.num_output_ports())] == [
        "object_centres", "object_visible", "X_WC", "camera_pose_valid", "camera_pose_time",
        "camera_pose_error", "unknown_marker_count"]
    out = outputs(dut, context)
    assert not out["object_visible"].any() and np.isnan(out["object_centres"]).all()
    assert out["camera_pose_valid"][0] == 0 and out["unknown_marker_count"][0] == 0
    projected, _ = make_localizer("projected")
    assert projected.num_input_ports() == 1  # no image
    with pytest.raises(ValueError, match="mode"):
        make_localizer("rendered")


def test_localizer_projected_mode_equals_projected_image_centres():
    dut, context = make_localizer("projected")
    X_WC = look_at([-0.15, 0.30, 0.50], [0.55, 0.0, 0.0])  # the head at rest
    dut.GetInputPort("X_WC_true").FixValue(context, RigidTransform(X_WC))
    step(dut, context, 0.2)
    expected = F.projected_image_centres(X_WC, K_TOP, P_W_MARKERS, WIDTH, HEIGHT)
    assert expected.visible.any()  # the hand-made pose sees something
    out = outputs(dut, context)
    np.testing.assert_array_equal(out["object_visible"], expected.visible.astype(float))
    np.testing.assert_allclose(out["object_centres"], expected.centres.ravel(), atol=1e-12)
    np.testing.assert_allclose(out["X_WC"], X_WC, atol=1e-15)
    assert out["camera_pose_valid"][0] == 1 and out["camera_pose_time"][0] == 0.2
    np.testing.assert_array_equal(out["camera_pose_error"], [0.0, 0.0])


def test_localizer_detects_synthetic_markers_and_the_camera_pose():
    dut, context = make_localizer("detected")
    dut.GetInputPort("image").FixValue(context, make_image())
    dut.GetInputPort("X_WC_true").FixValue(context, RigidTransform(X_WC_TOP))
    step(dut, context, 0.0)
    out = outputs(dut, context)
    np.testing.assert_array_equal(out["object_visible"], [1.0, 1.0, 0.0])
    centres = out["object_centres"].reshape(3, 2)
    for g, marker_id in enumerate((10, 11)):
        np.testing.assert_allclose(
            centres[g], square_centre_px(OBJECT_TAGS[marker_id], OBJECT_TAG_M * F_PX), atol=0.3)
    assert np.isnan(centres[2]).all()
    assert out["camera_pose_valid"][0] == 1 and out["camera_pose_time"][0] == 0.0
    np.testing.assert_allclose(out["X_WC"][:3, 3], X_WC_TOP[:3, 3], atol=5e-3)
    position_error, rotation_error = out["camera_pose_error"]
    assert position_error < 5e-3 and rotation_error < 0.5
    assert out["unknown_marker_count"][0] == 0

    # A frame without table markers: the pose is held from the last good frame.
    dut.GetInputPort("image").FixValue(context, make_image(table=False))
    step(dut, context, H)
    held = outputs(dut, context)
    np.testing.assert_array_equal(held["X_WC"], out["X_WC"])
    assert held["camera_pose_valid"][0] == 1 and held["camera_pose_time"][0] == 0.0
    np.testing.assert_array_equal(held["object_visible"], [1.0, 1.0, 0.0])


def test_localizer_counts_unknown_markers():
    dut, context = make_localizer("detected")
    dut.GetInputPort("image").FixValue(context, make_image(extra=[(20, (300, 100)),
                                                                  (33, (120, 300))]))
    step(dut, context, 0.0)
    step(dut, context, H)
    out = outputs(dut, context)
    assert out["unknown_marker_count"][0] == 4  # two unknown tags in each of two frames
    np.testing.assert_array_equal(out["object_visible"], [1.0, 1.0, 0.0])
    assert out["camera_pose_valid"][0] == 1
    # X_WC_true unconnected in detected mode: no error to report.
    assert np.isnan(out["camera_pose_error"]).all()


@pytest.mark.parametrize("image", ["blank", "empty"])
def test_localizer_without_markers_sees_nothing(image):
    dut, context = make_localizer("detected")
    frame = make_image(table=False, objects=False) if image == "blank" else ImageRgba8U()
    dut.GetInputPort("image").FixValue(context, frame)
    step(dut, context, 0.0)
    out = outputs(dut, context)
    assert not out["object_visible"].any() and np.isnan(out["object_centres"]).all()
    assert out["camera_pose_valid"][0] == 0 and np.isnan(out["camera_pose_time"][0])
    np.testing.assert_array_equal(out["X_WC"], np.eye(4))
    assert out["unknown_marker_count"][0] == 0


def test_localizer_rejects_an_uncertain_pose():
    dut, context = make_localizer("detected", max_position_std_m=1e-6)
    dut.GetInputPort("image").FixValue(context, make_image())
    step(dut, context, 0.0)
    out = outputs(dut, context)
    assert out["camera_pose_valid"][0] == 0
    np.testing.assert_array_equal(out["object_visible"], [1.0, 1.0, 0.0])  # centres still


# --- FixationGoalLikelihood ------------------------------------------------------------------

SIGMA_DEG = 2.5
SIGMA_PX = 500.0 * math.tan(math.radians(SIGMA_DEG))  # f·tan σ
CENTRES = np.array([[200.0, 240.0], [320.0, 240.0], [440.0, 240.0], [320.0, 120.0]])


def make_likelihood(kind="hmm", **kwargs):
    dut = FixationGoalLikelihood(4, K, SIGMA_DEG, 0.6, kind, period=H, **kwargs)
    context = dut.CreateDefaultContext()
    dut.GetInputPort("object_centres").FixValue(context, CENTRES.ravel())
    dut.GetInputPort("object_visible").FixValue(context, np.ones(4))
    return dut, context


def likelihood_outputs(dut, context):
    return {name: dut.GetOutputPort(name).Eval(context).copy()
            for name in ("frame_distribution", "log_gaze_belief", "gaze_belief",
                         "rejected_frames")}


def test_likelihood_ports_and_uniform_start():
    dut, context = make_likelihood()
    assert [dut.get_input_port(i).get_name() for i in range(dut.num_input_ports())] == [
        "gaze_point", "object_centres", "object_visible", "robot_weight", "V_WE_user"]
    assert [dut.get_output_port(i).get_name() for i in range(dut.num_output_ports())] == [
        "frame_distribution", "log_gaze_belief", "gaze_belief", "rejected_frames"]
    out = likelihood_outputs(dut, context)
    np.testing.assert_allclose(out["gaze_belief"], 0.25)
    np.testing.assert_allclose(out["frame_distribution"], 0.25)
    np.testing.assert_allclose(out["log_gaze_belief"], math.log(0.25))
    assert dut.sigma_px == pytest.approx(SIGMA_PX)
    with pytest.raises(ValueError, match="filter"):
        FixationGoalLikelihood(4, K, filter="particle")


@pytest.mark.parametrize("kind", ["hmm", "kalman"])
def test_likelihood_frame_distribution_is_the_papers_formula(kind):
    dut, context = make_likelihood(kind)
    z = np.array([300.0, 250.0])
    dut.GetInputPort("gaze_point").FixValue(context, [*z, 0.9, 0.0])
    step(dut, context, 0.0)
    weights = np.exp(-np.linalg.norm(CENTRES - z, axis=1) / SIGMA_PX)
    out = likelihood_outputs(dut, context)
    np.testing.assert_allclose(out["frame_distribution"], weights / weights.sum(), rtol=1e-12)
    assert out["rejected_frames"][0] == 0
    # One filter step on that frame.
    goal_filter = dut.goal_filter
    s = goal_filter.step(goal_filter.initial_state(4), np.log(weights / weights.sum()), H)
    np.testing.assert_allclose(out["gaze_belief"], goal_filter.distribution(s), rtol=1e-12)
    np.testing.assert_allclose(out["log_gaze_belief"], np.log(out["gaze_belief"]), rtol=1e-12)
    # An object out of view gets the least visible one's likelihood (the default stand-in).
    dut.GetInputPort("object_visible").FixValue(context, [1.0, 1.0, 0.0, 1.0])
    step(dut, context, H)
    stand_in = weights.copy()
    stand_in[2] = min(weights[0], weights[1], weights[3])
    np.testing.assert_allclose(dut.GetOutputPort("frame_distribution").Eval(context),
                               stand_in / stand_in.sum(), rtol=1e-12)
    # On the robot with weight 1 the frame says nothing; NaN weight counts as 0.
    dut.GetInputPort("robot_weight").FixValue(context, [1.0])
    step(dut, context, 2 * H)
    np.testing.assert_allclose(dut.GetOutputPort("frame_distribution").Eval(context), 0.25)
    dut.GetInputPort("robot_weight").FixValue(context, [float("nan")])
    step(dut, context, 3 * H)
    np.testing.assert_allclose(dut.GetOutputPort("frame_distribution").Eval(context),
                               stand_in / stand_in.sum(), rtol=1e-12)


@pytest.mark.parametrize("kind", ["hmm", "kalman", "attention"])
def test_likelihood_belief_converges_to_the_fixated_object(kind):
    dut, context = make_likelihood(kind)
    dut.GetInputPort("gaze_point").FixValue(context, [*CENTRES[2] + [3.0, -2.0], 0.95, 0.0])
    simulator = Simulator(dut, context)
    history = []
    for t in (0.5, 1.0, 2.0, 3.0):
        simulator.AdvanceTo(t)
        history.append(dut.GetOutputPort("gaze_belief").Eval(context)[2])
    assert np.all(np.diff(history) > 0)
    belief = dut.GetOutputPort("gaze_belief").Eval(context)
    assert np.argmax(belief) == 2 and belief[2] > 0.8
    assert belief.sum() == pytest.approx(1.0)
    assert dut.GetOutputPort("rejected_frames").Eval(context)[0] == 0


BAD_FRAMES = {
    "nan gaze": ([np.nan, np.nan, 0.9, 0.0], np.ones(4), CENTRES),
    "inf gaze": ([np.inf, 240.0, 0.9, 0.0], np.ones(4), CENTRES),
    "zero confidence": ([320.0, 240.0, 0.0, 0.0], np.ones(4), CENTRES),
    "nan confidence": ([320.0, 240.0, np.nan, 0.0], np.ones(4), CENTRES),
    "nothing visible": ([320.0, 240.0, 0.9, 0.0], np.zeros(4), CENTRES),
    "nan visible": ([320.0, 240.0, 0.9, 0.0], np.full(4, np.nan), CENTRES),
    "nan centres": ([320.0, 240.0, 0.9, 0.0], np.ones(4), np.full((4, 2), np.nan)),
}


@pytest.mark.parametrize("kind", ["hmm", "kalman", "attention"])
@pytest.mark.parametrize("bad", BAD_FRAMES)
def test_likelihood_bad_frames_only_predict_and_are_counted(kind, bad):
    dut, context = make_likelihood(kind)
    # First some evidence, so that a prediction-only step is visible.
    dut.GetInputPort("gaze_point").FixValue(context, [320.0, 240.0, 0.9, 0.0])
    for k in range(10):
        step(dut, context, k * H)
    x = context.get_discrete_state(0).value().copy()
    gaze, visible, centres = BAD_FRAMES[bad]
    dut.GetInputPort("gaze_point").FixValue(context, np.asarray(gaze, dtype=float))
    dut.GetInputPort("object_visible").FixValue(context, visible)
    dut.GetInputPort("object_centres").FixValue(context, np.asarray(centres).ravel())
    step(dut, context, 10 * H)
    goal_filter = dut.goal_filter
    if kind == "attention":
        s = goal_filter.decay(AttentionState(x[:4], x[4:]), H)
        np.testing.assert_allclose(context.get_discrete_state(0).value(), np.r_[s.fast, s.slow],
                                   rtol=1e-12)
    elif kind == "kalman":
        s = goal_filter.step(KalmanState(x[:4], x[4:]), None, H)
        np.testing.assert_allclose(context.get_discrete_state(0).value(),
                                   np.r_[s.mean, s.variance], rtol=1e-12)
    else:
        np.testing.assert_allclose(context.get_discrete_state(0).value(),
                                   goal_filter.step(x, None, H), rtol=1e-12)
    out = likelihood_outputs(dut, context)
    assert out["rejected_frames"][0] == 1
    np.testing.assert_allclose(out["frame_distribution"], 0.25)
    for value in out.values():
        assert np.all(np.isfinite(value))


@pytest.mark.parametrize("kind", ["hmm", "kalman", "attention"])
@pytest.mark.parametrize("z", [1e4, 1e9, 1e308])
def test_likelihood_far_gaze_stays_finite(kind, z):
    dut, context = make_likelihood(kind)
    dut.GetInputPort("gaze_point").FixValue(context, [z, -z, 0.9, 0.0])
    for k in range(5):
        step(dut, context, k * H)
    for value in likelihood_outputs(dut, context).values():
        assert np.all(np.isfinite(value))
    assert dut.GetOutputPort("gaze_belief").Eval(context).sum() == pytest.approx(1.0)


def test_likelihood_takes_filter_params():
    dut = FixationGoalLikelihood(3, K, filter="kalman", filter_params={"q": 0.01, "r": 0.002})
    assert dut.goal_filter == KalmanGoalFilter(q=0.01, r=0.002)
    dut = FixationGoalLikelihood(3, K, filter="hmm", filter_params={"hazard_rate": 0.5})
    assert dut.goal_filter == HmmGoalFilter(hazard_rate=0.5)


def test_attention_likelihood_runs_the_pure_filter_with_the_fitted_parameters():
    dut, context = make_likelihood("attention")
    fitted = default_params()
    assert dut.goal_filter.params.sigma == pytest.approx(SIGMA_PX)
    assert dut.goal_filter.params.tau_fast_s == fitted.tau_fast_s
    z = CENTRES[1] + [4.0, 0.0]
    dut.GetInputPort("gaze_point").FixValue(context, [*z, 0.9, 0.0])
    dut.GetInputPort("robot_weight").FixValue(context, [0.25])
    for k in range(6):
        step(dut, context, k * H)
    pure = AttentionFilter(dut.goal_filter.params)
    state = pure.initial_state(4)
    frame = 0.75 * H * votes(np.hypot(*(CENTRES - z).T), SIGMA_PX, fitted.elsewhere_ratio)
    for _ in range(6):
        state = pure.accumulate(state, frame, H)
    np.testing.assert_allclose(context.get_discrete_state(0).value(), np.r_[state.fast, state.slow],
                               rtol=1e-12)
    np.testing.assert_allclose(dut.GetOutputPort("gaze_belief").Eval(context),
                               pure.distribution(state), rtol=1e-12)


def test_attention_ignores_objects_out_of_view():
    dut, context = make_likelihood("attention")
    dut.GetInputPort("object_visible").FixValue(context, [1.0, 0.0, 1.0, 1.0])
    dut.GetInputPort("gaze_point").FixValue(context, [*CENTRES[1], 0.9, 0.0])
    step(dut, context, 0.0)
    x = context.get_discrete_state(0).value()
    assert x[1] == 0.0 and x[5] == 0.0 and np.all(x[[0, 2, 3]] > 0.0)


# --- the three together ------------------------------------------------------------------

def test_eyes_localizer_and_likelihood_find_a_looked_at_goal():
    """Eyes that mostly look at goal 2, the projected localizer on their head pose, and the
    likelihood: the frames are consistent (X_WH is the camera, gaze_point is in its image)."""
    params = GazeUserParams(goal_fixation_share=0.9, end_effector_share=0.05,
                            other_objects_share=0.05, table_share=0.0, robot_share=0.0,
                            no_goal_fixation_trial_rate=0.0)
    builder = DiagramBuilder()
    eyes = builder.AddSystem(SimulatedEyes(params, 2, OBJECTS_W, TABLE_CENTER_W, TABLE_HALF,
                                           seed=11, period=H))
    camera = builder.AddSystem(GazeCamera(K, WIDTH, HEIGHT, H))
    localizer = builder.AddSystem(FiducialLocalizer(OBJECTS, {}, {}, OBJECTS_W, K, WIDTH,
                                                    HEIGHT, "projected", H))
    likelihood = builder.AddSystem(FixationGoalLikelihood(3, K, period=H, filter="hmm"))
    hand = builder.AddSystem(ConstantValueSource(AbstractValue.Make(translation(HAND_W))))
    twist = builder.AddSystem(ConstantVectorSource(np.zeros(6)))
    builder.Connect(hand.get_output_port(), eyes.GetInputPort("X_WE"))
    builder.Connect(twist.get_output_port(), eyes.GetInputPort("V_WE_user"))
    builder.Connect(eyes.GetOutputPort("X_WH"), localizer.GetInputPort("X_WC_true"))
    builder.Connect(eyes.GetOutputPort("gaze_direction_H"), camera.GetInputPort("gaze_direction_C"))
    builder.Connect(eyes.GetOutputPort("gaze_confidence"), camera.GetInputPort("gaze_confidence"))
    builder.Connect(camera.GetOutputPort("gaze_point"), likelihood.GetInputPort("gaze_point"))
    builder.Connect(localizer.GetOutputPort("object_centres"),
                    likelihood.GetInputPort("object_centres"))
    builder.Connect(localizer.GetOutputPort("object_visible"),
                    likelihood.GetInputPort("object_visible"))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    simulator.AdvanceTo(3.0)
    lik_context = likelihood.GetMyContextFromRoot(context)
    belief = likelihood.GetOutputPort("gaze_belief").Eval(lik_context)
    assert localizer.GetOutputPort("object_visible").Eval(
        localizer.GetMyContextFromRoot(context)).all()
    assert np.argmax(belief) == 2 and belief[2] > 0.6
    rejected = likelihood.GetOutputPort("rejected_frames").Eval(lik_context)[0]
    assert 1 <= rejected < 0.5 * 3.0 / H  # the first frame (nothing seen yet) and blinks
