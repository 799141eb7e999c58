"""Running a study: trials in a local process pool or on Ray, journaled as they finish, then reported."""

from __future__ import annotations

import concurrent.futures
import contextlib
import dataclasses
import datetime
import fcntl
import hashlib
import importlib.metadata
import json
import logging
import multiprocessing
import os
import platform
import sys
import time
import typing
from collections.abc import Iterator
from pathlib import Path

from drake_sa.common.processes import worker_start
from drake_sa.common.progress import ProgressLine
from drake_sa.errors import DrakeSaError
from drake_sa.evaluation.statistics import normalized_curve
from drake_sa.sim.conditions import REFERENCE_CONDITION
from drake_sa.sim.scenario import Scenario, load_scenario
from drake_sa.study.plan import (
    ACCURACY_FRACTIONS,
    USER_PARAMETERS,
    StudyConfig,
    TrialSpec,
    pair_seed,
    plan_trials,
    scene_seed,
    trial_scenario,
)
from drake_sa.study.report import (
    group_indices,
    plot_group,
    plot_paired_differences,
    plot_sweep,
    summarize,
    summary_markdown,
    sweep_suffix,
    write_curves_csv,
    write_summary_json,
    write_trials_csv,
)

_log = logging.getLogger(__name__)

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
    from drake_sa.sim.trial import run_trial  # imports Drake's systems: keep it out of planning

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
        # One load per worker and study (a worker may serve several studies in one process).
        key = (config.scenario, repr(config.settings))
        if key not in _SCENARIOS:
            _SCENARIOS[key] = load_scenario(config.scenario, config.setting_overrides())
        scenario = trial_scenario(config, spec, _SCENARIOS[key])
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
    """The study's progress line: the trial count, elapsed time and an ETA."""

    def __init__(self, total: int, stream: typing.TextIO | None = None, width: int = 30):
        self.done = 0
        self._line = ProgressLine("study", total, stream, width=width, min_interval=0.0,
                                  describe=lambda done, _: f"{int(done)}/{total} trials")

    def advance(self) -> None:
        self.done += 1
        self._line.update(self.done)

    def close(self) -> None:
        self._line.close()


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
        # Ctrl-C is the parent's to handle: workers ignore it, and the parent cancels the rest.
        # They end with the parent (worker_start), so a killed study leaves no process behind.
        pool = concurrent.futures.ProcessPoolExecutor(jobs, mp_context=context,
                                                      initializer=worker_start,
                                                      initargs=(os.getpid(),))
        try:
            futures = {pool.submit(run_study_trial, config, spec): i
                       for i, spec in enumerate(specs)}
            for future in concurrent.futures.as_completed(futures):
                finished(futures[future], future.result())
        except BaseException:
            # A trial in flight would run to its end otherwise; the executor has no public way
            # to stop its workers before Python 3.14's terminate_workers().
            workers = list((getattr(pool, "_processes", None) or {}).values())
            pool.shutdown(wait=False, cancel_futures=True)
            for worker in workers:
                worker.terminate()
            raise
        pool.shutdown()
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


#: The journal's file name in a study's folder (what makes a folder one --resume can continue).
JOURNAL = "trials.jsonl"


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
        study are skipped, with a warning naming the line. A last line cut short (a write torn
        by a crash) is ended, so that the next trial starts a line of its own."""
        if not self.path.exists():
            return {}
        text = self.path.read_text()
        if text and not text.endswith("\n"):
            with open(self.path, "a") as f:
                f.write("\n")
        by_spec = {spec: i for i, spec in enumerate(specs)}
        done = {}
        for number, line in enumerate(text.splitlines(), start=1):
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


class StudyFolderBusy(DrakeSaError):
    """Another study is writing into the same output folder."""


@contextlib.contextmanager
def study_folder_lock(out: Path) -> Iterator[None]:
    """Holds ``out/.lock`` (an advisory flock) while a study writes into ``out``.

    A second study on the same folder is refused instead of truncating the first one's journal.
    The kernel drops the lock when its process ends, however it ends (kill -9 included), so a
    stale lock file (holding a dead process's id) never blocks a later study or ``--resume``:
    the next study takes it over. A study that ends removes the file.
    """
    path = out / ".lock"
    while True:
        f = open(path, "a+")
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            f.seek(0)
            owner = f.read().strip() or "unknown"
            f.close()
            raise StudyFolderBusy(f"--out {out}: another study (process {owner}) is writing "
                                  "there; wait for it or choose another folder") from None
        if _same_file(f, path):
            break
        f.close()  # its study ended and removed it between our open and our lock: again
    with f:
        f.seek(0)
        f.truncate()
        f.write(f"{os.getpid()}\n")
        f.flush()
        try:
            yield
        finally:
            # Removed while still held, so no study can lock the file this one is leaving.
            with contextlib.suppress(OSError):
                path.unlink()
            fcntl.flock(f, fcntl.LOCK_UN)


def _same_file(f: typing.IO, path: Path) -> bool:
    """Whether the open file ``f`` is still the one at ``path`` (not removed or replaced)."""
    try:
        return os.fstat(f.fileno()).st_ino == os.stat(path).st_ino
    except FileNotFoundError:
        return False


def run_study(config: StudyConfig, out: Path, jobs: int = 1, backend: str = "local",
              ray_address: str | None = None, progress: bool = True,
              resume: bool = False) -> dict:
    """Runs the study and writes its files into ``out``; returns the summary.

    With ``resume``, the trials already in ``out/trials.jsonl`` (of this same study) are kept
    and only the others run.
    """
    specs = plan_trials(config)
    out.mkdir(parents=True, exist_ok=True)
    with study_folder_lock(out):
        return _run_locked(config, specs, out, jobs, backend, ray_address, progress, resume)


def _run_locked(config: StudyConfig, specs: list[TrialSpec], out: Path, jobs: int, backend: str,
                ray_address: str | None, progress: bool, resume: bool) -> dict:
    journal = TrialJournal(out / JOURNAL, config)
    results = journal.load(specs) if resume else {}
    if not resume:
        journal.start()
    todo = [i for i in range(len(specs)) if i not in results]
    _log.info("study: %d trials (%d users × %d scenes × %s)%s, %d job(s) on %s", len(specs),
              config.users, config.scenes, ", ".join(config.conditions),
              f", {len(specs) - len(todo)} already done" if resume else "", jobs, backend)
    bar = Progress(len(todo)) if progress and todo else None

    def finished(k: int, result: dict) -> None:
        journal.append(specs[todo[k]], result)
        results[todo[k]] = result
        if bar is not None:
            bar.advance()

    start = time.perf_counter()
    run_trials(config, [specs[i] for i in todo], jobs, backend, ray_address, finished)
    wall = time.perf_counter() - start
    results = [results[i] for i in range(len(specs))]
    rows = [r["row"] for r in results]
    curves = [r["curve"] for r in results]
    write_trials_csv(out / "trials.csv", rows)
    write_curves_csv(out / "p_true.csv", rows, curves)
    summary = summarize(config, rows)
    write_summary_json(out / "summary.json", summary)
    (out / "summary.md").write_text(summary_markdown(summary))
    for (value, picked), group in zip(group_indices(config, rows), summary["groups"]):
        suffix = "" if value is None else sweep_suffix(config.sweep.field, value)
        title = "" if value is None else f" ({config.sweep.field} = {value:g})"
        plot_group(out, suffix, config.conditions, [rows[i] for i in picked],
                   [curves[i] for i in picked], title)
        plot_paired_differences(out, suffix, group, title, [rows[i] for i in picked])
    if (config.sweep is not None and REFERENCE_CONDITION in config.conditions
            and len(config.conditions) > 1):
        plot_sweep(out, summary)
    (out / "run.json").write_text(json.dumps(_run_record(jobs, backend, wall), indent=2) + "\n")
    errors = [r for r in rows if r.get("error")]
    for row in errors:
        _log.error("trial user %s scene %s %s: %s", row["user"], row["scene"],
                   row["condition"], row["error"])
    warned = sum(1 for r in rows if r.get("warnings"))
    if warned:
        _log.info("%d of %d trials logged warnings (the warnings column of trials.csv)", warned,
                  len(rows))
    return summary


def _run_record(jobs: int, backend: str, wall: float) -> dict:
    """How and where the study ran (kept out of summary.json, which must not depend on it)."""
    cpu = ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"command": " ".join(sys.argv), "finished": datetime.datetime.now().isoformat(),
            "wall_time_s": wall, "jobs": jobs, "backend": backend,
            "machine": {"platform": platform.platform(), "cpu": cpu, "cpus": os.cpu_count(),
                        "python": platform.python_version(),
                        "drake": importlib.metadata.version("drake")}}


def study_throughput(trials_per_run: int = 4, duration: float = 3.0) -> dict[str, float]:
    """Trials per wall minute of a small study with --jobs 1 and 2, and their ratio."""
    import tempfile

    config = StudyConfig(users=trials_per_run // 2, scenes=1, conditions=("teleop", "shared"),
                         duration=duration)
    per_minute = {}
    # Its few pairs are for timing only: the study's "rough intervals" warning would be noise.
    report_log = logging.getLogger("drake_sa.study.report")
    level = report_log.level
    report_log.setLevel(logging.ERROR)
    try:
        for jobs in (1, 2):
            with tempfile.TemporaryDirectory() as out:
                start = time.perf_counter()
                run_study(config, Path(out), jobs=jobs, progress=False)
                per_minute[jobs] = 60.0 * trials_per_run / (time.perf_counter() - start)
    finally:
        report_log.setLevel(level)
    return {"trials_per_minute_jobs_1": per_minute[1], "trials_per_minute_jobs_2": per_minute[2],
            "ratio_jobs_2_over_1": per_minute[2] / per_minute[1]}
