"""The bench runs and reports every figure (speed is measured there, never asserted here)."""

import json
import subprocess
import sys

from drake_sa.tools.bench import STAGES


def test_bench_prints_and_writes_every_figure(tmp_path):
    out = tmp_path / "bench.json"
    run = subprocess.run([sys.executable, "-m", "drake_sa.cli", "bench", "--sim-time", "0.5",
                          "--render-time", "0.2", "--repeats", "2", "--no-study",
                          "--json", str(out)], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    for line in ("(a) teleop", "(b) shared_gaze", "(c) shared_gaze", "(c') the same", "(b)/(a)",
                 "per target",
                 "render", "diff_ik", "plant"):
        assert line in run.stdout
    report = json.loads(out.read_text())
    rtf = report["realtime_factor"]
    assert set(rtf) == {"teleop", "shared_gaze_projected", "shared_gaze_rendered",
                        "shared_gaze_rendered_640x480"}
    for figure in [*rtf.values(), report["wall_ratio_shared_gaze_over_teleop"]]:
        assert len(figure["runs"]) == 2
        assert figure["min"] <= figure["median"] <= figure["max"] and figure["min"] > 0
    assert set(report["stage_ms_per_sim_s"]) == set(STAGES)
    assert all(ms >= 0 for ms in report["stage_ms_per_sim_s"].values())
    assert report["stage_ms_per_sim_s"]["render"] > 0 and report["stage_ms_per_sim_s"]["diff_ik"] > 0
    assert set(report["policy_tick_ms"]) == {"3", "30", "300", "3000"}
    assert "study" not in report


def test_bench_refuses_bad_options_before_running(tmp_path):
    for argv in (["--repeats", "0"], ["--sim-time", "-1"], ["--json", str(tmp_path)]):
        run = subprocess.run([sys.executable, "-m", "drake_sa.cli", "bench", *argv],
                             capture_output=True, text=True, timeout=60)
        assert run.returncode == 2 and run.stderr.startswith("drake-sa: error:"), run.stderr
