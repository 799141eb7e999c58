"""``drake-sa study --user-from YAML``: one scenario's simulated user on another's layout
(drake_sa.study.calibrate's scenario_with_user_of, the mechanism of drake-sa calibrate's)."""

from __future__ import annotations

import csv
import json
import math

import pytest

from drake_sa.cli import main
from drake_sa.common.paths import DIAGRAMS_DIR
from drake_sa.sim.scenario import load_scenario

HARMONIC = DIAGRAMS_DIR / "harmonic.yaml"
DEFAULT = DIAGRAMS_DIR / "default.yaml"


def test_a_tiny_study_runs_the_other_files_user_on_the_layout(tmp_path, capsys):
    out = tmp_path / "study"
    code = main(["study", "--scenario", str(DEFAULT), "--user-from", str(HARMONIC),
                 "--users", "1", "--scenes", "1", "--conditions", "teleop", "--duration", "0.5",
                 "--jobs", "1", "--no-progress", "--out", str(out)])
    assert code == 0, capsys.readouterr()
    # The run folder holds the scenario it ran: default's layout with harmonic's user.
    merged = out / "default+user-of-harmonic.yaml"
    scenario = load_scenario(merged)
    calibrated = load_scenario(HARMONIC).user
    assert scenario.user == calibrated
    assert scenario.goals == load_scenario(DEFAULT).goals
    summary = json.loads((out / "summary.json").read_text())
    assert summary["study"]["scenario"] == merged.name
    # The trial ran that user: trials.csv's user parameters are the calibrated block's (the
    # modal joystick, no Boltzmann draw, the heading error), not default.yaml's user.
    with open(out / "trials.csv", newline="") as f:
        (row,) = list(csv.DictReader(f))
    assert row["user_modal"] == "True" and calibrated.modal
    assert math.isinf(float(row["user_rationality"])) and math.isinf(calibrated.rationality)
    assert float(row["user_heading_sigma"]) == pytest.approx(calibrated.heading_sigma)
    assert float(row["user_heading_tau"]) == pytest.approx(calibrated.heading_tau)
    assert load_scenario(DEFAULT).user.heading_sigma != calibrated.heading_sigma > 0


@pytest.mark.parametrize("make, message", [
    (lambda tmp: tmp / "nope.yaml", "no such file"),
    (lambda tmp: (tmp / "plain.yaml", (tmp / "plain.yaml").write_text("seed: 0\n"))[0],
     "has no top-level user: block"),
])
def test_a_bad_user_from_is_refused_naming_the_flag_before_any_work(tmp_path, capsys, make,
                                                                    message):
    path = make(tmp_path)
    out = tmp_path / "study"
    assert main(["study", "--user-from", str(path), "--out", str(out)]) == 2
    assert capsys.readouterr().err.strip() == f"drake-sa: error: --user-from {path}: {message}"
    assert not out.exists()
