"""A shortened soak: random joystick use (direction random every tick, pauses) keeps the arm
within its joint limits; scripts/soak runs the full hour."""

import logging

import numpy as np
import pytest

from drake_sa.sim.scenario import load_scenario
from drake_sa.sim.soak import format_report, main, run_soak, soak_scenario

#: Simulated time of the suite's soak [s]: about 10 to 30 s of wall time on two cores.
DURATION = 20.0


@pytest.fixture(scope="module")
def report():
    logging.disable(logging.WARNING)
    try:
        return run_soak(soak_scenario(load_scenario(), DURATION, seed=0), "shared")
    finally:
        logging.disable(logging.NOTSET)


def test_the_soak_user_is_random_and_never_succeeds():
    base = load_scenario()
    scenario = soak_scenario(base, 60.0, seed=3)
    assert scenario.user.rationality == 0.0 and scenario.user.kind == "noisy"
    assert scenario.duration == 60.0 and scenario.seed == 3
    assert scenario.success_distance < 1e-9
    assert base.user.rationality > 0 and base.duration != 60.0  # the original is untouched


def test_random_use_breaches_nothing(report):
    assert report.sim_time_s == pytest.approx(DURATION)  # no success ended it early
    assert not report.breached, format_report(report)
    assert not report.safety_stop
    assert report.position_violations == [0] * 7


def test_random_use_stays_within_the_speed_limits(report):
    # main's servo here (Drake's interpolator, no acceleration limit, the guard's re-seed
    # differentiated): 1.39x the limit in the trace, a joint over it in 7.5% of the ticks. Now
    # only contact takes a joint over (the hand striking or slipping on the table, a few ticks
    # in 300 s); in these 20 s none does (0.999 on joint 3, the hand on the table; 1.017 and
    # 1.018 on joints 4 and 6 with gravity alone fed forward).
    assert max(report.speed_violations) <= 0.005 * report.ticks, format_report(report)
    assert max(report.max_speed_ratio) <= 1.25, format_report(report)
    # The same, independently of the monitor, from the trace's joint angles (a difference over
    # a tick reads up to 4% high: the plant's 2 ms steps do not divide the 25 ms ticks).
    assert max(report.trace_max_speed_ratio) <= 1.1, format_report(report)


def test_the_script_prints_the_figures_and_exits_0(capsys):
    logging.disable(logging.WARNING)
    try:
        assert main(["--duration", "0.5", "--seed", "1"]) == 0
    finally:
        logging.disable(logging.NOTSET)
    out = capsys.readouterr().out
    assert "max speed / limit (monitor)" in out and "ticks over the speed limit" in out
    assert "s wall" in out and "no breach" in out
    assert len(np.array(out.split("max speed / limit (monitor)")[1].split("\n")[0].split(),
                        float)) == 7
