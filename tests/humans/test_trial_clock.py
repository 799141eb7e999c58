"""A person's trial: its clock starts at their first input (the page shows the time left), and
Esc ends it as a stop by the user, which metrics.json and the final line say."""

from __future__ import annotations

import logging
import math

import numpy as np
import pytest
from pydrake.geometry import Meshcat

from drake_sa.cli.simulate import trial_outcome
from drake_sa.humans.joystick import KEY_MAP
from drake_sa.humans.systems.meshcat_joystick import STOP_BUTTON
from drake_sa.humans.systems.trial_clock import TIME_LEFT_SLIDER, TrialClock, clock_start, time_left
from drake_sa.sim.scenario import load_scenario
from drake_sa.sim.trial import run_trial
from tests.humans.test_human_input import Browser

PERIOD = 0.025
FORWARD = np.array([0.0, 0.0, 0.0, 0.1, 0.0, 0.0])


def test_the_clock_starts_at_the_first_input_or_when_the_wait_is_over():
    assert math.isnan(clock_start(math.nan, 3.0, np.zeros(6), wait=10.0))
    assert clock_start(math.nan, 3.0, FORWARD, wait=10.0) == 3.0
    assert clock_start(math.nan, 10.0, np.zeros(6), wait=10.0) == 10.0  # nobody came
    assert clock_start(3.0, 8.0, np.zeros(6), wait=10.0) == 3.0  # it keeps running
    assert math.isnan(clock_start(math.nan, 3.0, [0, 0, 0, np.nan, 0, 0], wait=10.0))
    assert time_left(math.nan, 50.0, 60.0) == 60.0  # not started: all of it
    assert time_left(3.0, 50.0, 60.0) == pytest.approx(13.0)
    assert time_left(3.0, 70.0, 60.0) == 0.0


def test_the_clock_shows_the_time_left_on_the_page():
    meshcat = Meshcat()
    dut = TrialClock(60.0, PERIOD, wait=600.0, meshcat=meshcat)
    context = dut.CreateDefaultContext()
    user = dut.GetInputPort("V_WE_user").FixValue(context, np.zeros(6))
    assert meshcat.GetSliderValue(TIME_LEFT_SLIDER) == 60.0
    for k, V in ((40, np.zeros(6)), (41, FORWARD), (200, np.zeros(6))):
        context.SetTime(k * PERIOD)
        user.GetMutableData().set_value(V)
        context.SetDiscreteState(dut.EvalUniquePeriodicDiscreteUpdate(context))
    # The first input at t = 1.025 s; at 5 s, 56.025 s are left, and the page says 56.0.
    np.testing.assert_allclose(dut.GetOutputPort("start_time").Eval(context), [1.025])
    np.testing.assert_allclose(dut.GetOutputPort("time_left").Eval(context), [56.025])
    dut.ForcedPublish(context)
    assert meshcat.GetSliderValue(TIME_LEFT_SLIDER) == pytest.approx(56.0)
    dut.delete_controls()
    assert TIME_LEFT_SLIDER not in meshcat.GetSliderNames()
    with pytest.raises(ValueError, match="positive duration"):
        TrialClock(0.0, PERIOD)


def _person(duration: float):
    scenario = load_scenario()
    scenario.user.kind = "meshcat"
    scenario.duration = duration
    return scenario


def test_a_persons_trial_runs_its_time_from_their_first_input():
    meshcat = Meshcat()
    logging.disable(logging.WARNING)
    try:
        # Nobody at the keys: the 0.3 s limit waits 1 s for an input, then runs anyway.
        result = run_trial(_person(0.3), "shared", meshcat, input_wait_s=1.0,
                           before_start=lambda: None, inspect=lambda trial, context, *_:
                           trial.clock.GetOutputPort("start_time").Eval(
                               trial.clock.GetMyContextFromRoot(context))[0])
    finally:
        logging.disable(logging.NOTSET)
    # The clock started when the wait was over, 1.0 s, and the trial ended 0.3 s on (it ended
    # at 0.3 s before: the time a person needs to find the keys counted against them).
    assert result.inspected == pytest.approx(1.0)
    assert result.metrics["sim_time_s"] == pytest.approx(1.3, abs=0.03)
    assert result.metrics["stopped_by_user"] is False and not result.metrics["success"]


def test_esc_is_a_stop_by_the_user_in_the_metrics_and_the_final_line():
    meshcat = Meshcat()

    def press_forward_then_esc():
        # Forward, then Esc (the Stop button's key) as the trial starts: it ends at a tick.
        meshcat.SetSliderValue(KEY_MAP[0][1], 0.5)
        Browser(meshcat).click(STOP_BUTTON)

    logging.disable(logging.WARNING)
    try:
        result = run_trial(_person(30.0), "teleop", meshcat, input_wait_s=60.0,
                           before_start=press_forward_then_esc)
    finally:
        logging.disable(logging.NOTSET)
    metrics = result.metrics
    assert metrics["stopped_by_user"] is True and not metrics["success"]
    assert metrics["sim_time_s"] < 0.1
    assert trial_outcome(metrics, 30.0).startswith("stopped_by_user: you stopped the trial "
                                                   "(Esc) at 0.")
    # Out of time and reached, as before.
    assert trial_outcome(dict(metrics, stopped_by_user=False), 30.0) == \
        f"did not reach the {metrics['goal']} within 30 s"
    assert trial_outcome(dict(metrics, success=True, completion_time_s=4.2), 30.0) == \
        f"reached the {metrics['goal']} in 4.20 s"
