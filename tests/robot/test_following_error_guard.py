"""The following-error guard restarts differential IK from a held-back arm (and only then)."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from drake_sa.robot.systems.following_error_guard import (
    FollowingErrorGuard,
    following_error_exceeded,
    restart_configuration,
)

LOWER, UPPER = np.array([-1.0, 0.8, 0.0]), np.array([1.0, 5.5, 1.5])
HELD = np.array([False, False, True])  # the last joint is a finger, held where it is


def test_the_error_is_exceeded_by_any_joint_or_a_nan():
    q = np.array([0.1, 1.0, 0.5])
    assert not following_error_exceeded(q + [0.1, -0.1, 0.0], q, 0.1)  # at the bound: fine
    assert following_error_exceeded(q + [0.0, 0.1001, 0.0], q, 0.1)
    assert following_error_exceeded(q, q + [np.nan, 0.0, 0.0], 0.1)


def test_the_restart_is_inside_the_limits_and_keeps_the_held_joints():
    commanded = np.array([0.3, 1.0, 0.7])
    measured = np.array([1.2, 0.79, -0.01])  # contact pushed joints 1 and 2 past their limits
    np.testing.assert_array_equal(restart_configuration(commanded, measured, LOWER, UPPER, HELD),
                                  [1.0, 0.8, 0.7])


def test_the_system_says_when_and_from_where_and_counts():
    dut = FollowingErrorGuard(0.1, 0.025, LOWER, UPPER, HELD)
    assert [dut.get_input_port(i).get_name() for i in range(dut.num_input_ports())] == \
        ["q_commanded", "robot_state"]
    assert [dut.get_output_port(i).get_name() for i in range(dut.num_output_ports())] == \
        ["use_robot_state", "restart_state", "resets"]
    simulator = Simulator(dut)
    context = simulator.get_mutable_context()
    dut.GetInputPort("q_commanded").FixValue(context, [0.3, 1.0, 0.7])
    state = dut.GetInputPort("robot_state").FixValue(context, [0.25, 1.0, 0.7, 0.5, 0.0, 0.0])
    assert dut.GetOutputPort("use_robot_state").Eval(context) is False
    assert dut.GetOutputPort("resets").Eval(context)[0] == 0
    simulator.AdvanceTo(0.05)  # updates at 0, 0.025, 0.05: within 0.1 rad, none counted
    assert dut.GetOutputPort("resets").Eval(context)[0] == 0
    state.GetMutableData().set_value(np.array([1.2, 1.0, 0.6, 0.5, 0.0, 0.0]))
    assert dut.GetOutputPort("use_robot_state").Eval(context) is True
    # Measured joint 0 clipped to its limit, the finger where the command holds it, at rest.
    np.testing.assert_array_equal(dut.GetOutputPort("restart_state").Eval(context),
                                  [1.0, 1.0, 0.7, 0.0, 0.0, 0.0])
    simulator.AdvanceTo(0.1)  # updates at 0.075 and 0.1
    assert dut.GetOutputPort("resets").Eval(context)[0] == 2


def test_a_bad_bound_is_refused():
    with pytest.raises(ValueError, match="max_error"):
        FollowingErrorGuard(0.0, 0.025, LOWER, UPPER, HELD)
