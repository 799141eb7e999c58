"""The study: simulated users × randomised scenes × conditions, paired, run in parallel.

Every (user, scene) pair runs under every condition with the same seeds, so the conditions are
compared on the same person in the same layout. A trial is fully determined by the study's
configuration and its :class:`TrialSpec`: the results do not depend on how many processes (or
which Ray workers) ran them, nor in what order.

The seeds, each its own named stream of the study seed
(:func:`drake_sa.common.seeding.random_stream`):

- scene m: the layout's seed (``layout.seed``), shared by every user and condition;
- user u: the person's parameters, drawn around the scenario's ``user`` by
  :func:`drake_sa.humans.joystick_user.sample_user_config`;
- pair (u, m): the scenario seed of the trial — the user's goal, joystick noise, eyes and head.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from pathlib import Path

import numpy as np

from drake_sa.common.paths import DEFAULT_SCENARIO
from drake_sa.common.seeding import random_stream
from drake_sa.humans.eye_params import GazeUserParams
from drake_sa.humans.user_config import UserConfig
from drake_sa.sim.conditions import CONDITIONS, GAZE_CONDITIONS, PAPER_CONDITIONS
from drake_sa.sim.scenario import MAX_SEED, Scenario, Setting, load_scenario

_log = logging.getLogger(__name__)

DEFAULT_CONDITIONS = PAPER_CONDITIONS
#: The condition every other one is compared with, pair by pair.
#: The fractions of a trial at which accuracy and p(true goal) are reported (metrics.py's).
ACCURACY_FRACTIONS = ("0.25", "0.5", "0.75")
#: The per-person parameters written to trials.csv (UserConfig fields); the heading error's too,
#: which is not drawn per person but says which joystick user ran (--user-from, a sweep).
#: The gaze pipeline's fields a study can sweep: the log-linear fusion weights.
FUSION_FIELDS = ("gaze_weight", "joystick_weight")
USER_PARAMETERS = ("rationality", "speed", "noise", "reaction_time", "pause_rate", "modal",
                   "heading_sigma", "heading_tau")


#: The scenario keys a study sets per trial or by its own flags, so --set may not.
STUDY_KEYS = {"seed": "each pair's seed, from --seed", "layout.seed": "each scene's, from --seed",
              "layout.randomize": "true: each scene is drawn", "duration": "use --duration",
              "gaze.localization": "use --localization"}


@dataclasses.dataclass(frozen=True)
class Sweep:
    """One parameter set to each of ``values`` in turn: a simulated user's (``scope`` "user",
    a :class:`drake_sa.humans.user_config.UserConfig` field), its eyes' (``scope`` "gaze", a
    :class:`drake_sa.humans.eye_params.GazeUserParams` field) or a fusion weight (``scope``
    "fusion", :data:`FUSION_FIELDS` of :class:`drake_sa.sim.scenario.GazeConfig`)."""

    field: str
    scope: str
    values: tuple[float, ...]

    @property
    def affects(self) -> frozenset[str]:
        """The conditions whose trials change with the parameter."""
        return (frozenset(GAZE_CONDITIONS) if self.scope in ("gaze", "fusion")
                else frozenset(CONDITIONS))


def _fields_of_type(cls, kind: type) -> set[str]:
    return {f.name for f in dataclasses.fields(cls) if f.type in (kind.__name__, kind)}


_TRUTH = {"0": 0.0, "false": 0.0, "1": 1.0, "true": 1.0}


def parse_sweep(text: str) -> Sweep:
    """``FIELD=V1,V2,...`` → a :class:`Sweep`; ValueError says what is wrong.

    A number field of the eyes (GazeUserParams) or of the joystick user (UserConfig), or a
    yes/no field of the joystick user with values 0/1 (false/true), e.g. ``modal=0,1``.
    """
    field, sep, values_text = text.partition("=")
    field = field.strip()
    if not sep or not field or not values_text.strip():
        raise ValueError(f"'{text}' is not FIELD=V1,V2,...")
    gaze_fields = _fields_of_type(GazeUserParams, float)
    user_fields = _fields_of_type(UserConfig, float)
    flags = _fields_of_type(UserConfig, bool)
    if field in gaze_fields:
        scope = "gaze"
    elif field in user_fields | flags:
        scope = "user"
    elif field in FUSION_FIELDS:
        scope = "fusion"
    else:
        raise ValueError(f"unknown sweep field '{field}' (the eyes': "
                         f"{', '.join(sorted(gaze_fields))}; the joystick user's: "
                         f"{', '.join(sorted(user_fields | flags))}; the fusion's: "
                         f"{', '.join(FUSION_FIELDS)})")
    items = [v.strip().lower() for v in values_text.split(",")]
    try:
        values = tuple(_TRUTH[v] if field in flags else float(v) for v in items)
    except (KeyError, ValueError):
        kind = "0 or 1" if field in flags else "numbers"
        raise ValueError(f"sweep values of '{field}' must be {kind}: '{values_text}'") from None
    if len(set(values)) != len(values):
        raise ValueError(f"sweep values of '{field}' repeat: '{values_text}'")
    return Sweep(field, scope, values)


@dataclasses.dataclass(frozen=True)
class StudyConfig:
    """What a study runs. Small and picklable: every worker rebuilds its trials from it."""

    scenario: Path = DEFAULT_SCENARIO
    users: int = 10
    scenes: int = 4
    conditions: tuple[str, ...] = DEFAULT_CONDITIONS
    seed: int = 0
    sweep: Sweep | None = None
    #: Overrides the scenario's time limit [s] when set.
    duration: float | None = None
    #: How the gaze conditions find the objects in the world image: "projected" (the markers'
    #: known poses projected into the camera; fast) or "detected" (rendered and detected).
    localization: str = "projected"
    #: ``--set KEY=VALUE`` settings of the scenario, for every trial.
    settings: tuple[Setting, ...] = ()

    def __post_init__(self):
        if self.users < 1 or self.scenes < 1:
            raise ValueError("a study needs at least one user and one scene")
        if not 0 <= self.seed <= MAX_SEED:  # numpy raises deep in every trial otherwise
            raise ValueError(f"the study's seed must be in [0, {MAX_SEED}], got {self.seed}")
        unknown = [c for c in self.conditions if c not in CONDITIONS]
        if unknown or not self.conditions:
            raise ValueError(f"unknown conditions {unknown} (known: {', '.join(CONDITIONS)})")
        if len(set(self.conditions)) != len(self.conditions):
            raise ValueError(f"conditions repeat: {', '.join(self.conditions)}")
        if self.duration is not None and not self.duration > 0:
            raise ValueError("the duration must be positive")
        for setting in self.settings:
            if setting.key in STUDY_KEYS:
                raise ValueError(f"{setting.flag}: a study sets {setting.key} itself "
                                 f"({STUDY_KEYS[setting.key]})")
        keys = [s.key for s in self.settings]
        if len(set(keys)) != len(keys):
            raise ValueError(f"--set: a key is set twice ({', '.join(keys)})")

    def setting_overrides(self) -> dict:
        """The settings as :func:`~drake_sa.sim.scenario.load_scenario`'s overrides."""
        return {s.key: (s.flag, s.value) for s in self.settings}


def sweep_key(sweep: Sweep) -> str:
    """The scenario key a sweep sets: ``user.speed``, ``gaze.user.goal_fixation_share``,
    ``gaze.gaze_weight``."""
    return {"user": f"user.{sweep.field}", "gaze": f"gaze.user.{sweep.field}",
            "fusion": f"gaze.{sweep.field}"}[sweep.scope]


def check_study(config: StudyConfig) -> Scenario:
    """Loads the study's scenario with the study's overrides, and checks it once per sweep value
    with that value in the field it sets; returns the scenario without a sweep value.

    A sweep value passes exactly the checks of the scenario field it overrides (a ScenarioError
    naming ``--sweep FIELD=VALUE``), so a bad one fails before the first trial, not in each.
    """
    overrides = {**config.setting_overrides(),
                 "gaze.localization": ("--localization", config.localization)}
    if config.duration is not None:
        overrides["duration"] = ("--duration", config.duration)
    scenario = load_scenario(config.scenario, overrides)
    if config.sweep is not None:
        key = sweep_key(config.sweep)
        for value in config.sweep.values:
            flag = f"--sweep {config.sweep.field}={value:g}"
            load_scenario(config.scenario, {**overrides, key: (flag, value)})
    return scenario


@dataclasses.dataclass(frozen=True)
class TrialSpec:
    """One trial of a study. ``sweep_value`` is None for trials the sweep does not change."""

    user: int
    scene: int
    condition: str
    sweep_value: float | None = None


def plan_trials(config: StudyConfig) -> list[TrialSpec]:
    """Every (user, scene, condition) once per sweep value it depends on, in a fixed order."""
    sweep = config.sweep
    specs = []
    for user in range(config.users):
        for scene in range(config.scenes):
            for condition in config.conditions:
                if sweep is None or condition not in sweep.affects:
                    specs.append(TrialSpec(user, scene, condition))
                else:
                    specs.extend(TrialSpec(user, scene, condition, v) for v in sweep.values)
    return specs


def _seed_of(study_seed: int, name: str) -> int:
    return int(random_stream(study_seed, name).integers(2**31))


def scene_seed(study_seed: int, scene: int) -> int:
    return _seed_of(study_seed, f"study/scene/{scene}")


def pair_seed(study_seed: int, user: int, scene: int) -> int:
    return _seed_of(study_seed, f"study/pair/{user}/{scene}")


def sample_user_config(rng: np.random.Generator, base: UserConfig) -> UserConfig:
    """One simulated participant: ``base`` with its per-person parameters drawn around it.

    The spreads are our choice (no published per-person distributions for these quantities):
    rationality, noise and pause rate log-normal with σ = 0.5 in log (a factor of about 1.65 either
    way); speed normal with SD 0.15, clipped to [speed/2, 1]; reaction time normal with SD 0.05 s,
    clipped to [reaction_time/2, 2·reaction_time]. Every other field is ``base``'s, and a zero
    parameter stays zero (the noise-free special case samples to itself in those fields).
    """
    z = rng.standard_normal(5)  # always five draws, so each parameter has its own number

    def log_normal(value: float, zi: float) -> float:
        return float(value * math.exp(0.5 * zi)) if 0.0 < value < math.inf else value

    return dataclasses.replace(
        base,
        rationality=log_normal(base.rationality, z[0]),
        speed=float(np.clip(base.speed + 0.15 * z[1], 0.5 * base.speed, 1.0)),
        noise=log_normal(base.noise, z[2]),
        reaction_time=float(np.clip(base.reaction_time + 0.05 * z[3], 0.5 * base.reaction_time,
                                    2.0 * base.reaction_time)),
        pause_rate=log_normal(base.pause_rate, z[4]),
    )


def study_user(config: StudyConfig, base: UserConfig, user: int,
               sweep_value: float | None) -> UserConfig:
    """Participant ``user``: the same draws at every sweep value, around the swept base."""
    if config.sweep is not None and config.sweep.scope == "user" and sweep_value is not None:
        field = config.sweep.field
        value = bool(sweep_value) if isinstance(getattr(base, field), bool) else sweep_value
        base = dataclasses.replace(base, **{field: value})
    return sample_user_config(random_stream(config.seed, f"study/user/{user}"), base)


def trial_scenario(config: StudyConfig, spec: TrialSpec, base: Scenario) -> Scenario:
    """The scenario of one trial: ``base`` (not modified) with the spec's scene, user and seed."""
    scenario = _copy(base)
    scenario.seed = pair_seed(config.seed, spec.user, spec.scene)
    scenario.layout.randomize = True
    scenario.layout.seed = scene_seed(config.seed, spec.scene)
    scenario.user = study_user(config, scenario.user, spec.user, spec.sweep_value)
    scenario.gaze.localization = config.localization
    if config.sweep is not None and spec.sweep_value is not None:
        if config.sweep.scope == "gaze":
            scenario.gaze.user = {**scenario.gaze.user, config.sweep.field: spec.sweep_value}
        elif config.sweep.scope == "fusion":
            setattr(scenario.gaze, config.sweep.field, spec.sweep_value)
    if config.duration is not None:
        scenario.duration = config.duration
    return scenario


def _copy(scenario: Scenario) -> Scenario:
    """A copy whose parts a trial changes (layout, user, gaze) are its own."""
    return dataclasses.replace(scenario, layout=dataclasses.replace(scenario.layout),
                               user=dataclasses.replace(scenario.user),
                               gaze=dataclasses.replace(scenario.gaze))
