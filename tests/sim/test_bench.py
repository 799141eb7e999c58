"""The bench runs and reports every figure (speed is measured there, never asserted here)."""

import json
import subprocess
import sys


def test_bench_prints_and_writes_every_figure(tmp_path):
    out = tmp_path / "bench.json"
    run = subprocess.run([sys.executable, "-m", "drake_sa.cli", "bench", "--sim-time", "1.0",
                          "--json", str(out)], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    for line in ("(a) teleop", "(b) shared_gaze", "(c) shared_gaze", "(b)/(a)", "per target"):
        assert line in run.stdout
    report = json.loads(out.read_text())
    assert set(report["realtime_factor"]) == {"teleop", "shared_gaze_projected",
                                              "shared_gaze_rendered"}
    assert set(report["policy_tick_ms"]) == {"3", "30", "300", "3000"}
    assert all(v > 0 for v in report["policy_tick_ms"].values())
    assert report["wall_ratio_shared_gaze_over_teleop"] > 0
