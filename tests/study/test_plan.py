"""Tests of a study's checks before its first trial (drake_sa.study.plan.check_study): the sweep
values pass exactly the checks of the scenario field they override, and a bad one is named by
its flag."""

from __future__ import annotations

import math

import pytest

from drake_sa.errors import ScenarioError
from drake_sa.sim.scenario import DEFAULT_SCENARIO
from drake_sa.study.plan import StudyConfig, check_study, parse_sweep, sweep_key


def study_error(**config) -> str:
    with pytest.raises(ScenarioError) as info:
        check_study(StudyConfig(**config))
    return str(info.value)


@pytest.mark.parametrize("sweep, expected", [
    ("speed=1,-1", "--sweep speed=-1: must be in (0, 1] (a fraction of full deflection), got -1.0"),
    ("noise=0.05,nan", "--sweep noise=nan: must be in [0, 1] (a fraction of full deflection), "
     "got nan"),
    ("reaction_time=0.25,1e9", "--sweep reaction_time=1e+09: must be in [0, 2] s (human reaction "
     "times are 0.2-0.3 s), got 1000000000.0"),
    ("rationality=3,-1", "--sweep rationality=-1: must be in [0, inf] (.inf is an optimal user), "
     "got -1.0"),
    # An eye parameter: the ranges of gaze.user, then GazeUserParams's own checks.
    ("fixation_mean_s=0.3,0.001", "--sweep fixation_mean_s=0.001: must be in [0.05, 10] s "
     "(natural fixations last 0.2-0.4 s), got 0.001"),
    ("tracker_noise_deg=1,inf", "--sweep tracker_noise_deg=inf: must be a finite number, got inf"),
    ("goal_fixation_share=0.2,1.5", "--sweep goal_fixation_share=1.5: GazeUserParams: the "
     "fixation shares must be ≥ 0 and sum to 1"),
    # A fusion weight: gaze.gaze_weight's range.
    ("gaze_weight=0.5,-1", "--sweep gaze_weight=-1: must be in [0, 10] (1 is the paper's "
     "product of experts), got -1.0"),
])
def test_a_bad_sweep_value_is_named_by_its_flag(sweep, expected):
    assert study_error(sweep=parse_sweep(sweep)).startswith(expected)


def test_good_sweeps_and_overrides_pass_and_the_base_is_returned():
    scenario = check_study(StudyConfig(sweep=parse_sweep("modal=0,1"), duration=5.0,
                                       localization="detected"))
    assert scenario.duration == 5.0 and scenario.gaze.localization == "detected"
    assert scenario.user.modal is False  # the base, not a sweep value
    check_study(StudyConfig(sweep=parse_sweep("goal_fixation_share=0.05,0.6")))
    check_study(StudyConfig(sweep=parse_sweep("rationality=1,3,10,30")))


def test_the_duration_is_checked_as_the_scenarios():
    assert study_error(duration=math.inf).startswith("--duration: must be in (0, 3600] s")
    assert study_error(duration=0.01) == ("--duration: the control period (0.025 s) must not "
                                          "exceed the trial's duration (--duration) (0.01 s)")


def test_a_bad_scenario_fails_the_study_check(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text(DEFAULT_SCENARIO.read_text().replace("duration: 30.0", "duration: -1"))
    assert study_error(scenario=path).startswith(f"{path}:75: duration: must be in (0, 3600] s")


def test_the_study_seed_must_be_a_32_bit_seed():
    with pytest.raises(ValueError, match=r"seed must be in \[0, 4294967295\], got -1"):
        StudyConfig(seed=-1)
    StudyConfig(seed=2**32 - 1)


def test_sweep_keys():
    assert sweep_key(parse_sweep("speed=0.5,1")) == "user.speed"
    assert sweep_key(parse_sweep("goal_fixation_share=0.1,0.2")) == "gaze.user.goal_fixation_share"
    assert sweep_key(parse_sweep("gaze_weight=0.3,1")) == "gaze.gaze_weight"


def test_a_fusion_weight_sweep_changes_only_the_gaze_trials_fusion():
    from drake_sa.sim.scenario import load_scenario
    from drake_sa.study.plan import TrialSpec, trial_scenario

    sweep = parse_sweep("gaze_weight=0.3,1")
    assert sweep.scope == "fusion" and sweep.affects == {"shared_gaze", "gaze_only"}
    config = StudyConfig(conditions=("shared", "shared_gaze"), sweep=sweep)
    base = load_scenario()
    swept = trial_scenario(config, TrialSpec(0, 0, "shared_gaze", 0.3), base)
    assert swept.gaze.gaze_weight == 0.3 and base.gaze.gaze_weight == 1.0
    assert swept.gaze.user == base.gaze.user and swept.user == trial_scenario(
        config, TrialSpec(0, 0, "shared", None), base).user
