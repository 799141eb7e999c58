"""Closed loop: the scripted user teleoperates the arm to its goal through differential IK."""

import logging

import numpy as np
import pytest

from drake_sa.sim.scenario import load_scenario
from drake_sa.sim.trial import run_trial

ARM_JOINTS = 7
# Kinova's limits of the three bounded joints, in degrees.
BOUNDED = {1: (47.0, 313.0), 3: (30.0, 330.0), 5: (65.0, 295.0)}


def _scenario(seed: int, randomize: bool):
    scenario = load_scenario()
    scenario.seed = seed
    scenario.layout.randomize = randomize
    scenario.duration = 20.0
    return scenario


@pytest.fixture(scope="module")
def trials():
    logging.disable(logging.WARNING)
    try:
        cases = [(0, False), (1, True), (2, True), (3, True)]
        return {case: run_trial(_scenario(*case)) for case in cases}
    finally:
        logging.disable(logging.NOTSET)


def test_every_trial_reaches_its_goal(trials):
    for (seed, _), result in trials.items():
        m = result.metrics
        assert m["success"], f"seed {seed}: did not reach the {m['goal']}"
        assert not m["diverged"]
        # A 0.3–0.5 m reach at the joystick's 0.2 m/s takes a few seconds, not the whole limit.
        assert 1.5 < m["completion_time_s"] < 15.0
        assert m["sim_time_s"] == pytest.approx(m["completion_time_s"] + 0.025, abs=0.03)


def test_trace_is_finite_and_within_joint_limits(trials):
    for result in trials.values():
        trace = result.trace
        assert np.all(np.isfinite(trace))
        q = trace[:, [result.trace_header.index(f"q{i + 1}") for i in range(ARM_JOINTS)]]
        # Drake's SAP solver holds a joint at its limit as a stiff but compliant constraint:
        # allow it 1e-4 rad (0.006°) of give; commands themselves stay 1° inside.
        for joint, (lo, hi) in BOUNDED.items():
            assert np.all(q[:, joint] >= np.radians(lo) - 1e-4)
            assert np.all(q[:, joint] <= np.radians(hi) + 1e-4)


def test_commands_stay_within_the_joystick_scaling(trials):
    for result in trials.values():
        header = result.trace_header
        v = result.trace[:, [header.index(f"command_v{a}") for a in "xyz"]]
        w = result.trace[:, [header.index(f"command_w{a}") for a in "xyz"]]
        assert np.all(np.abs(v) <= 0.2 + 1e-9) and np.all(np.abs(w) <= 0.4 + 1e-9)
        assert np.max(np.linalg.norm(v, axis=1)) == pytest.approx(0.2, rel=1e-6)  # saturates


def test_same_seed_gives_the_same_numbers(trials):
    again = run_trial(_scenario(1, True))
    first = trials[(1, True)]
    keep = {k: v for k, v in first.metrics.items() if k != "wall_time_s"}
    assert {k: again.metrics[k] for k in keep} == keep
    np.testing.assert_array_equal(again.trace, first.trace)
