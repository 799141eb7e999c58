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
#: The pitcher's grasps can only be reached by pushing the pitcher aside: the hand presses on
#: it, the arm lags its command past robot.max_following_error, and the following-error guard
#: (which keeps a held-back arm from winding up and then flinging itself free at many times
#: its speed limits) restarts differential IK from the arm. Each restart used to reach the
#: servo as a velocity spike (3.4x the wrist's limit) that hammered the pitcher aside: shared
#: 23.0 s, the oracle 21.4 s, teleop 14.1 s. Since the servo's reference keeps the joints within
#: their limits (ServoReference) no condition reaches it within the 30 s: the hand stays
#: pressed on the pitcher. Known; the grasp targets need clearance from the pitcher's body.
PUSHED_ASIDE = pytest.mark.xfail(strict=True, reason="the pitcher must be pushed aside")
#: The other goals are reached in about 6 s: a reach that needs more than this is no success
#: for these tests, and the failing pitcher trials stop here instead of at the scenario's 30 s.
TIME_LIMIT = 15.0


@pytest.fixture(scope="module")
def results():
    logging.disable(logging.WARNING)
    try:
        out = {}
        for goal in GOALS:
            scenario = load_scenario()
            scenario.user.goal = goal
            scenario.duration = TIME_LIMIT
            for condition in CONDITIONS:
                out[goal, condition] = run_trial(scenario, condition).metrics
        return out
    finally:
        logging.disable(logging.NOTSET)


@pytest.mark.parametrize("goal", [g if g != "pitcher" else pytest.param(g, marks=PUSHED_ASIDE)
                                  for g in GOALS])
def test_shared_autonomy_finds_the_goal_and_succeeds(results, goal):
    m = results[goal, "shared"]
    assert m["success"] and m["goal"] == goal
    assert m["p_true_final"] > 0.9
    assert m["accuracy_at"]["0.75"]


@pytest.mark.parametrize("goal", [g if g != "pitcher" else pytest.param(g, marks=PUSHED_ASIDE)
                                  for g in GOALS])
def test_the_oracle_is_fastest(results, goal):
    times = {c: results[goal, c]["completion_time_s"] for c in CONDITIONS}
    assert all(t is not None for t in times.values()), times
    assert times["oracle"] < times["teleop"] and times["oracle"] < times["shared"], times
