"""The servo's reference asks for no speed past the joints' limits, starts and stops the joints
within their acceleration limits, and restarts with the following-error guard without the
velocity spike that Drake's interpolator made of the re-seed."""

from __future__ import annotations

import logging

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.primitives import StateInterpolatorWithDiscreteDerivative

from drake_sa.robot.systems.servo_reference import (
    ACCELERATION_PER_SPEED_LIMIT,
    CONTACT_HOLD_S,
    ServoReference,
    pushed,
    ramp_acceleration,
    ramp_at,
    reference_velocity,
    servo_acceleration,
    speed_limited,
    stopping_point,
)
from drake_sa.sim.scenario import load_scenario
from drake_sa.sim.station import build_station
from drake_sa.sim.trial import joint_limit_metrics

PERIOD = 0.025
V_MAX = np.array([0.6, 0.8])
V_REF = 0.95 * V_MAX
A_MAX = ACCELERATION_PER_SPEED_LIMIT * V_MAX
KP, KD = np.array([400.0, 100.0]), np.array([40.0, 10.0])
LOWER, UPPER = np.array([-np.inf, 0.5]), np.array([np.inf, 5.0])


def implied_speed(x_desired, q):
    """The speed the PD servo drives a joint toward: v_d + (kp/kd)·(q_d − q)."""
    return x_desired[2:] + KP / KD * (x_desired[:2] - q)


def velocity(q0, v0, u, w):
    return reference_velocity(np.asarray(q0, float), np.asarray(v0, float),
                              np.asarray(u, float), np.asarray(w, float), PERIOD, V_REF, A_MAX,
                              LOWER, UPPER)


def test_the_reference_velocity_follows_differential_ik_within_the_limits():
    w = np.array([0.3, -0.4])
    q0 = np.array([1.0, 2.0])
    # On its track: differential IK's velocity, exactly.
    np.testing.assert_allclose(velocity(q0, w, q0 + w * PERIOD, w), w)
    # From rest toward full speed: one period's worth of acceleration.
    np.testing.assert_allclose(velocity(q0, [0.0, 0.0], q0 + V_REF * PERIOD, V_REF),
                               A_MAX * PERIOD)
    # Never past its cap, however far behind it is.
    np.testing.assert_allclose(velocity(q0, V_REF, q0 + 1.0, V_REF), V_REF)
    # 2 mm from joint 2's upper limit at 0.5 rad/s: it brakes, as hard as allowed.
    v = velocity([0.0, 4.998], [0.0, 0.5], [0.0, 5.2], [0.0, 0.76])
    assert v[1] == pytest.approx(0.5 - A_MAX[1] * PERIOD)


def test_the_ramp_is_continuous_and_stops_where_braking_ends():
    q0, v0, v1 = np.array([1.0, 2.0]), np.array([0.2, -0.4]), np.array([0.3, -0.2])
    np.testing.assert_allclose(ramp_at(q0, v0, v1, 0.0, PERIOD), np.concatenate([q0, v0]))
    np.testing.assert_allclose(ramp_at(q0, v0, v1, 1.0, PERIOD),
                               np.concatenate([q0 + (v0 + v1) / 2 * PERIOD, v1]))
    np.testing.assert_allclose(ramp_at(q0, v0, v1, 3.0, PERIOD), ramp_at(q0, v0, v1, 1, PERIOD))
    np.testing.assert_allclose(stopping_point(q0, v0, A_MAX), q0 + [0.2 * 0.2, -0.4 * 0.4]
                               / (2 * A_MAX))


def test_the_ramps_acceleration_is_its_velocity_change_over_the_period():
    # (0.3 − 0.2) / 0.025 = 4 and (−0.2 + 0.4) / 0.025 = 8 rad/s².
    np.testing.assert_allclose(ramp_acceleration(np.array([0.2, -0.4]), np.array([0.3, -0.2]),
                                                 PERIOD), [4.0, 8.0])
    q0, v0, v1 = np.array([1.0, 2.0]), np.array([0.2, -0.4]), np.array([0.3, -0.2])
    a = ramp_acceleration(v0, v1, PERIOD)
    np.testing.assert_allclose(ramp_at(q0, v0, v1, 0.5, PERIOD)[2:], v0 + a * PERIOD / 2)


def test_the_speed_limit_bounds_what_the_position_error_adds():
    rng = np.random.default_rng(0)
    for _ in range(200):
        q = rng.uniform(-3, 3, 2)
        x = np.concatenate([q + rng.normal(0, 0.1, 2), rng.normal(0, 1.0, 2)])
        limited = speed_limited(x, q, KP, KD, V_MAX)
        assert np.all(np.abs(implied_speed(limited, q)) <= V_MAX + 1e-12)
        assert np.all(np.abs(limited[2:]) <= V_MAX)
    # A reference the servo can follow within the limits is left as it is.
    q = np.array([0.5, 0.5])
    x = np.array([0.501, 0.499, 0.3, -0.3])
    np.testing.assert_array_equal(speed_limited(x, q, KP, KD, V_MAX), x)
    # 0.05 rad behind at 0.95 of the limit: unclipped the servo would ask for 1.8x the limit.
    x = np.array([0.55, 0.5, 0.95 * 0.6, 0.0])
    assert implied_speed(x, q)[0] == pytest.approx(1.8 * 0.6, rel=0.01)
    assert implied_speed(speed_limited(x, q, KP, KD, V_MAX), q)[0] == pytest.approx(0.6)


class Reference:
    """A ServoReference driven by hand, one control tick at a time."""

    def __init__(self, q0, contact_speed_fraction=None):
        self.dut = ServoReference(PERIOD, V_MAX, V_REF, KP, KD, LOWER, UPPER,
                                  contact_speed_fraction)
        self.context = self.dut.CreateDefaultContext()
        self.fixed = {name: self.dut.GetInputPort(name).FixValue(
            self.context, np.zeros(self.dut.GetInputPort(name).size()))
            for name in ("q_commanded", "restart_state", "robot_state", "external_torque", "stop")}
        self.reseed = self.dut.GetInputPort("use_robot_state").FixValue(self.context, False)
        self.dut.set_initial_position(self.context, q0)
        self.set(q_commanded=q0, robot_state=np.concatenate([q0, np.zeros(2)]))
        self.k = 0

    def set(self, **values):
        for name, value in values.items():
            self.fixed[name].GetMutableData().set_value(np.asarray(value, float))

    def tick(self, next_command, reseed=False):
        """The update at tick k (differential IK's too: its output becomes ``next_command``)."""
        self.context.SetTime(self.k * PERIOD)
        self.reseed.GetMutableData().set_value(reseed)
        self.context.SetDiscreteState(self.dut.EvalUniquePeriodicDiscreteUpdate(self.context))
        self.reseed.GetMutableData().set_value(False)
        self.set(q_commanded=next_command)
        self.k += 1

    def desired(self, fraction=0.0):
        self.context.SetTime((self.k - 1 + fraction) * PERIOD)
        return self.dut.GetOutputPort("desired_state").Eval(self.context).copy()

    def servo(self, q, substeps=10):
        """Moves an arm at ``q`` through the period as the PD servo would (inertia aside, at
        v_d + (kp/kd)·(q_d − q)); returns its largest speed over the limits."""
        ratio = 0.0
        for i in range(1, substeps + 1):
            x = self.desired(i / substeps)
            v = implied_speed(x, q)
            q = q + v * PERIOD / substeps
            self.set(robot_state=np.concatenate([q, v]))
            ratio = max(ratio, np.max(np.abs(v) / V_MAX))
        return q, ratio


def test_the_reference_tracks_differential_ik_and_restarts_with_the_guard():
    q0 = np.array([1.0, 2.0])
    ref = Reference(q0)
    w = np.array([0.5, -0.6])  # near the cap, from rest
    u, q = q0.copy(), q0.copy()
    for _ in range(40):
        u = u + w * PERIOD
        ref.tick(u)
        assert np.all(np.abs(ref.desired(0.5)[2:]) <= V_REF + 1e-12)
        q, ratio = ref.servo(q)
        # The servo is asked for no more than the reference's cap, 0.95 of the limits: the
        # rest is headroom for what the arm does beyond it.
        assert ratio <= 0.95 + 1e-12
    np.testing.assert_allclose(ref.desired(1.0), np.concatenate([u, w]), atol=1e-3)
    np.testing.assert_allclose(q, u, atol=2e-3)
    # The guard re-seeds differential IK 0.3 rad back, at the measured arm (at rest): the
    # reference starts again there, with no velocity spike (Drake's interpolator derives one
    # from the jump, see below).
    held_back = u - [0.3, 0.0]
    ref.set(robot_state=np.concatenate([held_back, np.zeros(2)]),
            restart_state=np.concatenate([held_back, np.zeros(2)]))
    ref.tick(held_back + w * PERIOD, reseed=True)
    x = ref.desired(0.0)
    np.testing.assert_allclose(x, np.concatenate([held_back, np.zeros(2)]))
    assert np.all(np.abs(ref.desired(1.0)[2:]) <= A_MAX * PERIOD + 1e-12)


def test_a_push_counts_as_contact_past_five_percent_of_the_limit_through_the_damping():
    moved = np.array([True, True])
    # |τ|/kd over the limit: 1.3 N·m / 40 / 0.6 = 0.054 on joint 1; 1.1 N·m gives 0.046.
    assert pushed([1.3, 0.0], KD, V_MAX, moved)
    assert not pushed([-1.1, 0.0], KD, V_MAX, moved)
    assert pushed([0.0, -0.41], KD, V_MAX, moved)  # 0.41 / 10 / 0.8 = 0.051
    # A held joint (a finger gripping) never counts.
    assert not pushed([0.0, 50.0], KD, V_MAX, np.array([True, False]))


def test_in_contact_the_reference_slows_to_half_the_limits_for_the_hold():
    q0 = np.array([1.0, 2.0])
    ref = Reference(q0, contact_speed_fraction=0.5)
    w = V_REF  # differential IK asks for the reference's cap on both joints
    u = q0.copy()
    speeds = []
    for k in range(120):  # 3 s
        if k == 40:  # 1 s in: a push on joint 2, 0.1 of its limit through kd, for one tick
            ref.set(external_torque=[0.0, 0.1 * KD[1] * V_MAX[1]])
        elif k == 41:
            ref.set(external_torque=[0.0, 0.0])
        u = u + w * PERIOD
        ref.tick(u)
        # The servo's bound never asks for more than the reference does.
        assert np.all(np.abs(ref.desired(0.5)[2:]) <= V_REF + 1e-12)
        speeds.append(np.abs(ref.desired(1.0)[2:]) / V_MAX)
    speeds = np.array(speeds)
    np.testing.assert_allclose(speeds[39], 0.95)  # at the cap before the push
    # The contact check at tick 40 reads the push: that period brakes both joints by 0.25 of
    # their limits (10/s × 0.025 s, the acceleration limit), the next reaches half the limits,
    # and they stay there until the 0.5 s hold ends with period 58 (at 1.5 s); then back up at
    # the same rate.
    hold = round(CONTACT_HOLD_S / PERIOD)
    np.testing.assert_allclose(speeds[40], 0.7)
    np.testing.assert_allclose(speeds[41:39 + hold], 0.5)
    np.testing.assert_allclose(speeds[39 + hold:41 + hold], [[0.75, 0.75], [0.95, 0.95]])
    np.testing.assert_allclose(speeds[-1], 0.95)
    # Without the slowing down the push changes nothing.
    ref = Reference(q0)
    u = q0.copy()
    for k in range(60):
        ref.set(external_torque=[0.0, 0.1 * KD[1] * V_MAX[1]] if k == 40 else [0.0, 0.0])
        u = u + w * PERIOD
        ref.tick(u)
        if k >= 39:
            np.testing.assert_allclose(np.abs(ref.desired(1.0)[2:]) / V_MAX, 0.95)


def test_contact_is_looked_for_every_plant_step_not_only_every_control_tick():
    def speed_after_a_push(contact_check_period):
        dut = ServoReference(PERIOD, V_MAX, V_REF, KP, KD, LOWER, UPPER, 0.5,
                             contact_check_period)
        simulator = Simulator(dut)
        context = simulator.get_mutable_context()
        q0 = np.array([1.0, 2.0])
        dut.set_initial_position(context, q0)
        ports = {name: dut.GetInputPort(name).FixValue(context, value) for name, value in (
            ("q_commanded", q0 + 10.0), ("restart_state", np.zeros(4)),
            ("robot_state", np.concatenate([q0, np.zeros(2)])), ("external_torque", np.zeros(2)),
            ("stop", [0.0]))}
        dut.GetInputPort("use_robot_state").FixValue(context, False)
        simulator.AdvanceTo(1.001)  # long at the cap, 10 rad ahead; a period began at 1 s
        ports["external_torque"].GetMutableData().set_value([0.0, 0.1 * KD[1] * V_MAX[1]])
        simulator.AdvanceTo(1.005)
        return np.abs(dut.GetOutputPort("desired_state").Eval(context)[2:]) / V_MAX

    # Checked every 2 ms, the push is seen at 1.002 s and the period ramps down toward 0.7 of
    # the limits instead: 0.95 − 0.25 × (0.005 / 0.025) = 0.90 at 1.005 s. Checked at the
    # control ticks alone it runs on at the cap until the next, at 1.025 s.
    np.testing.assert_allclose(speed_after_a_push(0.002), 0.90)
    np.testing.assert_allclose(speed_after_a_push(None), 0.95)


def test_the_reference_gives_its_acceleration_for_the_feed_forward():
    q0 = np.array([1.0, 2.0])
    ref = Reference(q0)
    out = ref.dut.GetOutputPort("desired_acceleration")
    # From rest toward full speed: as hard as allowed, 10/s × [0.6, 0.8] = [6, 8] rad/s².
    ref.tick(q0 + V_REF * PERIOD)
    ref.desired(0.5)
    np.testing.assert_allclose(out.Eval(ref.context), [6.0, 8.0])
    # Along at the speed it has: none.
    ref = Reference(q0)
    w = np.array([0.1, -0.1])
    u = q0.copy()
    for _ in range(80):  # 2 s: the catch-up on the start's lag (0.1 s time constant) is over
        u = u + w * PERIOD
        ref.tick(u)
    ref.desired(0.5)
    np.testing.assert_allclose(ref.dut.GetOutputPort("desired_acceleration").Eval(ref.context),
                               [0.0, 0.0], atol=1e-6)


def test_where_the_speed_limit_clips_the_servo_is_fed_no_acceleration():
    q = np.array([0.5, 0.5])
    a = np.array([6.0, -8.0])
    # Joint 1 0.05 rad behind at 0.95 of its limit: clipped, its servo drives toward the bound,
    # a constant speed; joint 2, on its reference, keeps the reference's acceleration.
    x = np.array([0.55, 0.5, 0.95 * 0.6, 0.1])
    limited = speed_limited(x, q, KP, KD, V_MAX)
    np.testing.assert_array_equal(servo_acceleration(a, x, limited), [0.0, -8.0])
    # Nothing clipped: the reference's acceleration as it is.
    x = np.array([0.501, 0.499, 0.3, -0.3])
    np.testing.assert_array_equal(servo_acceleration(a, x, speed_limited(x, q, KP, KD, V_MAX)),
                                  a)


def test_an_arm_held_behind_the_reference_is_not_pushed_on_by_its_acceleration():
    q0 = np.array([1.0, 2.0])
    ref = Reference(q0)
    for k in range(1, 4):  # differential IK at its cap from rest: the reference speeds up
        ref.tick(q0 + V_REF * PERIOD * k)
    acceleration = ref.dut.GetOutputPort("desired_acceleration")
    # The arm held where it started, late in the third period: the reference is 16 mrad ahead
    # of it, the servo is given the bound, and nothing is fed forward.
    np.testing.assert_allclose(implied_speed(ref.desired(0.9), q0), V_REF)
    np.testing.assert_array_equal(acceleration.Eval(ref.context), [0.0, 0.0])
    # The arm nearer the reference: the servo follows it, at its acceleration (as hard as
    # allowed).
    ref.set(robot_state=ref.desired(0.9))
    np.testing.assert_allclose(acceleration.Eval(ref.context), A_MAX)


def test_teleop_seed_5_keeps_joint_1_within_its_speed_limit():
    """The default scenario's teleop trial of seed 5: diff IK's joint 1 at its cap, the arm held
    at the servo's bound while the reference ran ahead, then the reference's acceleration fed
    forward on top took joint 1 to 1.006× its limit at t = 3.9 s (one violation). Only the
    first 4 s, which hold that moment."""
    logging.disable(logging.WARNING)
    try:
        from drake_sa.sim.trial import run_trial

        scenario = load_scenario(overrides={"seed": ("--seed", 5), "duration": ("--duration", 4.0)})
        metrics = run_trial(scenario, "teleop").metrics
    finally:
        logging.disable(logging.NOTSET)
    assert metrics["joint_speed_violations"] == [0] * 7
    assert max(metrics["max_joint_speed_ratio"]) <= 0.95


def test_a_joint_held_still_keeps_the_limit_as_its_servo_bound():
    # A cap of 0 (the fingers): the servo may still pull the joint back to where it is held,
    # up to kd/kp · v_max = 0.1 s × 0.8 rad/s = 0.08 rad from the measured position.
    dut = ServoReference(PERIOD, V_MAX, np.array([0.57, 0.0]), KP, KD, LOWER, UPPER)
    context = dut.CreateDefaultContext()
    dut.set_initial_position(context, np.array([1.0, 2.0]))
    for name, value in (("q_commanded", [1.0, 2.0]), ("restart_state", np.zeros(4)),
                        ("robot_state", [1.0, 2.05, 0.0, 0.0]), ("external_torque", [0.0, 0.0]),
                        ("stop", [0.0])):
        dut.GetInputPort(name).FixValue(context, np.asarray(value, float))
    dut.GetInputPort("use_robot_state").FixValue(context, False)
    np.testing.assert_allclose(dut.GetOutputPort("desired_state").Eval(context),
                               [1.0, 2.0, 0.0, 0.0])


def test_drakes_interpolator_turns_the_re_seed_into_a_velocity_spike():
    """The cause on main, kept as evidence: the same jump of 0.3 rad, differentiated."""
    dut = StateInterpolatorWithDiscreteDerivative(2, PERIOD, suppress_initial_transient=False)
    context = dut.CreateDefaultContext()
    command = dut.get_input_port().FixValue(context, [1.01, 1.99])
    dut.set_initial_position(context, [1.0, 2.0])
    for q in ([1.01, 1.99], [0.72, 1.99]):  # the guard moved the command back to the arm
        command.GetMutableData().set_value(np.array(q))
        context.SetDiscreteState(dut.EvalUniquePeriodicDiscreteUpdate(context))
    command.GetMutableData().set_value(np.array([0.73, 1.99]))  # differential IK's next
    desired = dut.get_output_port().Eval(context)
    # The position is the next command's, the velocity the jump's before it: −11.6 rad/s.
    assert desired[0] == 0.73 and desired[2] == pytest.approx((0.72 - 1.01) / PERIOD)
    assert abs(desired[2]) > 10 * V_MAX[0]


def test_a_stop_brings_the_arm_to_rest_from_where_it_was_measured_and_holds_it():
    q0 = np.array([1.0, 2.0])
    ref = Reference(q0)
    measured = np.array([1.002, 2.001, 0.3, -0.4])
    ref.set(robot_state=measured, stop=[1.0])
    ref.tick(q0 + 0.01)
    rest = stopping_point(measured[:2], measured[2:], A_MAX)
    speeds, q = [], measured[:2]
    for _ in range(30):
        ref.tick(q0 + 0.5)  # whatever differential IK does from now on
        speeds.append(np.abs(ref.desired(0.5)[2:]))
        q, ratio = ref.servo(q)
        assert ratio <= 1.0 + 1e-12
    assert np.all(np.diff(np.array(speeds), axis=0) <= 1e-12)  # it only slows down
    np.testing.assert_allclose(ref.desired(1.0), np.concatenate([rest, np.zeros(2)]), atol=1e-3)
    np.testing.assert_allclose(q, rest, atol=1e-3)


@pytest.fixture(scope="module")
def pressed_station():
    """The station alone, its hand driven down onto the table and along it, twisting, for 4 s,
    with the protection zone over the table off: held back by the table (as an object can hold
    it back), the arm lags its command until the guard re-seeds differential IK. Returns the
    largest measured speed of each arm joint over its limit, sampled every tick, and the
    station's counts."""
    logging.disable(logging.WARNING)
    try:
        scenario = load_scenario()
        scenario.robot.table_clearance = None
        station = build_station(scenario)
        simulator = Simulator(station.diagram)
        context = simulator.get_mutable_context()
        station.initialize(context)
        station.diagram.GetInputPort("V_WE_command").FixValue(
            context, [0.0, 0.0, 0.0, 0.1, 0.1, -0.2])
        v_max = station.control_plant.GetVelocityUpperLimits()[:7]
        robot_state = station.diagram.GetOutputPort("robot_state")
        ratio = np.zeros(7)
        for k in range(1, 161):
            simulator.AdvanceTo(k * PERIOD)
            ratio = np.maximum(ratio, np.abs(robot_state.Eval(context)[10:17]) / v_max)

        resets = station.diagram.GetOutputPort("following_error_resets").Eval(context)[0]
        return ratio, resets, joint_limit_metrics(station.monitor, context)
    finally:
        logging.disable(logging.NOTSET)


def test_a_held_back_arm_is_not_flung_when_the_guard_re_seeds(pressed_station):
    ratio, resets, _ = pressed_station
    assert resets >= 1  # the situation the guard is for
    # On main this reached 4.3x (joint 4): the interpolator's velocity spike at the re-seed.
    assert np.all(ratio <= 1.05), ratio


def test_the_monitor_saw_what_the_test_saw(pressed_station):
    ratio, _, metrics = pressed_station
    # It samples the arm at the same ticks, before rather than after the plant's step there.
    np.testing.assert_allclose(metrics["max_joint_speed_ratio"], ratio, atol=0.05)
    assert not metrics["safety_stop"] and metrics["safety_stop_time_s"] is None
    assert metrics["joint_speed_violations"] == [0] * 7
    assert metrics["joint_position_violations"] == [0] * 7


def test_a_bad_reference_is_refused():
    with pytest.raises(ValueError, match="kp"):
        ServoReference(PERIOD, V_MAX, V_REF, KP, np.zeros(2), LOWER, UPPER)


@pytest.fixture(scope="module")
def folded_station():
    """The station alone, the twist that folds joint 4 at 0.5 rad/s at home held for 1.8 s: the
    elbow folds at full speed into its lower limit, away from contact, the other joints turning
    with it. Returns each arm joint's largest measured speed over its limit (every 2 ms step)
    and joint 4's closest approach to its limit [rad]."""
    from pydrake.multibody.tree import JacobianWrtVariable

    logging.disable(logging.WARNING)
    try:
        scenario = load_scenario()
        station = build_station(scenario)
        plant = station.control_plant
        context = plant.CreateDefaultContext()
        plant.SetPositions(context, station.q0)
        J = plant.CalcJacobianSpatialVelocity(
            context, JacobianWrtVariable.kV, plant.GetFrameByName(scenario.robot.ee_frame),
            [0, 0, 0], plant.world_frame(), plant.world_frame())
        simulator = Simulator(station.diagram)
        root = simulator.get_mutable_context()
        station.initialize(root)
        station.diagram.GetInputPort("V_WE_command").FixValue(root, J[:, 3] * -0.5)
        v_max = plant.GetVelocityUpperLimits()[:7]
        lower = plant.GetPositionLowerLimits()[3]
        robot_state = station.diagram.GetOutputPort("robot_state")
        ratio, gap = np.zeros(7), np.inf
        for k in range(1, 901):
            simulator.AdvanceTo(k * 0.002)
            x = robot_state.Eval(root)
            ratio = np.maximum(ratio, np.abs(x[10:17]) / v_max)
            gap = min(gap, x[3] - lower)
        return ratio, gap
    finally:
        logging.disable(logging.NOTSET)


def test_away_from_contact_the_arm_keeps_the_speed_headroom(folded_station):
    ratio, _ = folded_station
    # Asked for at most 0.95 of the limits, with the inverse dynamics fed forward the arm does
    # not exceed that by more than 1% of a limit (with gravity alone fed forward: 0.976 on
    # joint 4 here, up to 1.046 in the soak).
    assert np.all(ratio <= 0.96), ratio


def test_folded_into_its_limit_the_elbow_stops_at_the_margin(folded_station):
    _, gap = folded_station
    # Differential IK's limits are 1° inside the joint's: the reference brakes to them, and the
    # servo with the feed-forward stops there to within 0.001° (0.029° past it with gravity
    # alone fed forward).
    assert np.radians(1.0) - 1e-5 <= gap <= np.radians(1.0) + 1e-5
