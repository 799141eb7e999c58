"""A shortened soak: random joystick use (direction random every tick, pauses) keeps the arm
within its joint limits; scripts/soak runs the full hour."""

import logging

import numpy as np
import pytest

from drake_sa.sim.scenario import load_scenario
from drake_sa.tools.soak import format_report, main, run_soak, soak_scenario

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
    assert report.speed_violations == [0] * 7


def test_random_use_keeps_the_speed_headroom(report):
    # main's servo here (Drake's interpolator, no acceleration limit, the guard's re-seed
    # differentiated): 1.39x the limit in the trace, a joint over it in 7.5% of the ticks. With
    # the protection zone the table no longer holds the arm back, and in these 20 s no joint
    # passes the 0.95 the reference asks for by more than 1% of its limit (0.938; without the
    # zone 0.999, the hand on the table).
    assert max(report.max_speed_ratio) <= 0.97, format_report(report)
    # The same, independently of the monitor, from the trace's joint angles (a difference over
    # a tick reads up to 4% high: the plant's 2 ms steps do not divide the 25 ms ticks).
    assert max(report.trace_max_speed_ratio) <= 1.0, format_report(report)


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
