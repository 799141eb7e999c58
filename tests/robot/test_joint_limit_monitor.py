"""The safety monitor counts the ticks a joint is past its speed or position limits, keeps the
largest speed ratios, and stops the arm (a zero twist, one warning) on a breach."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from drake_sa.robot.systems.joint_limit_monitor import (
    STOP_SPEED_RATIO,
    JointLimitMonitor,
    outside_limits,
    speed_ratios,
)

PERIOD = 0.025
V_MAX = np.array([0.6, 0.8])
LOWER, UPPER = np.array([-np.inf, 0.5]), np.array([np.inf, 5.0])


def test_the_monitor_measures_speed_and_position_against_the_limits():
    v = np.array([0.3, -0.9])
    np.testing.assert_allclose(speed_ratios(v, V_MAX), [0.5, 1.125])
    assert speed_ratios([np.nan, 0.0], V_MAX)[0] == np.inf
    np.testing.assert_array_equal(outside_limits([7.0, 0.5], LOWER, UPPER), [False, True])
    np.testing.assert_array_equal(outside_limits([np.nan, 2.0], LOWER, UPPER), [True, False])


def update_at(dut, context, k):
    """The periodic update of control tick ``k`` (at k·PERIOD); the context stays at that time."""
    context.SetTime(k * PERIOD)
    context.SetDiscreteState(dut.EvalUniquePeriodicDiscreteUpdate(context))


def make_monitor():
    # Three robot positions (a finger after the two arm joints), the first two monitored.
    dut = JointLimitMonitor(PERIOD, V_MAX, LOWER, UPPER, num_robot_positions=3)
    context = dut.CreateDefaultContext()
    state = dut.GetInputPort("robot_state").FixValue(context, np.zeros(6))
    dut.GetInputPort("V_WE_command").FixValue(context, [0.0, 0.0, 0.1, 0.2, 0.0, 0.0])
    return dut, context, state


def test_the_monitor_counts_and_stops_on_a_breach(caplog):
    dut, context, state = make_monitor()

    def output(name):
        return dut.GetOutputPort(name).Eval(context)

    for k, x in enumerate(([1.0, 2.0, 0.0, 0.3, 0.4, 5.0],   # within (the finger: not watched)
                           [1.0, 0.5, 0.0, -0.66, 0.0, 0.0],  # joint 1 at 1.1x, 2 on its limit
                           [1.0, 2.0, 0.0, 0.0, 0.84, 0.0])):  # joint 2 at 1.05x
        state.GetMutableData().set_value(np.array(x))
        update_at(dut, context, k)
    np.testing.assert_array_equal(output("speed_violations"), [1, 1])
    np.testing.assert_allclose(output("max_speed_ratio"), [1.1, 1.05])
    np.testing.assert_array_equal(output("position_violations"), [0, 1])
    assert output("stopped")[0] == 0.0 and np.isnan(output("stop_time")[0])
    np.testing.assert_array_equal(output("V_WE_safe"), [0.0, 0.0, 0.1, 0.2, 0.0, 0.0])
    with caplog.at_level(logging.WARNING):
        state.GetMutableData().set_value(np.array([1.0, 2.0, 0, 0, 0.81 * STOP_SPEED_RATIO, 0]))
        update_at(dut, context, 3)
        state.GetMutableData().set_value(np.array([1.0, 2.0, 0, 0, 9.0, 0]))
        update_at(dut, context, 4)
    assert output("stopped")[0] == 1.0
    assert output("stop_time")[0] == pytest.approx(3 * PERIOD)
    np.testing.assert_array_equal(output("V_WE_safe"), np.zeros(6))  # zero twist from then on
    messages = [r.getMessage() for r in caplog.records if "safety stop" in r.getMessage()]
    assert len(messages) == 1 and "joint 2" in messages[0], messages


def test_a_bad_monitor_is_refused():
    with pytest.raises(ValueError, match="stop_ratio"):
        JointLimitMonitor(PERIOD, V_MAX, -np.ones(2), np.ones(2), 2, stop_ratio=0.5)
