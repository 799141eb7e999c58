"""Closed loop on the default scenario: the belief finds the user's goal and assistance helps.

The simulated user is the default noisy-rational one (drake_sa.humans.joystick_user), the scene the fixed
default layout, and each of its four objects is the user's goal once.
"""

import logging

import pytest

from drake_sa.sim.scenario import load_scenario
from drake_sa.sim.trial import run_trial

GOALS = ("jar", "phone", "pitcher", "cup")
CONDITIONS = ("teleop", "shared", "oracle")


@pytest.fixture(scope="module")
def results():
    logging.disable(logging.WARNING)
    try:
        out = {}
        for goal in GOALS:
            scenario = load_scenario()
            scenario.user.goal = goal
            for condition in CONDITIONS:
                out[goal, condition] = run_trial(scenario, condition).metrics
        return out
    finally:
        logging.disable(logging.NOTSET)


@pytest.mark.parametrize("goal", GOALS)
def test_shared_autonomy_finds_the_goal_and_succeeds(results, goal):
    m = results[goal, "shared"]
    assert m["success"] and m["goal"] == goal
    assert m["p_true_final"] > 0.9
    assert m["accuracy_at"]["0.75"]


@pytest.mark.parametrize("goal", GOALS)
def test_the_oracle_is_fastest(results, goal):
    times = {c: results[goal, c]["completion_time_s"] for c in CONDITIONS}
    assert all(t is not None for t in times.values()), times
    assert times["oracle"] < times["teleop"] and times["oracle"] < times["shared"], times
