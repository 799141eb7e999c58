"""``drake-sa replay --by configuration``: one report per eye-tracker configuration, every one
scored with the parameters (and baseline calibration) of the first, head-mounted one."""

from __future__ import annotations

import json

import pytest

from drake_sa.errors import ReplayError
from drake_sa.trackers.episodes import write_episode
from tests.evaluation.test_replay import run_cli, synthetic_episode


def _episode(tmp_path, name: str, configuration: str, sigma: float, seed: int):
    folder = write_episode(synthetic_episode(sigma, segments=8, seconds=0.6, seed=seed),
                           tmp_path / name)
    meta = json.loads((folder / "episode.json").read_text())
    (folder / "episode.json").write_text(json.dumps(
        {**meta, "participant": name, "configuration": configuration}))
    return str(folder)


@pytest.fixture
def folders(tmp_path):
    # the remote one's gaze is three times as spread as the head-mounted ones'
    return {"head_mounted": [_episode(tmp_path, "h1", "head_mounted", 20.0, 1),
                             _episode(tmp_path, "h2", "head_mounted", 20.0, 2)],
            "remote": [_episode(tmp_path, "r1", "remote", 60.0, 3)]}


def _report(tmp_path, argv, name):
    assert run_cli(argv + ["--json", str(tmp_path / name), "--bootstrap", "50"]) == 0
    return json.loads((tmp_path / name).read_text())


def test_each_configuration_is_scored_with_the_head_mounted_calibration(tmp_path, folders,
                                                                        capsys):
    model = ["--model", "kalman", "--sigma", "30"]
    # remote listed first: the head-mounted one is still the reference
    by = _report(tmp_path, folders["remote"] + folders["head_mounted"] + model
                 + ["--by", "configuration"], "by.json")
    out = capsys.readouterr().out
    assert list(by["configurations"]) == ["head_mounted", "remote"]
    assert by["reference"] == "head_mounted"
    assert "configuration remote: 8 events, 1 participant(s), 1 episodes" in out
    assert "a transfer test of head_mounted's parameters" in out
    alone = {c: _report(tmp_path, f + model, f"{c}.json") for c, f in folders.items()}
    # the model's figures are those of each configuration scored alone (nothing refitted) ...
    for c in folders:
        assert by["configurations"][c]["models"]["kalman"]["accuracy"] == (
            alone[c]["models"]["kalman"]["accuracy"])
        assert by["configurations"][c]["events"] == alone[c]["events"]
    # ... and the baselines keep the head-mounted calibration for the remote episodes
    assert by["baseline_params"] == alone["head_mounted"]["baseline_params"]
    assert by["configurations"]["head_mounted"]["models"]["last_gaze_nearest"] == (
        alone["head_mounted"]["models"]["last_gaze_nearest"])


def test_fit_is_on_the_head_mounted_episodes_only(tmp_path, folders, capsys):
    model = ["--model", "none", "--fit", "--iterations", "20", "--over-time-step", "0"]
    by = _report(tmp_path, folders["head_mounted"] + folders["remote"] + model
                 + ["--by", "configuration"], "by.json")
    alone = _report(tmp_path, folders["head_mounted"] + model, "hm.json")
    assert by["fit"]["fitted_on"] == "head_mounted"
    assert by["params"]["sigma"] == pytest.approx(alone["params"]["sigma"])
    assert "fitted by maximum likelihood (leads) on the head_mounted episodes" in (
        capsys.readouterr().out)


def test_mixed_configurations_without_by_are_pooled_with_a_note(folders, capsys):
    assert run_cli(folders["head_mounted"] + folders["remote"] + ["--model", "none", "--sigma",
                                                                   "30", "--bootstrap", "20"]) == 0
    assert ("note: these episodes come from 2 eye-tracker configurations (head_mounted, "
            "remote), scored together here; --by configuration scores each separately") in (
        capsys.readouterr().out)


@pytest.mark.parametrize("flags, message", [
    (["--cv", "participants"], "--cv fits per fold"),
    (["--plots", "PLOTS"], "--plots draws one report"),
])
def test_by_configuration_refuses_what_it_cannot_do(tmp_path, folders, flags, message):
    flags = [str(tmp_path / f) if f == "PLOTS" else f for f in flags]
    with pytest.raises(ReplayError, match=message):
        run_cli(folders["head_mounted"] + folders["remote"] + ["--by", "configuration"] + flags)
