"""The study: simulated users × randomised scenes × conditions, paired, run in parallel.

Every (user, scene) pair runs under every condition with the same seeds, so the conditions are
compared on the same person in the same layout. A trial is fully determined by the study's
configuration and its :class:`TrialSpec`: the results do not depend on how many processes (or
which Ray workers) ran them, nor in what order.

The seeds, each its own named stream of the study seed (:func:`drake_sa.seeding.random_stream`):

- scene m: the layout's seed (``layout.seed``), shared by every user and condition;
- user u: the person's parameters, drawn around the scenario's ``user`` by
  :func:`drake_sa.user_model.sample_user_config`;
- pair (u, m): the scenario seed of the trial — the user's goal, joystick noise, eyes and head.
"""

from __future__ import annotations

import concurrent.futures
import dataclasses
import hashlib
import json
import logging
import multiprocessing
import sys
import time
import typing
from pathlib import Path

from drake_sa.diagram import CONDITIONS, GAZE_CONDITIONS
from drake_sa.gaze_user import GazeUserParams
from drake_sa.scenario import DEFAULT_SCENARIO, Scenario, UserConfig, load_scenario
from drake_sa.seeding import random_stream
from drake_sa.study_stats import normalized_curve
from drake_sa.user_model import sample_user_config

_log = logging.getLogger(__name__)

DEFAULT_CONDITIONS = ("teleop", "shared", "shared_gaze")
#: The condition every other one is compared with, pair by pair.
REFERENCE_CONDITION = "shared"
#: The fractions of a trial at which accuracy and p(true goal) are reported (metrics.py's).
ACCURACY_FRACTIONS = ("0.25", "0.5", "0.75")
#: The per-person parameters written to trials.csv (UserConfig fields).
USER_PARAMETERS = ("rationality", "speed", "noise", "reaction_time", "pause_rate", "modal")


@dataclasses.dataclass(frozen=True)
class Sweep:
    """One parameter set to each of ``values`` in turn: a simulated user's (``scope`` "user",
    a :class:`drake_sa.scenario.UserConfig` field) or its eyes' (``scope`` "gaze", a
    :class:`drake_sa.gaze_user.GazeUserParams` field)."""

    field: str
    scope: str
    values: tuple[float, ...]

    @property
    def affects(self) -> frozenset[str]:
        """The conditions whose trials change with the parameter."""
        return frozenset(GAZE_CONDITIONS) if self.scope == "gaze" else frozenset(CONDITIONS)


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
    else:
        raise ValueError(f"unknown sweep field '{field}' (the eyes': "
                         f"{', '.join(sorted(gaze_fields))}; the joystick user's: "
                         f"{', '.join(sorted(user_fields | flags))})")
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

    def __post_init__(self):
        if self.users < 1 or self.scenes < 1:
            raise ValueError("a study needs at least one user and one scene")
        unknown = [c for c in self.conditions if c not in CONDITIONS]
        if unknown or not self.conditions:
            raise ValueError(f"unknown conditions {unknown} (known: {', '.join(CONDITIONS)})")
        if len(set(self.conditions)) != len(self.conditions):
            raise ValueError(f"conditions repeat: {', '.join(self.conditions)}")
        if self.duration is not None and not self.duration > 0:
            raise ValueError("the duration must be positive")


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
    if config.sweep is not None and config.sweep.scope == "gaze" and spec.sweep_value is not None:
        scenario.gaze.user = {**scenario.gaze.user, config.sweep.field: spec.sweep_value}
    if config.duration is not None:
        scenario.duration = config.duration
    return scenario


def _copy(scenario: Scenario) -> Scenario:
    """A copy whose parts a trial changes (layout, user, gaze) are its own."""
    return dataclasses.replace(scenario, layout=dataclasses.replace(scenario.layout),
                               user=dataclasses.replace(scenario.user),
                               gaze=dataclasses.replace(scenario.gaze))


class _WarningLog(logging.Handler):
    """Collects the warnings a trial logs, so they land in its row instead of on the terminal."""

    def __init__(self):
        super().__init__(logging.WARNING)
        self.messages: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        message = record.getMessage()
        if message not in self.messages:
            self.messages.append(message)


_SCENARIOS: dict[Path, Scenario] = {}  # per process: each worker loads the file once


def run_study_trial(config: StudyConfig, spec: TrialSpec) -> dict:
    """Runs one trial; returns {"row": trials.csv row, "curve": p(true goal) on normalised time}.

    A trial that raises is not lost with the study: its row carries the error instead.
    """
    from drake_sa.trial import run_trial  # imports Drake's systems: keep it out of planning

    row = {"user": spec.user, "scene": spec.scene, "condition": spec.condition,
           "sweep_field": config.sweep.field if config.sweep is not None else "",
           "sweep_value": spec.sweep_value,
           "seed": pair_seed(config.seed, spec.user, spec.scene),
           "scene_seed": scene_seed(config.seed, spec.scene)}
    logger = logging.getLogger("drake_sa")
    warnings, propagate = _WarningLog(), logger.propagate
    logger.addHandler(warnings)
    logger.propagate = False
    try:
        if config.scenario not in _SCENARIOS:
            _SCENARIOS[config.scenario] = load_scenario(config.scenario)
        scenario = trial_scenario(config, spec, _SCENARIOS[config.scenario])
        row.update({f"user_{name}": getattr(scenario.user, name) for name in USER_PARAMETERS})
        result = run_trial(scenario, spec.condition)
    except Exception as e:  # noqa: BLE001 — recorded in the row, reported by the study
        row["error"] = f"{type(e).__name__}: {e}"
        return {"row": row, "curve": None}
    finally:
        logger.removeHandler(warnings)
        logger.propagate = propagate
    metrics = dict(result.metrics)
    for fraction, leads in metrics.pop("accuracy_at").items():
        metrics[f"accuracy_at_{fraction}"] = leads
    row.update(metrics)
    row["error"] = ""
    row["warnings"] = " | ".join(warnings.messages)
    header = result.trace_header
    times = result.trace[:, header.index("t")]
    p_true = result.trace[:, header.index(f"p_{metrics['goal']}")]
    # p(true goal) at the fractions accuracy_at uses: 0.25, 0.5, 0.75 of a 5-point grid.
    for fraction, value in zip(ACCURACY_FRACTIONS, normalized_curve(times, p_true, 5)[1:4]):
        row[f"p_true_at_{fraction}"] = float(value)
    curve = normalized_curve(times, p_true)
    return {"row": row, "curve": [float(v) for v in curve]}


class Progress:
    """A one-line progress bar with the trial count and an ETA (plain lines when not a TTY)."""

    def __init__(self, total: int, stream: typing.TextIO | None = None, width: int = 30):
        self.total, self.width = total, width
        self.stream = sys.stderr if stream is None else stream
        self.start = time.perf_counter()
        self.done = 0
        self._last_decile = -1
        self._tty = self.stream.isatty()

    def advance(self) -> None:
        self.done += 1
        elapsed = time.perf_counter() - self.start
        eta = elapsed / self.done * (self.total - self.done)
        filled = round(self.width * self.done / self.total)
        line = (f"study [{'#' * filled}{'.' * (self.width - filled)}] {self.done}/{self.total} "
                f"trials, {_clock(elapsed)} elapsed, ETA {_clock(eta)}")
        if self._tty:
            end = "\n" if self.done == self.total else ""
            print(f"\r{line}", end=end, file=self.stream, flush=True)
        elif (decile := 10 * self.done // self.total) != self._last_decile:
            self._last_decile = decile
            print(line, file=self.stream, flush=True)


def _clock(seconds: float) -> str:
    minutes, s = divmod(int(round(seconds)), 60)
    hours, m = divmod(minutes, 60)
    return f"{hours}:{m:02d}:{s:02d}" if hours else f"{m:02d}:{s:02d}"


def run_trials(config: StudyConfig, specs: list[TrialSpec], jobs: int = 1,
               backend: str = "local", ray_address: str | None = None,
               on_result: typing.Callable[[int, dict], None] | None = None) -> list[dict]:
    """Runs ``specs`` and returns their results in the order of ``specs``.

    ``local`` with one job runs in this process; with more, in a pool of ``jobs`` fresh
    (spawned) processes. ``ray`` submits one task per trial to the Ray cluster at
    ``ray_address`` (None: a local Ray runtime with ``jobs`` CPUs). ``on_result(i, result)``
    is called in this process as each trial finishes, in the order they finish.
    """
    if jobs < 1:
        raise ValueError("jobs must be at least 1")
    if backend not in ("local", "ray"):
        raise ValueError(f"unknown backend '{backend}' (local, ray)")
    results: list[dict | None] = [None] * len(specs)

    def finished(i: int, result: dict) -> None:
        results[i] = result
        if on_result is not None:
            on_result(i, result)

    if backend == "ray":
        _run_on_ray(config, specs, jobs, ray_address, finished)
    elif jobs == 1:
        for i, spec in enumerate(specs):
            finished(i, run_study_trial(config, spec))
    else:
        context = multiprocessing.get_context("spawn")  # Drake is not fork-safe once initialised
        with concurrent.futures.ProcessPoolExecutor(jobs, mp_context=context) as pool:
            futures = {pool.submit(run_study_trial, config, spec): i
                       for i, spec in enumerate(specs)}
            for future in concurrent.futures.as_completed(futures):
                finished(futures[future], future.result())
    return results


def _run_on_ray(config: StudyConfig, specs: list[TrialSpec], jobs: int,
                ray_address: str | None, finished: typing.Callable[[int, dict], None]) -> None:
    try:
        import ray
    except ImportError:
        raise RuntimeError("--backend ray needs Ray: pip install 'drake-sa[ray]'") from None
    started = not ray.is_initialized()
    if started:
        if ray_address is None:
            ray.init(num_cpus=jobs, include_dashboard=False, log_to_driver=False)
        else:
            ray.init(address=ray_address, log_to_driver=False)
    try:
        task = ray.remote(num_cpus=1)(run_study_trial)
        refs = [task.remote(config, spec) for spec in specs]
        index = {ref: i for i, ref in enumerate(refs)}
        pending = list(refs)
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            for ref in ready:
                finished(index[ref], ray.get(ref))
    finally:
        if started:
            ray.shutdown()


class TrialJournal:
    """``trials.jsonl``: each finished trial as one JSON line, written as it finishes.

    A study that is interrupted (a crash, a stopped job, a full disk) keeps every trial it
    finished, and ``--resume`` runs only the rest. Each line carries the study's key (its
    configuration and the scenario file's contents), so trials of another study are not mixed in.
    """

    def __init__(self, path: Path, config: StudyConfig):
        self.path = path
        text = Path(config.scenario).read_bytes() if Path(config.scenario).is_file() else b""
        self.key = f"{config!r} {hashlib.sha256(text).hexdigest()[:16]}"

    def start(self) -> None:
        """A new journal (an old one is replaced)."""
        self.path.write_text("")

    def load(self, specs: list[TrialSpec]) -> dict[int, dict]:
        """The results already journaled for ``specs``, by index. Trials that raised are left
        out (to run again, e.g. after a fix); lines that are cut short or belong to another
        study are skipped, with a warning naming the line."""
        if not self.path.exists():
            return {}
        by_spec = {spec: i for i, spec in enumerate(specs)}
        done = {}
        for number, line in enumerate(self.path.read_text().splitlines(), start=1):
            try:
                entry = json.loads(line)
                spec = TrialSpec(**entry["spec"])
                result = entry["result"]
            except (ValueError, KeyError, TypeError) as e:
                _log.warning("%s:%d: skipping an unreadable line (%s)", self.path, number, e)
                continue
            if entry.get("study") != self.key or spec not in by_spec:
                _log.warning("%s:%d: skipping a trial of another study", self.path, number)
                continue
            if not result["row"].get("error"):
                done[by_spec[spec]] = result
        return done

    def append(self, spec: TrialSpec, result: dict) -> None:
        line = json.dumps({"study": self.key, "spec": dataclasses.asdict(spec), "result": result})
        with open(self.path, "a") as f:
            f.write(line + "\n")
