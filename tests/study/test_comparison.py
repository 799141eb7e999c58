"""drake-sa compare: what it runs on each layout, and the page it writes from the summaries."""

from __future__ import annotations

import json

import pytest

from drake_sa.cli import main
from drake_sa.common.paths import DIAGRAMS_DIR
from drake_sa.sim.scenario import load_scenario
from drake_sa.study import comparison
from drake_sa.study.calibrate import user_block
from drake_sa.study.comparison import comparison_page, layout_config, run_comparison
from drake_sa.study.plan import plan_trials


def test_every_layout_runs_harmonics_user_under_both_joysticks(tmp_path):
    harmonic_user = load_scenario(DIAGRAMS_DIR / "harmonic.yaml").user
    for layout in comparison.LAYOUTS:
        config = layout_config(layout, tmp_path / layout)
        assert config.conditions == ("teleop", "shared", "shared_gaze", "gaze_only", "blend")
        assert (config.sweep.field, config.sweep.values) == ("modal", (0.0, 1.0))
        assert (config.users, config.scenes, config.seed) == (10, 4, 1225)
        # 40 pairs × 5 conditions × 2 joysticks, every trial once.
        specs = plan_trials(config)
        assert len(specs) == 400 and len(set(specs)) == 400
        scenario = load_scenario(config.scenario)
        assert scenario.user == harmonic_user, layout
        if layout != "harmonic":
            # The layout's own table and objects, HARMONIC's user block as written.
            own = load_scenario(DIAGRAMS_DIR / f"{layout}.yaml")
            assert (scenario.layout, scenario.goals) == (own.layout, own.goals)
            assert user_block(config.scenario.read_text()) == user_block(
                (DIAGRAMS_DIR / "harmonic.yaml").read_text())
    with pytest.raises(ValueError, match="unknown layout 'kitchen'"):
        layout_config("kitchen", tmp_path)


def _interval(estimate, low, high, n=40):
    return {"estimate": estimate, "low": low, "high": high, "n": n}


def _figure(median, q25, q75, n=40):
    return {"n": n, "median": median, "q25": q25, "q75": q75, "mean": median}


def _summary(shift: float) -> dict:
    """A study's summary.json as the study writes it: two joystick groups, two conditions."""
    groups = []
    for modal in (0.0, 1.0):
        conditions = {name: {"success_rate": 0.975,
                             **{key: _figure(1.0 + shift, 0.5, 2.0)
                                for key, _, _ in comparison.METRICS}}
                      for name in ("shared", "shared_gaze")}
        paired = {"shared_gaze": {"success": _interval(0.0, -0.05, 0.05),
                                  "completion_time_s": _interval(-0.66 - modal, -1.46, 0.27),
                                  "input_integral": _interval(-0.47, -0.81, -0.10),
                                  "stabilization_fraction": _interval(-0.12, -0.21, -0.04),
                                  "log_p_true_mean": _interval(0.25 + shift, 0.15, 0.34, 38)}}
        groups.append({"sweep_value": modal, "conditions": conditions,
                       "paired_vs_shared": paired})
    return {"study": {"scenario": "x.yaml", "users": 10, "scenes": 4, "seed": 1225,
                      "conditions": ["shared", "shared_gaze"], "trials": 160, "errors": 0,
                      "diverged": 0}, "groups": groups}


ABOUT = {"date": "2026-12-25", "command": "drake-sa compare", "jobs": 2, "python": "3.11.7",
         "machine": "a CPU", "packages": {"drake": "1.51.1"},
         "wall_time_s": {"harmonic": 1800.0, "dense": 2400.0}}


def test_the_page_states_gaze_effect_per_layout_and_joystick_from_the_summaries():
    page = comparison_page({"harmonic": _summary(0.0), "dense": _summary(0.5)}, ABOUT)
    assert "Written on 2026-12-25 by `drake-sa compare`" in page
    assert "drake 1.51.1" in page and "harmonic 30.0 min, dense 40.0 min" in page
    assert "10 simulated users × 4 scenes at study seed 1225" in page
    # The summary row: completion, input, stabilisation, log p, then the pairs of log p.
    assert ("| harmonic | modal joystick | -1.66 [-1.46, +0.27] | -0.47 [-0.81, -0.10] | "
            "-0.12 [-0.21, -0.04] | +0.25 [+0.15, +0.34] | 38 |") in page
    assert "| dense | all-axes joystick | -0.66 [-1.46, +0.27] |" in page
    assert "+0.75 [+0.15, +0.34] | 38 |" in page
    # Each group's table: success and the medians with their quartiles.
    assert "### dense, modal joystick" in page
    assert "| `shared_gaze` | 0.97 | 1.50 [0.50, 2.00] |" in page
    assert page.index("## harmonic") < page.index("## dense")


def test_a_comparison_runs_each_layout_into_its_folder_and_resumes_only_started_ones(
        tmp_path, monkeypatch):
    ran = []

    def fake_run_study(config, out, jobs, progress=True, resume=False):
        ran.append((out.name, config.seed, jobs, resume))
        out.mkdir(parents=True, exist_ok=True)
        (out / "trials.jsonl").write_text("")
        (out / "summary.json").write_text("{}")
        return _summary(0.0)

    monkeypatch.setattr("drake_sa.study.run.run_study", fake_run_study)
    (tmp_path / "dense").mkdir()
    (tmp_path / "dense" / "trials.jsonl").write_text("")
    run_comparison(tmp_path, layouts=("harmonic", "dense"), seed=7, jobs=2, resume=True,
                   progress=False)
    assert ran == [("harmonic", 7, 2, False), ("dense", 7, 2, True)]
    assert "## dense" in (tmp_path / "comparison.md").read_text()
    saved = json.loads((tmp_path / "comparison.json").read_text())
    assert saved["layouts"] == {"harmonic": "harmonic/summary.json",
                                "dense": "dense/summary.json"}
    assert set(saved["about"]["wall_time_s"]) == {"harmonic", "dense"}


@pytest.mark.parametrize(("argv", "words"), [
    (["compare", "--layouts", "default,kitchen"], "give some of harmonic, default, dense"),
    (["compare", "--layouts", "dense,dense"], "each once"),
])
def test_the_command_names_bad_options(argv, words, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    assert exit_info.value.code == 2
    assert words in capsys.readouterr().err


def test_resume_needs_a_folder_that_holds_a_layouts_study(tmp_path, capsys):
    assert main(["compare", "--resume"]) == 2
    assert "--resume needs the --out folder" in capsys.readouterr().err
    assert main(["compare", "--resume", "--out", str(tmp_path)]) == 2
    assert "holds no layout's study" in capsys.readouterr().err
    # Layouts not reached yet have their merged scenario only: still nothing to resume.
    for layout in ("default", "dense"):
        (tmp_path / layout).mkdir()
        (tmp_path / layout / f"{layout}+user-of-harmonic.yaml").write_text("duration: 5.0\n")
    assert main(["compare", "--resume", "--out", str(tmp_path)]) == 2
    assert "holds no layout's study" in capsys.readouterr().err


def test_resume_goes_on_when_one_layout_has_begun(tmp_path, monkeypatch, capsys):
    # Interrupted in harmonic: default and dense hold only their merged scenarios.
    (tmp_path / "harmonic").mkdir()
    (tmp_path / "harmonic" / "trials.jsonl").write_text("")
    for layout in ("default", "dense"):
        (tmp_path / layout).mkdir()
        (tmp_path / layout / f"{layout}+user-of-harmonic.yaml").write_text("duration: 5.0\n")
    calls = []

    def fake(out, layouts, *args, **kwargs):
        calls.append((out, layouts, args[-2]))  # ..., resume, progress
        (out / "comparison.md").write_text("# the page\n")
        return {}

    monkeypatch.setattr("drake_sa.study.comparison.run_comparison", fake)
    assert main(["compare", "--resume", "--out", str(tmp_path), "--no-progress"]) == 0
    assert calls == [(tmp_path, ("harmonic", "default", "dense"), True)]
    assert "# the page" in capsys.readouterr().out
