"""Tests of the scenario loader (drake_sa.sim.scenario, drake_sa.sim.yaml_schema) and its CLI errors.

The bad files are the default scenario with one realistic edit, so each test also shows that
the checker reports the right line in a full-size file.
"""

from __future__ import annotations

import dataclasses
import re
import subprocess
import sys
from pathlib import Path

import pytest

from drake_sa.sim.scenario import (
    DEFAULT_SCENARIO,
    GoalConfig,
    Scenario,
    ScenarioError,
    load_scenario,
    validate_scenario,
)

DEFAULT_TEXT = DEFAULT_SCENARIO.read_text()


def line_of(text: str, needle: str) -> int:
    """1-based number of the only line of ``text`` that contains ``needle``."""
    hits = [i + 1 for i, line in enumerate(text.splitlines()) if needle in line]
    assert len(hits) == 1, (needle, hits)
    return hits[0]


def edited(tmp_path: Path, old: str, new: str, name: str = "scenario.yaml") -> tuple[Path, str]:
    """The default scenario with its one occurrence of ``old`` replaced, written to tmp_path."""
    assert DEFAULT_TEXT.count(old) == 1, old
    text = DEFAULT_TEXT.replace(old, new)
    path = tmp_path / name
    path.write_text(text)
    return path, text


def load_error(path: Path) -> str:
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    return str(info.value)


# --- The default file ------------------------------------------------------------------------

def test_default_scenario_loads_with_its_values():
    scenario = load_scenario()
    assert isinstance(scenario, Scenario)
    assert [g.object for g in scenario.goals] == ["jar", "phone", "pitcher", "cup"]
    assert all(g.grasp == "auto" and g.num_side_grasps == 8 for g in scenario.goals)
    assert scenario.plant_config.time_step == 0.002
    assert scenario.plant_config.discrete_contact_approximation == "sap"
    assert scenario.plant_config.contact_model == "point"
    assert scenario.duration == 30.0
    assert scenario.seed == 0
    assert scenario.layout.randomize is False
    assert scenario.layout.region_min == [0.54, -0.32]
    assert scenario.layout.region_max == [0.82, 0.32]
    assert scenario.layout.min_gap == 0.05
    # Keys the file leaves out keep the dataclass defaults.
    assert scenario.controller.control_period == 0.025
    assert scenario.user.goal == ""
    # 10 directives: jaco + weld, table + weld, 4 objects, floor + weld.
    assert len(scenario.directives) == 10
    names = [d.add_model.name for d in scenario.directives if d.add_model]
    assert names == ["jaco", "table", "jar", "phone", "pitcher", "cup", "floor"]
    jaco = scenario.directives[0].add_model
    assert jaco.default_joint_positions["j2s7s300_joint_2"] == [3.441]


def test_yaml12_float_spelling_is_accepted(tmp_path):
    # PyYAML (YAML 1.1) reads `1e-3` as a string; Drake reads it as 0.001, and so must the checker.
    path, _ = edited(tmp_path, "  time_step: 0.002", "  time_step: 1e-3")
    assert load_scenario(path).plant_config.time_step == 0.001
    path, _ = edited(tmp_path, "duration: 30.0", "duration: 3E+1")
    assert load_scenario(path).duration == 30.0


# --- Unknown keys and wrong types name file, line and full key --------------------------------

def test_unknown_top_level_key(tmp_path):
    path, text = edited(tmp_path, "duration: 30.0\n", "duration: 30.0\ndurration: 5\n")
    line = line_of(text, "durration")
    assert line == line_of(DEFAULT_TEXT, "duration: 30.0") + 1
    message = load_error(path)
    assert message.startswith(f"{path}:{line}: unknown key 'durration'")
    assert "duration" in message.split("known:")[1]  # lists what would have been right


def test_unknown_nested_key(tmp_path):
    path, text = edited(tmp_path, "duration: 30.0\n",
                        "controller:\n  control_period: 0.025\n  gain: 3.0\nduration: 30.0\n")
    line = line_of(text, "gain: 3.0")
    message = load_error(path)
    assert message.startswith(f"{path}:{line}: unknown key 'controller.gain'")
    known = message.split("(known: ")[1].rstrip(")").split(", ")
    assert known == sorted(known)
    assert {"control_period", "max_angular_speed", "max_linear_speed"} <= set(known)


def test_unknown_key_deep_inside_a_directive(tmp_path):
    # A typo inside a Drake struct (ModelDirective → AddModel → Transform → Rpy).
    path, text = edited(tmp_path, "!Rpy {deg: [0.0, 0.0, 20.0]}", "!Rpy {degs: [0.0, 0.0, 20.0]}")
    line = line_of(text, "degs")
    message = load_error(path)
    assert message.startswith(
        f"{path}:{line}: unknown key "
        "'directives[5].add_model.default_free_body_pose.body.rotation.degs'")


def test_unknown_key_in_plant_config(tmp_path):
    path, text = edited(tmp_path, "  contact_model: point", "  contact_modle: point")
    assert load_error(path).startswith(
        f"{path}:{line_of(text, 'contact_modle')}: unknown key 'plant_config.contact_modle'")


def test_wrong_scalar_type(tmp_path):
    path, text = edited(tmp_path, "duration: 30.0", "duration: abc")
    assert load_error(path) == f"{path}:{line_of(text, 'duration: abc')}: duration: expected a " \
                               "float, got 'abc'"


def test_list_where_a_number_is_expected(tmp_path):
    path, text = edited(tmp_path, "duration: 30.0\n",
                        "controller: {control_period: [1]}\nduration: 30.0\n")
    assert load_error(path) == (f"{path}:{line_of(text, 'control_period')}: "
                                "controller.control_period: expected a float, got a list")


@pytest.mark.parametrize("old, new, key, expected", [
    ("seed: 0", "seed: 1.5", "seed", "expected a int, got '1.5'"),
    ("  randomize: false", "  randomize: maybe", "layout.randomize", "expected a bool"),
    ("  region_min: [0.54, -0.32]", "  region_min: 0.54", "layout.region_min",
     "expected a list"),
    ("  region_max: [0.82, 0.32]", "  region_max: [0.82, y]", "layout.region_max[1]",
     "expected a float, got 'y'"),
])
def test_more_wrong_types(tmp_path, old, new, key, expected):
    path, text = edited(tmp_path, old, new)
    message = load_error(path)
    assert message.startswith(f"{path}:{line_of(text, new.strip())}: {key}: {expected}")


# --- Files that are not YAML, or not there ----------------------------------------------------

def test_yaml_syntax_error_names_file_and_line(tmp_path):
    # A line indented by one space inside the `layout` mapping.
    path, text = edited(tmp_path, "  randomize: false\n", "  randomize: false\n bad: 1\n")
    line = line_of(text, " bad: 1")
    message = load_error(path)
    assert message.startswith(f"{path}:{line}: YAML syntax error: ")


def test_unclosed_bracket_is_a_syntax_error(tmp_path):
    path, text = edited(tmp_path, "  region_max: [0.82, 0.32]", "  region_max: [0.82, 0.32")
    line = line_of(text, "region_max")
    message = load_error(path)
    # PyYAML notices the missing ']' at the ':' of the following line.
    assert re.match(rf"{re.escape(str(path))}:{line + 1}: YAML syntax error: expected ',' or ']'",
                    message), message


@pytest.mark.parametrize("content", ["", "\n", "# only a comment\n"])
def test_empty_file(tmp_path, content):
    path = tmp_path / "empty.yaml"
    path.write_text(content)
    assert load_error(path) == f"{path}: the file is empty"


def test_missing_file(tmp_path):
    path = tmp_path / "no_such.yaml"
    assert load_error(path) == f"{path}: cannot read the scenario file (No such file or directory)"


def test_top_level_list_is_not_a_scenario(tmp_path):
    path = tmp_path / "list.yaml"
    path.write_text("- duration: 3\n")
    assert load_error(path) == f"{path}:1: scenario: expected a mapping"


# --- Semantic checks --------------------------------------------------------------------------

def test_duplicate_goal(tmp_path):
    path, _ = edited(tmp_path, "- {object: cup}", "- {object: jar}")
    assert load_error(path) == (f"{path}: goals: every goal needs a distinct object name, "
                                "got ['jar', 'phone', 'pitcher', 'jar']")


def test_unknown_user_goal(tmp_path):
    path, _ = edited(tmp_path, "duration: 30.0\n", "user: {goal: bowl}\nduration: 30.0\n")
    assert load_error(path) == (f"{path}: user.goal: 'bowl' is not a goal "
                                "(goals: jar, phone, pitcher, cup)")


def test_bad_grasp_kind(tmp_path):
    path, _ = edited(tmp_path, "- {object: phone}", "- {object: phone, grasp: pinch}")
    assert load_error(path) == f"{path}: goals[1].grasp: 'pinch' is not one of auto, side, top"


def validation_error(scenario: Scenario) -> str:
    with pytest.raises(ScenarioError) as info:
        validate_scenario(scenario, "s.yaml")
    return str(info.value)


def test_validate_scenario_rules():
    good = load_scenario()
    validate_scenario(good, "s.yaml")  # no error

    def variant(**changes):
        scenario = dataclasses.replace(good, **changes)
        return validation_error(scenario)

    assert variant(goals=[]) == "s.yaml: goals: at least one goal is needed"
    assert variant(goals=[GoalConfig("")]).startswith("s.yaml: goals: every goal needs a distinct")
    assert variant(goals=[GoalConfig("jar", num_side_grasps=0)]) == \
        "s.yaml: goals[0].num_side_grasps: must be at least 1"
    assert variant(duration=0.0) == "s.yaml: duration: must be positive"
    assert variant(success_angle=-1.0) == "s.yaml: success_angle: must be positive"
    assert variant(robot=dataclasses.replace(good.robot, kd=[1.0])) == \
        "s.yaml: robot.kd: needs as many gains as robot.kp"
    assert variant(robot=dataclasses.replace(good.robot, velocity_limit_fraction=1.5)) == \
        "s.yaml: robot.velocity_limit_fraction: must be in (0, 1]"
    assert variant(user=dataclasses.replace(good.user, kind="random")) == \
        "s.yaml: user.kind: 'random' is not one of scripted, noisy, meshcat"
    assert variant(controller=dataclasses.replace(good.controller, control_period=0.0)) == \
        "s.yaml: controller.control_period: must be positive"
    assert variant(layout=dataclasses.replace(good.layout, region_min=[0.9, -0.3])).startswith(
        "s.yaml: layout: region_min [0.9, -0.3] must be below region_max [0.82, 0.32]")


# --- The command line -------------------------------------------------------------------------

def run_cli(scenario: Path, tmp_path: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "drake_sa.cli", "simulate", "--scenario", str(scenario),
         "--no-meshcat", "--out", str(tmp_path / "out")],
        capture_output=True, text=True, timeout=120, cwd=tmp_path)


def assert_one_line_error(result: subprocess.CompletedProcess, tmp_path: Path) -> str:
    assert result.returncode == 2, result.stderr
    lines = result.stderr.splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("drake-sa: error: ")
    assert "Traceback" not in result.stderr
    assert result.stdout == ""
    assert not (tmp_path / "out").exists()
    return lines[0]


def test_cli_missing_file(tmp_path):
    path = tmp_path / "missing.yaml"
    line = assert_one_line_error(run_cli(path, tmp_path), tmp_path)
    assert line == f"drake-sa: error: {path}: cannot read the scenario file (No such file or " \
                   "directory)"


def test_cli_syntax_error(tmp_path):
    path, text = edited(tmp_path, "  randomize: false\n", "  randomize: false\n bad: 1\n")
    line = assert_one_line_error(run_cli(path, tmp_path), tmp_path)
    assert line.startswith(f"drake-sa: error: {path}:{line_of(text, ' bad: 1')}: YAML syntax "
                           "error: ")


def test_cli_unknown_key(tmp_path):
    path, text = edited(tmp_path, "duration: 30.0\n",
                        "controller:\n  gain: 3.0\nduration: 30.0\n")
    line = assert_one_line_error(run_cli(path, tmp_path), tmp_path)
    assert line.startswith(f"drake-sa: error: {path}:{line_of(text, 'gain')}: unknown key "
                           "'controller.gain' (known: ")
