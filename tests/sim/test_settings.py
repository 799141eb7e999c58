"""--set KEY=VALUE: one scenario key for one run, typed as the field and checked as the file."""

import json

import pytest

from drake_sa.cli import main
from drake_sa.errors import ScenarioError
from drake_sa.sim.scenario import load_scenario, parse_setting
from drake_sa.study.plan import StudyConfig, TrialSpec, check_study
from drake_sa.study.run import run_study_trial


@pytest.mark.parametrize(("text", "key", "value"), [
    ("user.speed=0.5", "user.speed", 0.5),
    ("duration=10", "duration", 10.0),              # a float field takes a whole number
    ("seed=3", "seed", 3),
    ("user.modal=true", "user.modal", True),
    ("user.goal=123", "user.goal", "123"),          # a name stays as typed
    ("layout.seed=null", "layout.seed", None),
    ("robot.kp=[1, 2.5]", "robot.kp", [1.0, 2.5]),
    ("gaze.user.goal_fixation_share=0.3", "gaze.user.goal_fixation_share", 0.3),
    ("plant_config.time_step=0.001", "plant_config.time_step", 0.001),
    ("plant_config.contact_model=point", "plant_config.contact_model", "point"),
])
def test_a_setting_is_typed_as_its_field(text, key, value):
    setting = parse_setting(text)
    assert (setting.key, setting.value, setting.flag) == (key, value, f"--set {text}")
    assert type(setting.value) is type(value)


@pytest.mark.parametrize(("text", "words"), [
    ("speed", "expected KEY=VALUE"),
    ("user.sped=1", "user has no key 'sped' (known: angular_gain,"),
    ("gaze.user.bogus=1", "gaze.user has no key 'bogus'"),
    ("user=1", "'user' is a section"),
    ("goals.object=x", "a scenario has no key 'goals'"),
    ("user.modal=2", "needs true or false, got 2"),
    ("seed=1.5", "needs a whole number, got 1.5"),
    ("duration=abc", "needs a number, got 'abc'"),
    ("robot.kp=5", "needs a list"),
    ("user.speed=[1", "'[1' is not a YAML value"),
])
def test_a_bad_setting_names_itself_and_what_is_wrong(text, words):
    with pytest.raises(ValueError, match="^--set " + text.replace("[", r"\[")) as info:
        parse_setting(text)
    assert words in str(info.value)


def test_a_setting_is_checked_against_its_range_and_names_the_flag():
    s = parse_setting("user.speed=0.4")
    assert load_scenario(overrides={s.key: (s.flag, s.value)}).user.speed == 0.4
    s = parse_setting("user.speed=2")
    with pytest.raises(ScenarioError, match=r"^--set user.speed=2: must be in \(0, 1\]"):
        load_scenario(overrides={s.key: (s.flag, s.value)})


def test_simulate_runs_with_its_settings(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["simulate", "--no-meshcat", "--out", str(out), "--set", "duration=0.3",
                 "--set", "user.goal=cup", "--set", "controller.override=false"]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["goal"] == "cup" and metrics["sim_time_s"] == pytest.approx(0.3, abs=0.03)
    for argv, words in [(["--set", "seed=1", "--seed", "2"], "seed is set by --seed too"),
                        (["--set", "seed=1", "--set", "seed=2"], "a key is set twice")]:
        assert main(["simulate", "--no-meshcat", "--out", str(out), *argv]) == 2
        assert words in capsys.readouterr().err


def test_a_study_sets_it_in_every_trial_and_says_so(tmp_path):
    config = StudyConfig(users=1, scenes=1, conditions=("teleop",), duration=0.3,
                         settings=(parse_setting("user.modal=true"),
                                   parse_setting("user.noise=0.2")))
    assert check_study(config).user.modal
    row = run_study_trial(config, TrialSpec(0, 0, "teleop"))["row"]
    assert row["error"] == "" and row["user_modal"] is True
    # noise is drawn per person around the scenario's: around 0.2 now, not the file's 0.05.
    plain = run_study_trial(StudyConfig(users=1, scenes=1, conditions=("teleop",),
                                        duration=0.3), TrialSpec(0, 0, "teleop"))["row"]
    assert row["user_noise"] > 2 * plain["user_noise"]
    for bad, words in [("seed=4", "a study sets seed itself"),
                       ("duration=4", "use --duration")]:
        with pytest.raises(ValueError, match=words):
            StudyConfig(settings=(parse_setting(bad),))
