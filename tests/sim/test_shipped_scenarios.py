"""Every scenario drake-sa ships succeeds under shared autonomy, whatever the seed draws.

The dense table once failed (seed 0): the arm, pressed against an object, fell behind its
command until differential IK's configuration was 2 rad away, and when it slipped free the
servo flung it sideways at 14 times the joints' speed limits. With the joint speeds held within
their limits it then jammed: the layout offered the cup only grasps whose wrist stood in the jar
(5 cm deep), the pitcher (9 cm) or the phone (3 mm), and the hand drove the jar over and stuck.
Such grasps are no longer offered (the station keeps a grasp only when the wrist's way in is
clear of the other objects), and a layout left without one for some goal is redrawn.
"""

import logging

import pytest

from drake_sa.common.paths import DIAGRAMS_DIR
from drake_sa.sim.scenario import load_scenario
from drake_sa.sim.trial import run_trial

SCENARIOS = sorted(p.name for p in DIAGRAMS_DIR.glob("*.yaml"))


def test_the_list_is_not_empty():
    assert {"default.yaml", "dense.yaml"} <= set(SCENARIOS)


#: Known failures, each with its cause (strict: the test fails when one starts to succeed).
KNOWN_FAILURES: dict[tuple[str, int], str] = {}


def _cases() -> list:
    return [pytest.param(name, seed, marks=[pytest.mark.xfail(
        strict=True, reason=KNOWN_FAILURES[(name, seed)])] if (name, seed) in KNOWN_FAILURES
        else []) for name in SCENARIOS for seed in (0, 1)]


#: The time limit of these trials [s]. Under shared autonomy, seeds 0-7 of the three shipped
#: scenarios took 3.6-9.7 s, but dense seed 0 12.8 s on one machine and 16.3 s on another
#: (contact amplifies the last bits): about twice the slowest seen, so the test asks for
#: success, not for one seed's time.
TIME_LIMIT_S = 30.0


@pytest.mark.parametrize(("name", "seed"), _cases())
def test_a_shipped_scenario_succeeds_under_shared_autonomy(name, seed):
    scenario = load_scenario(DIAGRAMS_DIR / name)
    scenario.seed = seed
    scenario.duration = TIME_LIMIT_S
    m = run_trial(scenario, "shared").metrics
    assert m["success"] and not m["diverged"], m


def test_drakes_diff_ik_status_lines_are_counted_not_printed(caplog):
    from drake_sa.sim.trial import _counting_diff_ik_statuses

    drake_log = logging.getLogger("drake")
    with caplog.at_level(logging.WARNING, logger="drake"):
        with _counting_diff_ik_statuses() as counts:
            for t in (1.0, 2.0, 3.0):
                drake_log.warning('Differential IK started returning status:"stuck" at time %s.', t)
            drake_log.warning('Differential IK started returning status:"no solution" at time 4.')
            drake_log.warning("Differential IK started finding solutions again at time 4.5.")
            drake_log.warning("something else")
        drake_log.warning('Differential IK started returning status:"stuck" at time 5.')
    assert counts == {"stuck": 3, "no solution": 1}
    # Inside: only the unrelated line got through; outside, the filter is gone.
    assert [r.getMessage() for r in caplog.records] == [
        "something else", 'Differential IK started returning status:"stuck" at time 5.']
