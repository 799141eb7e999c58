"""Tests of drake-sa's LeafSystems, in Drake's style: build the system as ``dut``, fix its inputs,
then evaluate outputs or run its discrete update, and compare numbers."""

from __future__ import annotations

import logging
import math

import numpy as np
import pytest
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RigidTransform, RotationMatrix

from drake_sa.humans.joystick import joystick_scaling
from drake_sa.humans.systems.joystick_input import JoystickInput
from drake_sa.humans.systems.joystick_user_model import JoystickUserModel
from drake_sa.robot.systems.end_effector_pose import EndEffectorPose
from drake_sa.robot.systems.twist_to_pose_target import TwistToPoseTarget
from drake_sa.sim.scenario import UserConfig, load_scenario
from drake_sa.sim.station import build_station

EE_FRAME = "j2s7s300_end_effector"
#: Kinova's DH check configuration and its end-effector position in the base (= world) frame.
Q_CHECK = np.array([1.80, 3.44, 3.14, 0.76, 4.63, 4.49, 5.03, 0.0, 0.0, 0.0])
P_CHECK = np.array([0.2148, -0.2670, 0.5047])


def rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@pytest.fixture(scope="module")
def station():
    return build_station(load_scenario())


# --- JoystickInput ---------------------------------------------------------------------------

def make_joystick():
    # Scaling of the reference: 0.2 m/s and 0.4 rad/s at full deflection, 40 Hz.
    dut = JoystickInput(joystick_scaling(0.2, 0.4), 0.025)
    context = dut.CreateDefaultContext()
    return dut, context


def sample(dut, context, deflection):
    """Fixes the deflection and runs the periodic update once; returns (twist, rejected)."""
    dut.GetInputPort("deflection").FixValue(context, np.asarray(deflection, dtype=float))
    context.SetDiscreteState(dut.EvalUniquePeriodicDiscreteUpdate(context))
    return (dut.GetOutputPort("V_WE_user").Eval(context).copy(),
            int(dut.GetOutputPort("rejected_count").Eval(context)[0]))


def test_joystick_input_ports_and_period():
    dut, context = make_joystick()
    assert dut.num_input_ports() == 1 and dut.num_output_ports() == 2
    attribute = dut.GetUniquePeriodicDiscreteUpdateAttribute()
    assert (attribute.period_sec(), attribute.offset_sec()) == (0.025, 0.0)
    # Zero before the first sample.
    np.testing.assert_array_equal(dut.GetOutputPort("V_WE_user").Eval(context), np.zeros(6))
    np.testing.assert_array_equal(dut.GetOutputPort("rejected_count").Eval(context), [0.0])


def test_joystick_input_scales_a_valid_deflection():
    dut, context = make_joystick()
    twist, rejected = sample(dut, context, [0.5, 0, 0, 1, -0.5, 0])
    # [0.5·0.4, 0, 0, 1·0.2, -0.5·0.2, 0] = [0.2, 0, 0, 0.2, -0.1, 0].
    np.testing.assert_allclose(twist, [0.2, 0, 0, 0.2, -0.1, 0], rtol=0, atol=1e-15)
    assert rejected == 0


def test_joystick_input_accepts_float_noise_past_full_scale():
    dut, context = make_joystick()
    twist, rejected = sample(dut, context, [0, 0, -(1 + 1e-7), 1 + 1e-7, 0, 0])
    np.testing.assert_allclose(twist, [0, 0, -0.4, 0.2, 0, 0], rtol=0, atol=1e-15)  # clipped
    assert rejected == 0


def test_joystick_input_rejects_bad_samples_and_warns_once(caplog):
    dut, context = make_joystick()
    good = [0.5, 0, 0, 1, -0.5, 0]
    sample(dut, context, good)
    bad_samples = [[np.nan, 0, 0, 0.5, 0, 0], [0, 0, 0, np.inf, 0, 0], [0, 0, 0, 0, -np.inf, 0],
                   [0, 0, 0, 1.5, 0, 0], [0, -1.5, 0, 0, 0, 0]]
    with caplog.at_level(logging.WARNING, logger="drake_sa"):
        for n, bad in enumerate(bad_samples, start=1):
            twist, rejected = sample(dut, context, bad)
            np.testing.assert_array_equal(twist, np.zeros(6))  # the arm holds still
            assert rejected == n
        # A good sample after bad ones goes through again; the count stays.
        twist, rejected = sample(dut, context, good)
        np.testing.assert_allclose(twist, [0.2, 0, 0, 0.2, -0.1, 0], atol=1e-15)
        assert rejected == len(bad_samples)
        sample(dut, context, [0, 0, 0, 0, 0, 2.0])
    warnings = [r for r in caplog.records if r.levelno == logging.WARNING
                and r.name == "drake_sa.humans.systems.joystick_input"]
    assert len(warnings) == 1
    assert "rejected a bad deflection" in warnings[0].getMessage()
    assert "nan" in warnings[0].getMessage()
    assert int(dut.GetOutputPort("rejected_count").Eval(context)[0]) == len(bad_samples) + 1


# --- TwistToPoseTarget -----------------------------------------------------------------------

@pytest.fixture
def twist_to_pose(station):
    dut = TwistToPoseTarget(station.control_plant, "world", EE_FRAME, 0.025)
    context = dut.CreateDefaultContext()
    dut.GetInputPort("q_commanded").FixValue(context, Q_CHECK)
    return dut, context


def X_AE_at(station, q) -> RigidTransform:
    plant = station.control_plant
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q)
    return plant.GetFrameByName(EE_FRAME).CalcPoseInWorld(context)


def desired(dut, context, twist) -> RigidTransform:
    dut.GetInputPort("V_AE_command").FixValue(context, np.asarray(twist, dtype=float))
    return dut.GetOutputPort("X_AE_desired").Eval(context)


def test_twist_to_pose_zero_twist_holds_the_commanded_pose(station, twist_to_pose):
    dut, context = twist_to_pose
    X = desired(dut, context, np.zeros(6))
    X_AE = X_AE_at(station, Q_CHECK)
    # Kinova's DH check: at Q_CHECK the end effector is at (0.2148, -0.2670, 0.5047) m (0.1 mm rounding).
    np.testing.assert_allclose(X_AE.translation(), P_CHECK, atol=1e-4)
    np.testing.assert_allclose(X.GetAsMatrix4(), X_AE.GetAsMatrix4(), atol=1e-14)


def test_twist_to_pose_pure_translation(station, twist_to_pose):
    dut, context = twist_to_pose
    X = desired(dut, context, [0, 0, 0, 0.2, -0.1, 0.04])
    X_AE = X_AE_at(station, Q_CHECK)
    # v·dt = [0.2, -0.1, 0.04] · 0.025 = [0.005, -0.0025, 0.001] m.
    np.testing.assert_allclose(X.translation(), X_AE.translation() + [0.005, -0.0025, 0.001],
                               atol=1e-14)
    np.testing.assert_allclose(X.translation(), P_CHECK + [0.005, -0.0025, 0.001], atol=1e-4)
    np.testing.assert_allclose(X.rotation().matrix(), X_AE.rotation().matrix(), atol=1e-14)


def test_twist_to_pose_rotation_about_world_z(station, twist_to_pose):
    dut, context = twist_to_pose
    X = desired(dut, context, [0, 0, 0.4, 0, 0, 0])
    X_AE = X_AE_at(station, Q_CHECK)
    # ω·dt = 0.4 · 0.025 = 0.01 rad about world z, pre-multiplied (a world-frame twist), about
    # E's origin so the position stays.
    np.testing.assert_allclose(X.rotation().matrix(), rot_z(0.01) @ X_AE.rotation().matrix(),
                               atol=1e-14)
    np.testing.assert_allclose(X.translation(), X_AE.translation(), atol=1e-14)


def test_twist_to_pose_rotation_about_a_general_axis(station, twist_to_pose):
    dut, context = twist_to_pose
    omega = np.array([0.3, -0.2, 0.1])
    X = desired(dut, context, [*omega, 0.1, 0, 0])
    R = X_AE_at(station, Q_CHECK).rotation().matrix()
    # Rodrigues for φ = ω dt: exp([φ]×) = I + sin|φ|/|φ| [φ]× + (1 - cos|φ|)/|φ|² [φ]×².
    phi = omega * 0.025
    angle = np.linalg.norm(phi)
    K = np.array([[0, -phi[2], phi[1]], [phi[2], 0, -phi[0]], [-phi[1], phi[0], 0]])
    exp_phi = np.eye(3) + math.sin(angle) / angle * K + (1 - math.cos(angle)) / angle**2 * K @ K
    np.testing.assert_allclose(X.rotation().matrix(), exp_phi @ R, atol=1e-14)
    np.testing.assert_allclose(X.translation(), X_AE_at(station, Q_CHECK).translation()
                               + [0.0025, 0, 0], atol=1e-14)


def test_twist_to_pose_follows_the_commanded_configuration(station, twist_to_pose):
    dut, context = twist_to_pose
    q = station.q0
    dut.GetInputPort("q_commanded").FixValue(context, q)
    X = desired(dut, context, [0, 0, 0, 0, 0, -0.2])
    np.testing.assert_allclose(X.translation(), X_AE_at(station, q).translation() + [0, 0, -0.005],
                               atol=1e-14)


# --- EndEffectorPose -------------------------------------------------------------------------

def test_end_effector_pose(station):
    plant = station.plant
    body = plant.GetBodyByName(EE_FRAME)
    dut = EndEffectorPose(body)
    context = dut.CreateDefaultContext()
    # 120 degrees about (1, 1, 1)/√3: the quaternion is [cos 60°, sin 60°/√3 · (1, 1, 1)]
    # = [0.5, 0.5, 0.5, 0.5] and the matrix maps x → y → z → x.
    R = RotationMatrix(np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]))
    X_WE = RigidTransform(R, [0.4, -0.1, 0.3])
    poses = [RigidTransform([float(i), 0.0, 0.0]) for i in range(plant.num_bodies())]
    poses[int(body.index())] = X_WE
    dut.GetInputPort("body_poses").FixValue(context, poses)
    np.testing.assert_allclose(dut.GetOutputPort("pose").Eval(context),
                               [0.4, -0.1, 0.3, 0.5, 0.5, 0.5, 0.5], atol=1e-15)
    X = dut.GetOutputPort("X_WE").Eval(context)
    np.testing.assert_array_equal(X.GetAsMatrix4(), X_WE.GetAsMatrix4())
    # A second pose: 90 degrees about z, quaternion [cos 45°, 0, 0, sin 45°].
    poses[int(body.index())] = RigidTransform(RotationMatrix.MakeZRotation(np.pi / 2), [0, 0, 1])
    dut.GetInputPort("body_poses").FixValue(context, poses)
    h = math.sqrt(0.5)
    np.testing.assert_allclose(dut.GetOutputPort("pose").Eval(context), [0, 0, 1, h, 0, 0, h],
                               atol=1e-15)


def test_end_effector_pose_in_the_station_is_the_frame_pose(station):
    # The station reads the pose of the frame's body: that is the frame only if E is a body frame.
    frame = station.plant.GetFrameByName(EE_FRAME)
    assert frame.index() == frame.body().body_frame().index()
    context = station.diagram.CreateDefaultContext()
    station.initialize(context)
    pose = station.diagram.GetOutputPort("ee_pose").Eval(context)
    X_WE = frame.CalcPoseInWorld(station.plant.GetMyContextFromRoot(context))
    np.testing.assert_allclose(pose[:3], X_WE.translation(), atol=1e-14)
    q = Quaternion(pose[3:] / np.linalg.norm(pose[3:]))
    np.testing.assert_allclose(RotationMatrix(q).matrix(), X_WE.rotation().matrix(), atol=1e-12)


# --- JoystickUserModel -----------------------------------------------------------------------

def user_deflection(p_WT, R_WT, X_WE, linear_gain=10.0, angular_gain=4.0):
    # The reference's scripted user, straight at the target (no pre-grasp line-up).
    user = UserConfig(linear_gain=linear_gain, angular_gain=angular_gain, approach_standoff=0.0)
    dut = JoystickUserModel(np.asarray(p_WT), np.asarray(R_WT), user, scripted=True)
    context = dut.CreateDefaultContext()
    dut.GetInputPort("X_WE").FixValue(context, X_WE)
    return dut.GetOutputPort("deflection").Eval(context).copy()


def test_user_saturates_far_from_the_target():
    p, R = np.array([0.4, 0.0, 0.3]), rot_x(np.pi)  # hand pointing down
    # Target 0.5 m away along (0.6, 0.8, 0), turned 0.5 rad about world z.
    p_T, R_T = p + [0.3, 0.4, 0.0], rot_z(0.5) @ R
    deflection = user_deflection([p_T], [R_T], RigidTransform(RotationMatrix(R), p))
    # 10 · 0.5 m = 5 and 4 · 0.5 rad = 2, both clipped to norm 1 along the error.
    np.testing.assert_allclose(deflection, [0, 0, 1, 0.6, 0.8, 0], atol=1e-12)


def test_user_is_proportional_near_the_target():
    p, R = np.array([0.5, 0.1, 0.2]), rot_z(0.3)
    p_T, R_T = p + [0.02, -0.01, 0.005], rot_x(0.1) @ R
    deflection = user_deflection([p_T], [R_T], RigidTransform(RotationMatrix(R), p))
    # v: 10 · [0.02, -0.01, 0.005] = [0.2, -0.1, 0.05] (norm 0.23 < 1); ω: 4 · 0.1 · x = 0.4 x.
    np.testing.assert_allclose(deflection, [0.4, 0, 0, 0.2, -0.1, 0.05], atol=1e-12)
    # Gains scale it linearly.
    half = user_deflection([p_T], [R_T], RigidTransform(RotationMatrix(R), p), 5.0, 2.0)
    np.testing.assert_allclose(half, 0.5 * deflection, atol=1e-12)


def test_user_steers_toward_the_best_target():
    p, R = np.array([0.4, 0.0, 0.3]), np.eye(3)
    # Two targets with the hand's own orientation: one 0.05 m in -y, one 0.3 m in +x.
    p_WT = [p + [0.3, 0.0, 0.0], p + [0.0, -0.05, 0.0]]
    R_WT = [R, R]
    deflection = user_deflection(p_WT, R_WT, RigidTransform(RotationMatrix(R), p))
    # Toward the near one: 10 · 0.05 = 0.5 along -y; no rotation needed.
    np.testing.assert_allclose(deflection, [0, 0, 0, 0, -0.5, 0], atol=1e-12)
    # At the target itself the user lets go.
    at_target = user_deflection(p_WT, R_WT, RigidTransform(RotationMatrix(R), p_WT[1]))
    np.testing.assert_allclose(at_target, np.zeros(6), atol=1e-12)


def test_user_deflection_reduces_the_error():
    # A small step of the commanded twist (through the joystick scaling) moves toward the target.
    p, R = np.array([0.45, 0.05, 0.25]), rot_x(np.pi) @ rot_z(0.2)
    p_T, R_T = np.array([0.6, -0.2, 0.1]), rot_x(np.pi)
    d = user_deflection([p_T], [R_T], RigidTransform(RotationMatrix(R), p))
    assert np.all(np.abs(d) <= 1.0 + 1e-12)
    twist = d * joystick_scaling(0.2, 0.4)
    p_next = p + twist[3:] * 0.025
    assert np.linalg.norm(p_T - p_next) < np.linalg.norm(p_T - p)
    # Direction of v is the direction of the error.
    np.testing.assert_allclose(d[3:] / np.linalg.norm(d[3:]),
                               (p_T - p) / np.linalg.norm(p_T - p), atol=1e-12)
