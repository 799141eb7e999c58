"""Bad input, table-driven: every number or path a user supplies, in a scenario file, on the
command line or in a study sweep, ends in ONE line ``drake-sa: error: WHERE: WHAT`` and exit
status 2, before any work: no traceback, no Drake assertion, no numpy error, no simulation.

Each case is (description, CLI arguments or a YAML edit of diagrams/default.yaml, the expected
part of the error line). The cases run ``drake_sa.cli.main`` in this process (the same code
and error formatting, without paying Drake's import for each; a scenario case after checking
that the scenario does fail to load, so that a check that regressed cannot start a trial here).
A few of each kind also go through the real command in a subprocess. Each case must finish
within NO_WORK_S: a trial of the default scenario takes longer than that, a failure in the
loader about 1-2 s.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import subprocess
import sys
import time
from pathlib import Path

import pytest

from drake_sa.cli import main
from drake_sa.errors import ScenarioError
from drake_sa.sim.scenario import DEFAULT_SCENARIO, load_scenario
from tests.support import REPO

HAS_RAY = importlib.util.find_spec("ray") is not None

DEFAULT_TEXT = DEFAULT_SCENARIO.read_text()
#: A case that takes longer did more than check its input (the default trial, 30 simulated s,
#: takes about 25 s; a loader failure 1-2 s in a subprocess, on a busy 2-core machine).
NO_WORK_S = 10.0
#: A path no one (not even root) can create anything in.
UNWRITABLE = "/proc/drake-sa-test/out"


@dataclasses.dataclass(frozen=True)
class Cli:
    """A command line. ``{tmp}``, ``{file}`` (an existing file) and ``{dir}`` (an existing
    folder) in the arguments are filled in; the command gets a short trial and an ``--out`` in
    tmp unless the case sets them, so that a check that regressed costs seconds, not minutes."""

    description: str
    args: tuple[str, ...]
    expected: str

    def argv(self, tmp: Path) -> list[str]:
        places = {"tmp": str(tmp), "file": str(tmp / "a_file"), "dir": str(tmp / "a_dir")}
        argv = [a.format(**places) for a in self.args]
        command, given = argv[0], set(argv)
        if command in ("simulate", "study") and "--out" not in given:
            argv += ["--out", str(tmp / "out")]
        if command == "simulate":
            argv += [] if "--duration" in given else ["--duration", "0.5"]
            argv += ["--no-meshcat"]
        if command == "study":
            guard = {"--users": "1", "--scenes": "1", "--conditions": "teleop",
                     "--duration": "0.5", "--jobs": "1"}
            argv += [x for flag, value in guard.items() if flag not in given
                     for x in (flag, value)]
            argv += ["--no-progress"]
        return argv


@dataclasses.dataclass(frozen=True)
class Yaml:
    """The default scenario with ``old`` (which occurs once) replaced by ``new``. The error must
    name the line containing ``at`` (default: ``new``'s first line) and ``key``."""

    description: str
    old: str
    new: str
    key: str
    expected: str
    at: str = ""
    encoding: str = "utf-8"
    #: More command-line arguments (a flag that overrides the key).
    args: tuple[str, ...] = ()

    def write(self, tmp: Path) -> tuple[Path, int]:
        assert DEFAULT_TEXT.count(self.old) == 1, self.old
        text = DEFAULT_TEXT.replace(self.old, self.new)
        needle = self.at or self.new.splitlines()[0]
        lines = [i + 1 for i, line in enumerate(text.splitlines()) if needle in line]
        assert len(lines) == 1, (needle, lines)
        path = tmp / "scenario.yaml"
        path.write_bytes(text.encode(self.encoding))
        return path, lines[0]


#: The cup's place in the default scenario, and its key.
CUP = "body: {translation: [0.57, -0.10, 0.0]}"
CUP_KEY = "directives[7].add_model.default_free_body_pose.body"


def before_duration(line: str) -> tuple[str, str]:
    """(old, new) that add ``line`` (a top-level mapping) to the default scenario."""
    return "duration: 30.0\n", f"{line}\nduration: 30.0\n"


CLI_CASES = [
    # Seeds and counts (argparse types, reworded to the one line).
    Cli("negative seed", ("simulate", "--seed", "-1"),
        "argument --seed: must be an integer in [0, 4294967295], got -1"),
    Cli("negative study seed", ("study", "--seed", "-1"),
        "argument --seed: must be an integer in [0, 4294967295], got -1"),
    Cli("no users", ("study", "--users", "0"), "argument --users: must be an integer in [1, "),
    Cli("negative users", ("study", "--users", "-3"), "argument --users: must be an integer in"),
    Cli("no scenes", ("study", "--scenes", "0"), "argument --scenes: must be an integer in [1, "),
    Cli("no jobs", ("study", "--jobs", "0"), "argument --jobs: must be an integer in [1, 1024]"),
    Cli("no repeats", ("bench", "--repeats", "0"), "argument --repeats: must be an integer in "
        "[1, 100]"),
    Cli("negative repeats", ("bench", "--repeats", "-1"), "argument --repeats:"),
    Cli("a seed that is not a number", ("simulate", "--seed", "abc"),
        "argument --seed: must be an integer, got 'abc'"),
    Cli("an unknown condition (argparse's choice)", ("simulate", "--condition", "bogus"),
        "argument --condition: invalid choice: 'bogus'"),
    Cli("an unknown user (argparse's choice)", ("simulate", "--user", "bogus"),
        "argument --user: invalid choice: 'bogus'"),
    Cli("an unknown sweep field", ("study", "--sweep", "nope=1"),
        "argument --sweep: unknown sweep field 'nope'"),
    Cli("a not-a-number real-time rate", ("simulate", "--realtime", "nan"),
        "argument --realtime: must be 0 (as fast as possible) or in [0.1, 100]"),
    Cli("a real-time rate of 1e-9 (a trial of 30 years)", ("simulate", "--realtime", "1e-9"),
        "argument --realtime: must be 0 (as fast as possible) or in [0.1, 100] (0.1 is ten "
        "times slower than real time), got 1e-09"),
    Cli("a negative bench time", ("bench", "--sim-time", "-1"),
        "argument --sim-time: must be in (0, 3600] s"),
    # Replay's numbers, refused by the parser before any episode is read.
    Cli("a negative number of fit iterations", ("replay", "{dir}", "--fit", "--iterations", "-5"),
        "argument --iterations: must be an integer in [1, 100000], got -5"),
    Cli("a negative first simplex step", ("replay", "{dir}", "--fit", "--step", "-1"),
        "argument --step: must be in (0, 10] in log parameters"),
    Cli("a confidence threshold above 1", ("replay", "{dir}", "--min-confidence", "2"),
        "argument --min-confidence: must be in [0, 1]"),
    Cli("an HMM floor above 1", ("replay", "{dir}", "--model", "hmm", "--floor", "2"),
        "argument --floor: must be in [0, 1]"),
    Cli("no bootstrap draws", ("replay", "{dir}", "--bootstrap", "0"),
        "argument --bootstrap: must be an integer in [1, 1000000], got 0"),
    # Output paths, checked before anything runs.
    Cli("simulate --out at a file", ("simulate", "--out", "{file}"), "--out {file}: is a file"),
    Cli("simulate --out under a file", ("simulate", "--out", "{file}/sub"),
        "--out {file}/sub: {file} is a file, so no folder can be made under it"),
    Cli("simulate --out at /dev/null", ("simulate", "--out", "/dev/null"),
        "--out /dev/null: is a device; give a folder"),
    Cli("simulate --out unwritable", ("simulate", "--out", UNWRITABLE),
        f"--out {UNWRITABLE}: /proc is not writable"),
    Cli("study --out at a file", ("study", "--out", "{file}"), "--out {file}: is a file"),
    Cli("study --out under a file", ("study", "--out", "{file}/sub"),
        "--out {file}/sub: {file} is a file"),
    Cli("study --out at /dev/null", ("study", "--out", "/dev/null"),
        "--out /dev/null: is a device"),
    Cli("study --out unwritable", ("study", "--out", UNWRITABLE), f"--out {UNWRITABLE}: /proc is "
        "not writable"),
    # An empty path was the current folder: the study's files landed there.
    Cli("simulate --out ''", ("simulate", "--out", ""),
        "argument --out: must not be empty, got '' (give '.' for the current folder)"),
    Cli("study --out ''", ("study", "--out", ""), "argument --out: must not be empty"),
    Cli("simulate --episode-out ' '", ("simulate", "--condition", "shared_gaze", "--episode-out",
                                       " "), "argument --episode-out: must not be empty"),
    Cli("bench --json ''", ("bench", "--json", ""), "argument --json: must not be empty"),
    # --resume only continues a study: elsewhere it silently started a fresh one.
    Cli("--resume on a missing folder", ("study", "--resume", "--out", "{tmp}/missing"),
        "--resume --out {tmp}/missing: no such folder (run without --resume to start the study "
        "there)"),
    Cli("--resume on an empty folder", ("study", "--resume", "--out", "{dir}"),
        "--resume --out {dir}: an empty folder (no trials.jsonl; run without --resume"),
    Cli("--resume on a folder that is not a study's", ("study", "--resume", "--out", "{tmp}"),
        "--resume --out {tmp}: not a study's folder (no trials.jsonl;"),
    Cli("bench --json at a folder", ("bench", "--json", "{dir}"), "--json {dir}: is a folder"),
    Cli("bench --json under a file", ("bench", "--json", "{file}/x.json"),
        "--json {file}/x.json: {file} is a file"),
    Cli("bench --json at /dev/null", ("bench", "--json", "/dev/null"),
        "--json /dev/null: is a device"),
    Cli("bench --json unwritable", ("bench", "--json", "/proc/x.json"),
        "--json /proc/x.json: /proc is not writable"),
    Cli("--episode-out without gaze", ("simulate", "--condition", "teleop", "--episode-out",
                                       "{tmp}/episode"),
        "--episode-out needs a gaze condition (shared_gaze, gaze_only), not teleop"),
    Cli("--ray-address without Ray", ("study", "--ray-address", "127.0.0.1:1"),
        "--ray-address needs --backend ray"),
    # Ray is an extra of its own: without it, --backend ray says how to get it.
    Cli("an unreachable Ray cluster", ("study", "--backend", "ray", "--ray-address",
                                       "127.0.0.1:1"),
        "--ray-address 127.0.0.1:1: cannot connect to 127.0.0.1:1 within 5 s" if HAS_RAY else
        "--backend ray needs Ray: pip install 'drake-sa[ray]'"),
    # The scenario file itself.
    Cli("--scenario at a folder", ("simulate", "--scenario", "{dir}"),
        "{dir}: cannot read the scenario file (Is a directory)"),
    Cli("--scenario missing", ("study", "--scenario", "{tmp}/missing.yaml"),
        "{tmp}/missing.yaml: cannot read the scenario file (No such file or directory)"),
    Cli("an infinite duration", ("simulate", "--duration", "inf"),
        "argument --duration: must be in (0, 3600] s (a trial's time limit; an hour at most), "
        "got inf"),
    Cli("a NaN study duration", ("study", "--duration", "nan"),
        "argument --duration: must be in (0, 3600] s"),
    # Flags checked as the scenario field they set (the scenario is loaded first: ~1-2 s).
    Cli("a duration shorter than the control period", ("simulate", "--duration", "0.01"),
        "--duration: the control period (0.025 s) must not exceed the trial's duration "
        "(--duration) (0.01 s)"),
    Cli("a negative speed sweep", ("study", "--sweep", "speed=-1"),
        "--sweep speed=-1: must be in (0, 1] (a fraction of full deflection), got -1.0"),
    Cli("a NaN noise sweep", ("study", "--sweep", "noise=nan"),
        "--sweep noise=nan: must be in [0, 1] (a fraction of full deflection), got nan"),
]

YAML_CASES = [
    # Tracebacks before: a numpy or Drake error, or a 3.5 TiB allocation.
    Yaml("a huge gaze sigma", *before_duration("gaze: {sigma_deg: 1e300}"), "gaze.sigma_deg",
         "must be in (0, 90] deg"),
    Yaml("a huge reaction time", *before_duration("user: {reaction_time: 1e9}"),
         "user.reaction_time", "must be in [0, 2] s (human reaction times are 0.2-0.3 s)"),
    Yaml("an unknown contact approximation", "discrete_contact_approximation: sap",
         "discrete_contact_approximation: bogus", "plant_config.discrete_contact_approximation",
         "'bogus' is not one of sap, similar, lagged, tamsi"),
    Yaml("an unknown end-effector frame", *before_duration("robot: {ee_frame: no_such_frame}"),
         "robot.ee_frame", "model 'jaco' has no frame named 'no_such_frame'"),
    Yaml("a joint position of 100 rad", "j2s7s300_joint_2: [3.441]", "j2s7s300_joint_2: [100]",
         "directives[0].add_model.default_joint_positions.j2s7s300_joint_2",
         "100 rad is outside the joint's limits [0.8203, 5.463] rad"),
    Yaml("a file that is not UTF-8", "seed: 0", "seed: 0  # café", "",
         "not UTF-8 text (byte 0xe9); save the scenario as UTF-8", encoding="latin-1"),
    # Silent before.
    Yaml("a duplicated key", "seed: 0\n", "seed: 0\nseed: 1\n", "seed",
         "duplicate key (also on line 76; YAML would keep only the last)", at="seed: 1"),
    Yaml("a negative linear speed", *before_duration("controller: {max_linear_speed: -0.2}"),
         "controller.max_linear_speed", "must be in (0, 0.5] m/s (the JACO2 is rated at 0.2 m/s)"),
    Yaml("a zero linear speed", *before_duration("controller: {max_linear_speed: 0}"),
         "controller.max_linear_speed", "must be in (0, 0.5] m/s"),
    Yaml("a huge linear speed", *before_duration("controller: {max_linear_speed: 1e6}"),
         "controller.max_linear_speed", "must be in (0, 0.5] m/s (the JACO2 is rated at 0.2 "
         "m/s), got 1000000.0"),
    Yaml("a 10 s control period in a 3 s trial", "duration: 30.0",
         "controller: {control_period: 10}\nduration: 3.0", "controller.control_period",
         "must be in [0.001, 0.1] s"),
    Yaml("a control period longer than the trial", "duration: 30.0",
         "controller: {control_period: 0.1}\nduration: 0.05", "controller.control_period",
         "the control period (0.1 s) must not exceed the trial's duration (0.05 s)"),
    Yaml("a negative softmin temperature",
         *before_duration("controller: {softmin_temperature: -1}"),
         "controller.softmin_temperature", "must be in (0, 10]"),
    Yaml("a confidence threshold above 1", *before_duration("gaze: {min_confidence: 2}"),
         "gaze.min_confidence", "must be in [0, 1]"),
    Yaml("an infinite belief beta", *before_duration("belief: {beta: .inf}"), "belief.beta",
         "must be in [0, 100] (4 is the reference's evidence rate), got inf"),
    Yaml("an infinite duration", "duration: 30.0", "duration: .inf", "duration",
         "must be in (0, 3600] s (a trial's time limit; an hour at most), got inf"),
    Yaml("a NaN noise", *before_duration("user: {noise: .nan}"), "user.noise",
         "must be in [0, 1]"),
    Yaml("a NaN pose", "translation: [0.55, 0.0, 0.0]", "translation: [.nan, 0.0, 0.0]",
         "directives[3].add_weld.X_PC.translation[0]", "must be a finite number"),
    # Hangs before.
    Yaml("a 0.1 µs control period", *before_duration("controller: {control_period: 1e-7}"),
         "controller.control_period", "must be in [0.001, 0.1] s (10 Hz to 1 kHz"),
    Yaml("a 1 MHz eye tracker", *before_duration("gaze: {fps: 1e6}"), "gaze.fps",
         "must be in [1, 240] Hz (Pupil Core's eye cameras reach 200 Hz)"),
    Yaml("100000 side grasps", "- {object: jar}", "- {object: jar, num_side_grasps: 100000}",
         "goals[0].num_side_grasps", "must be an integer in [1, 64]"),
    Yaml("a continuous plant", "  time_step: 0.002", "  time_step: 0", "plant_config.time_step",
         "must be in [0.0001, 0.01] s (a discrete plant; 0 would be a continuous one"),
    Yaml("1 µs fixations", *before_duration("gaze: {user: {fixation_mean_s: 1.0e-6}}"),
         "gaze.user.fixation_mean_s", "must be in [0.05, 10] s"),
    # Hangs and tracebacks before: the readers' own bounds.
    Yaml("an alias bomb (9^9 values)", *before_duration(
        "bomb: [&a [x, x, x, x, x, x, x, x, x], "
        + ", ".join(f"&{b} [{', '.join([f'*{a}'] * 9)}]" for a, b in zip("abcdefgh", "bcdefghi"))
        + "]"), "", "more than 100,000 values once its aliases are expanded"),
    Yaml("an alias inside its own anchor", *before_duration("loop: &a [*a]"), "",
         "nested more than 64 levels deep once its aliases are expanded"),
    Yaml("1,000 levels of nesting", *before_duration("gaze: " + "[" * 1000 + "]" * 1000), "",
         "nested more than 64 levels deep"),
    # A file's bad value is an error even when a flag overrides it (the next run would use it).
    Yaml("a negative duration under --duration", "duration: 30.0", "duration: -5", "duration",
         "must be in (0, 3600] s (a trial's time limit; an hour at most), got -5.0",
         args=("--duration", "0.5")),
    Yaml("a duration of 1e300 under --duration", "duration: 30.0", "duration: 1e300",
         "duration", "must be in (0, 3600] s", args=("--duration", "0.5")),
    Yaml("a NaN duration under --duration (not blamed on the flag)", "duration: 30.0",
         "duration: .nan", "duration", "must be in (0, 3600] s", args=("--duration", "0.5")),
    # Found by tests/test_fuzz.py: PyYAML's reader error was a traceback, a scalar translation
    # pybind's four-line message.
    Yaml("a control character", "seed: 0", "seed: 0\x1f", "",
         "YAML syntax error: the character U+001F is not allowed in YAML"),
    Yaml("a translation that is one number", "translation: [0.55, 0.0, 0.0]",
         "translation: 0x10", "directives[3].add_weld.X_PC.translation",
         "expected a list of numbers"),
    # Drake's vectors and angles: pybind's message had no key or line; 1e300° was accepted.
    Yaml("a translation of two numbers", "translation: [0.55, 0.0, 0.0]",
         "translation: [0.55, 0.0]", "directives[3].add_weld.X_PC.translation",
         "needs 3 numbers, got 2"),
    Yaml("a rotation of 1e300 degrees", "deg: [0.0, 0.0, 20.0]", "deg: [0.0, 0.0, 1e300]",
         "directives[5].add_model.default_free_body_pose.body.rotation.deg[2]",
         "must be in [-360, 360] deg (a full turn either way), got 1e+300"),
    # Each gain list blamed for its own length (three kp gains were blamed on robot.kd).
    Yaml("three kp gains", *before_duration("robot: {kp: [400, 800, 400]}"), "robot.kp",
         "needs one gain per actuator of 'jaco' (10), got 3"),
    Yaml("three kd gains", *before_duration("robot: {kd: [40, 80, 40]}"), "robot.kd",
         "needs one gain per actuator of 'jaco' (10), got 3"),
    # Where the objects stand (accepted before: Drake pushed them out, dropped them or flew them
    # apart, and the trial went on).
    *[Yaml(description, CUP, CUP.replace("[0.57, -0.10, 0.0]", place), CUP_KEY, expected,
           at="[" + place.strip("[]") + "]")
      for description, place, expected in (
          ("an object under the table top", "[0.57, -0.10, -0.2]",
           "'cup' is under the table top: its bottom is at z = -0.2 m, the top at 0 m"),
          ("an object off the table", "[0.57, -0.90, 0.0]",
           "'cup' at (0.57, -0.9) m is not on the table top (its footprint must lie within "
           "x in [0.15, 0.95] m, y in [-0.6, 0.6] m)"),
          ("an object over the table's edge", "[0.93, -0.10, 0.0]",
           "'cup' at (0.93, -0.1) m is not on the table top"),
          ("an object behind the robot's base", "[-0.30, -0.10, 0.0]",
           "'cup' at (-0.3, -0.1) m is not on the table top"),
          ("an object inside the robot's base", "[0.0, 0.01, 0.0]",
           "'cup' at (0, 0.01) m is inside the robot's base (at (0, 0) m, j2s7s300_link_base)"),
          ("two objects at one point", "[0.580, 0.220, 0.0]",
           "'cup' at (0.58, 0.22) m overlaps 'jar' at (0.58, 0.22) m"),
          ("two objects overlapping by a centimetre", "[0.58, 0.15, 0.0]",
           "'cup' at (0.58, 0.15) m overlaps 'jar' at (0.58, 0.22) m"),
      )],
    Yaml("a random layout's region off the table",
         "randomize: false\n  region_min: [0.54, -0.32]\n  region_max: [0.82, 0.32]",
         "randomize: true\n  region_min: [0.54, -0.32]\n  region_max: [0.82, 0.90]",
         "layout.region_max",
         "[0.82, 0.9] is not on the table top (x in [0.15, 0.95] m, y in [-0.6, 0.6] m)",
         at="region_max: [0.82, 0.90]"),
]

#: The scenario cases that also go through a subprocess: one of each failure stage.
YAML_SUBPROCESS = ("a huge gaze sigma", "a duplicated key", "a file that is not UTF-8",
                   "an alias bomb (9^9 values)", "1,000 levels of nesting",
                   "a joint position of 100 rad")


def assert_one_error_line(code: int, stderr: str, stdout: str, elapsed: float,
                          tmp: Path) -> str:
    """The common verdict: status 2, one stderr line, nothing run, nothing written."""
    assert code == 2, stderr
    assert "Traceback" not in stderr, stderr
    lines = stderr.splitlines()
    assert len(lines) == 1, stderr
    assert lines[0].startswith("drake-sa: error: "), stderr
    assert stdout == "", stdout
    assert elapsed < NO_WORK_S, f"{elapsed:.1f} s: did it run something?"
    assert not (tmp / "out").exists(), "an output folder was made"
    return lines[0]


def run_cli(argv: list[str]) -> tuple[subprocess.CompletedProcess, float]:
    start = time.perf_counter()
    result = subprocess.run([sys.executable, "-m", "drake_sa.cli", *argv], cwd=REPO,
                            capture_output=True, text=True, timeout=120,
                            stdin=subprocess.DEVNULL)
    return result, time.perf_counter() - start


@pytest.fixture
def places(tmp_path: Path) -> Path:
    (tmp_path / "a_file").write_text("not a folder\n")
    (tmp_path / "a_dir").mkdir()
    return tmp_path


#: The command-line cases that also go through a subprocess: one of each stage (argparse's
#: type, its choice, an option check before Drake, an output folder, a scenario with a flag,
#: a study's sweep value).
CLI_SUBPROCESS = ("negative seed", "an unknown condition (argparse's choice)",
                  "a real-time rate of 1e-9 (a trial of 30 years)", "simulate --out unwritable",
                  "a duration shorter than the control period", "a NaN noise sweep")


@pytest.mark.parametrize("case", CLI_CASES, ids=[c.description for c in CLI_CASES])
def test_a_bad_command_line(case: Cli, places: Path, capsys):
    # In this process, as the scenario cases: the same parser, checks and error line, without
    # paying Drake's import for each (CLI_SUBPROCESS's cases run the real command as well).
    start = time.perf_counter()
    try:
        code = main(case.argv(places))
    except SystemExit as e:  # argparse's errors
        code = e.code
    elapsed = time.perf_counter() - start
    captured = capsys.readouterr()
    line = assert_one_error_line(code, captured.err, captured.out, elapsed, places)
    expected = case.expected.format(tmp=places, file=places / "a_file", dir=places / "a_dir")
    assert expected in line, line


@pytest.mark.parametrize("description", CLI_SUBPROCESS)
def test_a_bad_command_line_through_the_real_command(description: str, places: Path):
    case = next(c for c in CLI_CASES if c.description == description)
    result, elapsed = run_cli(case.argv(places))
    line = assert_one_error_line(result.returncode, result.stderr, result.stdout, elapsed,
                                 places)
    expected = case.expected.format(tmp=places, file=places / "a_file", dir=places / "a_dir")
    assert expected in line, line


def yaml_prefix(case: Yaml, path: Path, line: int) -> str:
    """``drake-sa: error: FILE:LINE: KEY: `` (no key for a file that cannot be read as text)."""
    return f"drake-sa: error: {path}:{line}: " + (f"{case.key}: " if case.key else "")


@pytest.mark.parametrize("case", YAML_CASES, ids=[c.description for c in YAML_CASES])
def test_a_bad_scenario(case: Yaml, tmp_path: Path, capsys):
    path, line = case.write(tmp_path)
    # The guard: the loader refuses it, so main() below cannot start a trial in this process.
    with pytest.raises(ScenarioError):
        load_scenario(path)
    capsys.readouterr()
    start = time.perf_counter()
    code = main(["simulate", "--scenario", str(path), "--no-meshcat", "--out",
                 str(tmp_path / "out"), *case.args])
    elapsed = time.perf_counter() - start
    captured = capsys.readouterr()
    error = assert_one_error_line(code, captured.err, captured.out, elapsed, tmp_path)
    assert error.startswith(yaml_prefix(case, path, line) + case.expected), error


@pytest.mark.parametrize("description", YAML_SUBPROCESS)
def test_a_bad_scenario_through_the_real_command(description: str, tmp_path: Path):
    case = next(c for c in YAML_CASES if c.description == description)
    path, line = case.write(tmp_path)
    result, elapsed = run_cli(["simulate", "--scenario", str(path), "--no-meshcat",
                               "--duration", "0.5", "--out", str(tmp_path / "out")])
    error = assert_one_error_line(result.returncode, result.stderr, result.stdout, elapsed,
                                  tmp_path)
    assert error.startswith(yaml_prefix(case, path, line) + case.expected), error


@pytest.mark.parametrize("argv", [
    ("simulate", "--out", "runs/a\0b"), ("simulate", "--scenario", "a\0.yaml"),
    ("study", "--user-from", "b\0.yaml"), ("replay", "ep\0isode"),
], ids=["simulate --out", "simulate --scenario", "study --user-from", "replay EPISODE"])
def test_a_path_with_a_nul_is_one_error_line(argv, capsys):
    # No shell can pass a NUL, but a script calling main() can, and the OS calls then raised
    # ValueError ("embedded null byte") with a traceback. In process: argparse exits with 2.
    with pytest.raises(SystemExit) as info:
        main(list(argv))
    captured = capsys.readouterr()
    assert info.value.code == 2 and captured.out == ""
    lines = captured.err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("drake-sa: error: argument "), captured.err
    assert "a path cannot hold a NUL character" in lines[0]
