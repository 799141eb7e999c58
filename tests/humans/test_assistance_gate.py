"""The assistance gate: a person at Meshcat finds the arm where it started until they move it."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.geometry import Meshcat
from pydrake.systems.analysis import Simulator

from drake_sa.humans.joystick import KEY_MAP
from drake_sa.humans.systems.assistance_gate import AssistanceGate, engaged
from drake_sa.sim.diagram import build_diagram
from drake_sa.sim.scenario import load_scenario

V_COMMAND = np.array([0.0, 0.0, 0.1, 0.05, 0.0, 0.0])


def test_engaged_latches_on_the_first_real_input():
    assert not engaged(False, np.zeros(6))
    assert not engaged(False, [0, 0, 0, np.nan, 0, 0])  # a broken device is no input
    assert engaged(False, [0, 0, 0, 1e-3, 0, 0])
    assert engaged(True, np.zeros(6))  # and it stays open


def test_gate_holds_the_command_until_the_user_moves():
    dut = AssistanceGate(0.025)
    context = dut.CreateDefaultContext()
    dut.GetInputPort("V_WE_command").FixValue(context, V_COMMAND)
    user = dut.GetInputPort("V_WE_user").FixValue(context, np.zeros(6))
    np.testing.assert_array_equal(dut.GetOutputPort("V_WE_gated").Eval(context), np.zeros(6))
    state = dut.EvalUniquePeriodicDiscreteUpdate(context)
    assert state.value()[0] == 0.0
    user.GetMutableData().set_value(np.array([0.0, 0.0, 0.0, 0.2, 0.0, 0.0]))
    context.SetDiscreteState(dut.EvalUniquePeriodicDiscreteUpdate(context))
    np.testing.assert_array_equal(dut.GetOutputPort("V_WE_gated").Eval(context), V_COMMAND)
    np.testing.assert_array_equal(dut.GetOutputPort("engaged").Eval(context), [1.0])


@pytest.mark.parametrize("condition", ["shared", "shared_gaze"])
def test_a_meshcat_users_arm_waits_for_their_first_input(condition):
    scenario = load_scenario()
    scenario.user.kind = "meshcat"
    scenario.gaze.localization = "projected"
    meshcat = Meshcat()
    trial = build_diagram(scenario, condition, meshcat)
    simulator = Simulator(trial.diagram)
    context = simulator.get_mutable_context()
    trial.station.initialize(context)
    X_WE = trial.station.diagram.GetOutputPort("X_WE")
    station_context = trial.station.diagram.GetMyContextFromRoot(context)
    simulator.AdvanceTo(0.05)
    p_start = X_WE.Eval(station_context).translation().copy()
    simulator.AdvanceTo(1.5)  # no one at the page: assistance alone moved ~0.06 m/s here
    assert np.linalg.norm(X_WE.Eval(station_context).translation() - p_start) < 2e-3
    meshcat.SetSliderValue(KEY_MAP[0][1], 0.5)  # x: half forward
    simulator.AdvanceTo(2.5)
    moved = X_WE.Eval(station_context).translation() - p_start
    assert moved[0] > 0.04  # 0.5 of 0.2 m/s for ~1 s, plus assistance
