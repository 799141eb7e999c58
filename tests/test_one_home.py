"""Every scenario parameter is declared once: in the typed config that owns it.

A parameter with a second home (a dataclass elsewhere repeating its name and default, as the
joystick user's numbers once were in humans/ beside sim's ``user:`` block) drifts apart from
the first the day one of them changes. This enumerates every leaf key of a scenario and every
dataclass field with a default in the package, and fails on a name found in both, unless the
table below says why the second one is another thing.
"""

import dataclasses
import importlib
import inspect
import pkgutil

import drake_sa
from drake_sa.humans.eye_params import GazeUserParams
from drake_sa.sim import scenario as sc

#: Same name, another thing: (field name, the class holding it) → why.
NOT_A_SECOND_HOME = {
    ("duration", "study.plan.StudyConfig"): "a study's --duration, set into every trial",
    ("seed", "study.plan.StudyConfig"): "the study's seed, from which each trial's is drawn",
    ("localization", "study.plan.StudyConfig"): "a study's --localization, set into every trial",
    ("hazard_rate", "gaze.filters.HmmGoalFilter"): "the gaze HMM's own goal-switch hazard",
    ("floor", "gaze.filters.HmmGoalFilter"): "the gaze HMM's own floor",
    ("hazard_rate", "gaze.fixation_bayes.FixationBayesParams"):
        "replay's; in the loop the gaze pipeline passes belief.hazard_rate",
    ("floor", "gaze.fixation_bayes.FixationBayesParams"): "the gaze filter's own floor",
    ("source", "sim.scenario.Origin"): "where a scenario's values came from (a file name)",
    ("video", "sim.trial.TrialResult"): "the path of the video a trial wrote",
}


def _owners() -> dict[str, type]:
    """The scenario's configs, by the key prefix they own."""
    return {"": sc.Scenario, "goals[].": sc.GoalConfig, "layout.": sc.LayoutConfig,
            "robot.": sc.RobotConfig, "user.": sc.UserConfig, "controller.": sc.ControllerConfig,
            "belief.": sc.BeliefConfig, "gaze.": sc.GazeConfig, "gaze.live.": sc.LiveGazeConfig,
            "gaze.user.": GazeUserParams}


def _package_dataclasses() -> dict[str, type]:
    found = {}
    for module in pkgutil.walk_packages(drake_sa.__path__, "drake_sa."):
        if module.name.startswith("drake_sa.cli"):
            continue
        mod = importlib.import_module(module.name)
        for name, obj in vars(mod).items():
            if (inspect.isclass(obj) and dataclasses.is_dataclass(obj)
                    and obj.__module__ == module.name):
                found[f"{module.name.removeprefix('drake_sa.')}.{name}"] = obj
    return found


def test_every_scenario_parameter_has_one_home():
    owners = set(_owners().values())
    parameters = {f.name for cls in owners for f in dataclasses.fields(cls)
                  if not dataclasses.is_dataclass(f.type)}
    assert len(parameters) > 80
    second = []
    for name, cls in _package_dataclasses().items():
        if cls in owners:
            continue
        for f in dataclasses.fields(cls):
            has_default = (f.default is not dataclasses.MISSING
                           or f.default_factory is not dataclasses.MISSING)
            if f.name in parameters and has_default and (f.name, name) not in NOT_A_SECOND_HOME:
                second.append(f"{name}.{f.name}")
    assert not second, f"declared again outside its config: {second}"


def test_the_exceptions_are_still_there():
    classes = _package_dataclasses()
    for (field, name), why in NOT_A_SECOND_HOME.items():
        assert field in {f.name for f in dataclasses.fields(classes[name])}, (field, name, why)
