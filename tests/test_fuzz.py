"""The fuzz list kept: property-based mutations of scenarios, episodes and command lines.

Every bad input ends in exit status 2 and ONE line ``drake-sa: error: ...`` (or the input is
valid and the command runs); never a traceback, another exception or a hang. Hypothesis draws
the mutations (a value replaced by a nasty token, a line deleted or repeated, a header renamed,
bytes that are not UTF-8, a random episode.json, random flags and values); tests/test_bad_input.py
and the readers' own tests pin the cases found so far, one by one.

Bounded: a fixed number of examples per property, derandomized (each run tries the same inputs,
so the suite's result and time do not vary from run to run), everything in this process (the
CLI's ``main``, not a subprocess per example), and a trial or a study that would start is
stopped at its door by a stub. A guard alarm turns a hang into a failure.
"""

from __future__ import annotations

import contextlib
import io
import json
import signal
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from drake_sa.cli import main
from drake_sa.errors import DrakeSaError
from drake_sa.sim.scenario import DEFAULT_SCENARIO, load_scenario

pytestmark = pytest.mark.skipif(not hasattr(signal, "SIGALRM"), reason="the hang guard")

#: Seconds one example may take before it counts as a hang (a scenario loads in ~0.05 s once
#: its models are parsed, a replay of a tiny episode in ~0.02 s; a busy 2-core machine is slower).
HANG_S = 20
FUZZ = settings(max_examples=30, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow,
                                       HealthCheck.function_scoped_fixture])

DEFAULT_LINES = DEFAULT_SCENARIO.read_text().splitlines()

#: Values a person (or a bad script) might type where a scenario's value goes.
NASTY_VALUES = [
    ".nan", ".inf", "-.inf", "-5", "0", "1e300", "-1e300", "1e-300", "4294967296", "-1", "[]",
    "{}", "[1, 2]", "[.nan, 0, 0]", "[1e300, 0, 0]", "x", "''", '"1"', "~", "null", "true",
    "!Rpy {deg: [1e300, 0, 0]}", "!Rpy {deg: [1]}", "!Bogus {}", "&a [*a]", "*undefined",
    "[" * 200 + "]" * 200, "{a: {b: {c: {d: 1}}}}", "0x10", "1_000", "2001-01-01", "é", "\t",
]


class Hang(Exception):
    pass


@contextlib.contextmanager
def hang_guard(seconds: int = HANG_S):
    """Raises Hang in this (main) thread if the block takes longer than ``seconds``."""
    def alarm(signum, frame):
        raise Hang(f"no answer within {seconds} s")

    previous = signal.signal(signal.SIGALRM, alarm)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


def assert_one_line(error: str) -> None:
    lines = error.splitlines()
    assert len(lines) == 1, error
    assert "Traceback" not in error


# ---------------------------------------------------------------------------------------------
# Scenarios: a valid load or one ScenarioError line naming the file
# ---------------------------------------------------------------------------------------------

def _with_value(line: str, value: str) -> str:
    """``line`` with its value (after the last ': ' or the '- ') replaced by ``value``."""
    if ": " in line:
        return line[:line.rindex(": ") + 2] + value
    if line.lstrip().startswith("- "):
        return line[:line.index("- ") + 2] + value
    return line + value


@st.composite
def mutated_scenarios(draw) -> str:
    lines = list(DEFAULT_LINES)
    for _ in range(draw(st.integers(1, 3))):
        k = draw(st.integers(0, len(lines) - 1))
        kind = draw(st.sampled_from(["value", "value", "value", "delete", "repeat", "indent"]))
        if kind == "value":
            value = draw(st.one_of(st.sampled_from(NASTY_VALUES),
                                   st.floats(allow_nan=True, allow_infinity=True).map(repr),
                                   st.text(max_size=8)))
            lines[k] = _with_value(lines[k], value)
        elif kind == "delete":
            del lines[k]
        elif kind == "repeat":
            lines.insert(k, lines[k])
        else:
            lines[k] = " " * draw(st.integers(0, 6)) + lines[k].lstrip()
    return "\n".join(lines) + "\n"


@FUZZ
@given(text=mutated_scenarios())
def test_a_mutated_scenario_loads_or_is_one_error_line(text):
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "scenario.yaml"
        path.write_text(text, encoding="utf-8", errors="surrogateescape")
        with hang_guard():
            try:
                load_scenario(path)
            except DrakeSaError as e:
                assert_one_line(str(e))
                assert str(e).startswith(str(path)), e


# ---------------------------------------------------------------------------------------------
# Episodes: replay scores them or says, in one line, which file and line is wrong
# ---------------------------------------------------------------------------------------------

GAZE = "t,x,y,confidence\n0.0,0.5,0.2,0.9\n1.0,0.0,0.1,0.8\n1.9,0.1,0.0,1\n"
OBJECTS = "t,object,x,y\n0,cup,0,0\n0,can,10,0\n1.5,box,0,10\n"
EVENTS = "t,object,candidates\n2.0,cup,cup;can\n"
NASTY_CELLS = ["", "nan", "inf", "-inf", "1e308", "-1e308", "1e-320", "-1", "2", "abc", "0x1",
               " 1", "1,2", '"', "cup", "box;box", "🙂", "\x00", "1e400", "-0"]
JSON_VALUES = st.recursive(
    st.none() | st.booleans() | st.floats() | st.integers() | st.text(max_size=6),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=8), inner,
                                                                max_size=3),
    max_leaves=12)


@st.composite
def mutated_csv(draw, text: str) -> str:
    rows = [line.split(",") for line in text.splitlines()]
    for _ in range(draw(st.integers(1, 3))):
        r = draw(st.integers(0, len(rows) - 1))
        kind = draw(st.sampled_from(["cell", "cell", "cell", "drop", "repeat", "width"]))
        if kind == "cell":
            c = draw(st.integers(0, len(rows[r]) - 1))
            rows[r][c] = draw(st.sampled_from(NASTY_CELLS) | st.text(max_size=5))
        elif kind == "drop" and len(rows) > 1:
            del rows[r]
        elif kind == "repeat":
            rows.insert(r, list(rows[r]))
        elif kind == "width":
            rows[r] = rows[r][:-1] if draw(st.booleans()) else rows[r] + ["1"]
    return "\n".join(",".join(row) for row in rows) + "\n"


@st.composite
def mutated_episodes(draw) -> dict[str, bytes]:
    files = {"gaze.csv": GAZE, "objects.csv": OBJECTS, "events.csv": EVENTS}
    target = draw(st.sampled_from(sorted(files) + ["episode.json"]))
    if target == "episode.json":
        meta = draw(st.dictionaries(st.sampled_from(["units", "sigma", "participant",
                                                     "source", "other"]) | st.text(max_size=5),
                                    JSON_VALUES, max_size=4))
        files["episode.json"] = json.dumps(meta)
    else:
        files[target] = draw(mutated_csv(files[target]))
    raw = {name: text.encode("utf-8", "surrogatepass") for name, text in files.items()}
    if draw(st.integers(0, 9)) == 0:       # now and then, bytes that are not UTF-8
        raw[target] = raw[target].replace(b"0", b"\xff", 1)
    return raw


def run_main(argv: list[str]) -> tuple[int, str, str]:
    """``drake-sa ARGV`` in this process: (exit status, stdout, stderr)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(argv)
        except SystemExit as e:   # argparse: a bad option, or --help
            code = e.code if isinstance(e.code, int) else 2
    return code, out.getvalue(), err.getvalue()


def assert_ran_or_refused(code: int, stderr: str) -> None:
    """A valid run (0), or exit 2 and one error line (log lines before it are warnings)."""
    assert "Traceback" not in stderr, stderr
    if code == 0:
        return
    assert code == 2, stderr
    errors = [line for line in stderr.splitlines() if line.startswith("drake-sa: error: ")]
    assert len(errors) == 1 and stderr.rstrip().endswith(errors[0]), stderr
    assert_one_line(errors[0])


@FUZZ
@given(files=mutated_episodes())
def test_a_mutated_episode_is_scored_or_is_one_error_line(files):
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / "ep"
        folder.mkdir()
        for name, data in files.items():
            (folder / name).write_bytes(data)
        with hang_guard():
            code, _, stderr = run_main(["replay", str(folder), "--bootstrap", "10"])
        assert_ran_or_refused(code, stderr)


# ---------------------------------------------------------------------------------------------
# Command lines: random flags and values; a run that would start is stopped by a stub
# ---------------------------------------------------------------------------------------------

class WouldRun(Exception):
    """Raised by the stubs where a trial, a study or a benchmark would start: the command
    accepted its input."""


FLAG_VALUES = ["-1", "0", "0.5", "1", "1e-9", "1e300", "nan", "inf", "-inf", "", " ", "abc",
               "4294967296", "2", "teleop", "shared,bogus", "speed=-1", "noise=nan,0.1",
               "gaze_weight=1,1", "{tmp}", "{tmp}/missing", "/dev/null", "/proc/x"]
COMMANDS = {
    "simulate": ["--seed", "--condition", "--user", "--duration", "--realtime", "--scenario",
                 "--episode-out", "--out", "--wait-for-browser", "--serve"],
    "study": ["--seed", "--users", "--scenes", "--jobs", "--duration", "--conditions",
              "--sweep", "--localization", "--out", "--resume", "--scenario", "--user-from"],
    "replay": ["--model", "--sigma", "--sigma-deg", "--floor", "--min-confidence", "--leads",
               "--over-time-step", "--bootstrap", "--q", "--r", "--hazard-rate",
               "--likelihood-weight", "--json", "--objective"],
}
SWITCHES = {"--wait-for-browser", "--serve", "--resume"}


@st.composite
def command_lines(draw) -> list[str]:
    command = draw(st.sampled_from(sorted(COMMANDS)))
    argv = [command] + (["{ep}"] if command == "replay" else [])
    for flag in draw(st.lists(st.sampled_from(COMMANDS[command]), max_size=4)):
        argv.append(flag)
        if flag not in SWITCHES:
            argv.append(draw(st.sampled_from(FLAG_VALUES) | st.text(max_size=5)))
    return argv


@pytest.fixture
def stubs(monkeypatch):
    """Where each command would start its work, a stub that raises WouldRun."""
    import drake_sa.sim.trial
    import drake_sa.study.run

    def would_run(*args, **kwargs):
        raise WouldRun

    monkeypatch.setattr(drake_sa.sim.trial, "run_trial", would_run)
    monkeypatch.setattr(drake_sa.study.run, "run_study", would_run)


@FUZZ
@given(argv=command_lines())
def test_a_random_command_line_runs_or_is_one_error_line(argv, stubs, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("cli")
    episode = tmp / "ep"
    episode.mkdir()
    for name, text in (("gaze.csv", GAZE), ("objects.csv", OBJECTS), ("events.csv", EVENTS)):
        (episode / name).write_text(text)
    argv = [a.replace("{tmp}", str(tmp)).replace("{ep}", str(episode)) for a in argv]
    if argv[0] == "simulate":
        argv += ["--no-meshcat"]       # a Meshcat server per example is not what is tested
    if argv[0] in ("simulate", "study") and "--out" not in argv:
        argv += ["--out", str(tmp / "out")]
    # In the example's own folder: a relative path drawn (--json nan) is written there.
    with hang_guard(), contextlib.chdir(tmp) if hasattr(contextlib, "chdir") else _chdir(tmp):
        try:
            code, _, stderr = run_main(argv)
        except WouldRun:
            return                     # accepted: the run would start here
    assert_ran_or_refused(code, stderr)


@contextlib.contextmanager
def _chdir(folder: Path):
    """contextlib.chdir before Python 3.11."""
    import os

    before = os.getcwd()
    os.chdir(folder)
    try:
        yield
    finally:
        os.chdir(before)


def test_the_guard_catches_a_hang():
    import time

    with pytest.raises(Hang):
        with hang_guard(1):
            time.sleep(5)
