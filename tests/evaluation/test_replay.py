"""Tests of the gaze episode format (drake_sa.trackers.episodes) and ``drake-sa replay``
(drake_sa.evaluation.replay, drake_sa.evaluation.fitting)."""

from __future__ import annotations

import argparse
import json
import logging
import math
from pathlib import Path

import numpy as np
import pytest

from drake_sa.cli.replay import add_parser as add_replay_parser
from drake_sa.errors import DrakeSaError
from drake_sa.evaluation.replay import DEFAULT_LEADS, DEFAULT_SIGMA
from drake_sa.trackers.episodes import (
    episode_from_surface,
    episode_from_world,
    make_episode,
    read_episode,
    read_events_csv,
    write_episode,
)
from drake_sa.trackers.pupil import DataFileError, GazePositions, MarkerDetections, SurfaceGaze
from tests.support.stepwise_replay import make_filter, score_episode, summarize

OBJECTS = {"cup": np.array([100.0, 100.0]), "can": np.array([300.0, 100.0]),
           "box": np.array([100.0, 300.0]), "jar": np.array([300.0, 300.0])}


def synthetic_episode(sigma: float, segments: int = 40, seconds: float = 2.0, rate: float = 30.0,
                      seed: int = 0, random_gaze: bool = False, episode_sigma: float | None = None):
    """Segments of steady gaze on a random goal, an event at the end of each.

    The gaze is drawn from p(z | goal) ∝ exp(−‖z − o_goal‖/σ) (a radius ~ Gamma(2, σ), a uniform
    angle), whose posterior under a uniform prior is exactly the model's exp(−d/σ) likelihood; with
    ``random_gaze`` it is uniform over the scene instead and says nothing about the goal.
    """
    rng = np.random.default_rng(seed)
    names = list(OBJECTS)
    times, gaze, events = [], [], []
    for s in range(segments):
        goal = names[rng.integers(len(names))]
        t = s * seconds + np.arange(round(seconds * rate)) / rate
        if random_gaze:
            z = rng.uniform(0.0, 400.0, (t.size, 2))
        else:
            r, a = rng.gamma(2.0, sigma, t.size), rng.uniform(0.0, 2 * math.pi, t.size)
            z = OBJECTS[goal] + np.column_stack([r * np.cos(a), r * np.sin(a)])
        times.append(t)
        gaze.append(z)
        events.append((float(t[-1]) + 0.5 / rate, goal))
    return make_episode(np.concatenate(times), np.concatenate(gaze), OBJECTS, events, units="px",
                        sigma=episode_sigma)


def run_cli(argv: list[str]) -> int:
    """Parses ``argv`` as ``drake-sa replay ...`` would and runs it."""
    parser = argparse.ArgumentParser(prog="drake-sa")
    add_replay_parser(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["replay"] + argv)
    return args.run(args)


# ---------------------------------------------------------------------------------------------
# The episode format
# ---------------------------------------------------------------------------------------------

def test_write_read_round_trip(tmp_path):
    episode = synthetic_episode(20.0, segments=3, episode_sigma=12.5)
    back = read_episode(write_episode(episode, tmp_path / "ep"))
    assert back.objects == episode.objects and back.units == "px" and back.sigma == 12.5
    np.testing.assert_allclose(back.gaze_xy, episode.gaze_xy)
    np.testing.assert_allclose(back.gaze_t, episode.gaze_t)
    np.testing.assert_array_equal(back.event_object, episode.event_object)
    np.testing.assert_allclose(back.positions_at([0.0, 5.0]), episode.positions_at([0.0, 5.0]))


def _write(folder: Path, name: str, text: str) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / name).write_text(text)


def _small_episode(folder: Path, events: str = "t,object\n2.0,cup\n",
                   objects: str = "t,object,x,y\n0,cup,0,0\n0,can,10,0\n1.5,box,0,10\n") -> Path:
    _write(folder, "gaze.csv", "t,x,y\n0.0,0.5,0.2\n1.0,0.0,0.1\n1.9,0.1,0.0\n")
    _write(folder, "objects.csv", objects)
    _write(folder, "events.csv", events)
    return folder


def test_positions_hold_and_default_candidates(tmp_path):
    ep = read_episode(_small_episode(tmp_path / "ep", events="t,object,candidates\n"
                                     "1.0,cup,\n2.0,cup,\n2.0,can,cup;can\n"))
    assert ep.units == "px" and ep.sigma is None  # no episode.json
    pos = ep.positions_at([0.5, 1.6])
    assert np.all(np.isnan(pos[0, 2])) and pos[1, 2].tolist() == [0.0, 10.0]
    assert ep.candidates(0).tolist() == [0, 1]  # the box appears at 1.5 s
    assert ep.candidates(1).tolist() == [0, 1, 2]
    assert ep.candidates(2).tolist() == [0, 1]


@pytest.mark.parametrize("name, text, message", [
    ("events.csv", "t,object\n2.0,cup\n3.0,mug\n",
     r"events\.csv:3: column 'object': unknown object 'mug'"),
    ("events.csv", "t,object,candidates\n2.0,cup,can;box\n",
     r"events\.csv:2: column 'candidates': the chosen object 'cup' is not a candidate"),
    ("gaze.csv", "t,x,y\n0.0,1,2\n0.5,1,\n0.4,1,2\n",
     r"gaze\.csv:4: column 't': times must increase \(0\.4 after 0\.5\)"),
    ("gaze.csv", "t,x,y\n0.0,1,2\n0.5,one,2\n", r"gaze\.csv:3: column 'x': expected a number"),
    ("gaze.csv", "t,x\n0.0,1\n", r"gaze\.csv:1: column 'y': missing column"),
    ("objects.csv", "t,object,x,y\n0,cup,0\n", r"objects\.csv:2: column 'y': truncated row"),
    ("episode.json", '{"units": "furlongs"}', r"episode\.json: column 'units': expected one of"),
    ("episode.json", '{"units": "px", "sigma": -1}', r"column 'sigma': expected a positive"),
    ("episode.json", '{"units": "px",\n "sigma": }', r"episode\.json:2: column 11: invalid JSON"),
])
def test_bad_episode_files(tmp_path, name, text, message):
    folder = _small_episode(tmp_path / "ep")
    _write(folder, name, text)
    with pytest.raises(DataFileError, match=message):
        read_episode(folder)
    # Through the command's run function: one DrakeSaError, which the CLI prints and exits 2 on.
    with pytest.raises(DrakeSaError, match=message):
        run_cli([str(folder)])


def test_missing_episode_folder(tmp_path):
    with pytest.raises(DrakeSaError, match="not an episode folder"):
        run_cli([str(tmp_path / "nope")])


# ---------------------------------------------------------------------------------------------
# Scoring with known answers
# ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("kind", ["hmm", "kalman", "none"])
def test_gaze_on_the_goal_is_accurate_at_lead_zero(kind):
    episode = synthetic_episode(5.0, segments=12)
    scores = score_episode(episode, 30.0, make_filter(kind), DEFAULT_LEADS)
    report = summarize([scores], DEFAULT_LEADS)
    assert report["events"] == 12
    assert report["accuracy"]["0"] == 1.0
    assert report["baselines"]["last_gaze_nearest"]["0"] == 1.0
    assert report["chance"]["0"] == 0.25
    assert report["mean_log_p_true"]["0"] > math.log(0.5)


def test_random_gaze_is_at_chance():
    n = 240
    episode = synthetic_episode(30.0, segments=n, seconds=0.4, random_gaze=True, seed=3)
    report = summarize([score_episode(episode, 30.0, make_filter("hmm"), [0.0, 1.0])], [0.0, 1.0])
    tolerance = 4.0 * math.sqrt(0.25 * 0.75 / n)  # 4 binomial standard deviations
    for lead in ("0", "1"):
        assert report["accuracy"][lead] == pytest.approx(0.25, abs=tolerance)
        assert report["baselines"]["last_gaze_nearest"][lead] == pytest.approx(0.25, abs=tolerance)


def test_cli_prints_table_and_writes_json(tmp_path, capsys):
    folder = write_episode(synthetic_episode(10.0, segments=10), tmp_path / "ep")
    out = tmp_path / "report.json"
    assert run_cli([str(folder), "--json", str(out), "--sigma", "30"]) == 0
    printed = capsys.readouterr().out
    assert "lead [s]" in printed and "acc / log p" in printed and "10 events" in printed
    report = json.loads(out.read_text())
    assert {"events", "leads_s", "accuracy", "mean_log_p_true", "chance", "baselines"} <= set(report)
    assert report["events"] == 10 and report["leads_s"] == list(DEFAULT_LEADS)
    for key in ("accuracy", "mean_log_p_true", "chance"):
        assert list(report[key]) == ["0", "0.25", "0.5", "1", "2"]
    assert list(report["baselines"]) == ["last_gaze_nearest", "most_dwelled"]
    assert report["accuracy"]["0"] == 1.0
    assert report["sigma"] == {"ep": 30.0}


def test_cli_sigma_defaults_and_degrees(tmp_path, capsys):
    folder = write_episode(synthetic_episode(10.0, segments=2), tmp_path / "ep")
    out = tmp_path / "r.json"
    assert run_cli([str(folder), "--json", str(out), "--filter", "kalman", "--leads", "0,1"]) == 0
    assert json.loads(out.read_text())["sigma"]["ep"] == pytest.approx(DEFAULT_SIGMA["px"])
    assert run_cli([str(folder), "--json", str(out), "--sigma-deg", "2",
                    "--intrinsics", "800", "800", "640", "360"]) == 0
    assert json.loads(out.read_text())["sigma"]["ep"] == pytest.approx(800 * math.tan(math.radians(2)))
    with pytest.raises(DrakeSaError, match="--sigma must be positive"):
        run_cli([str(folder), "--sigma", "-1"])


def test_cli_refuses_a_floor_that_would_flatten_the_belief(tmp_path):
    episode = synthetic_episode(10.0, segments=2)
    folder = write_episode(episode, tmp_path / "ep")
    most = len(episode.objects)
    # At 1/G every goal sits on the floor; above it the belief would be uniform, silently.
    assert run_cli([str(folder), "--model", "hmm", "--floor", f"{0.9 / most:g}"]) == 0
    with pytest.raises(DrakeSaError, match=rf"--floor 0.5: at most 1/{most} = "):
        run_cli([str(folder), "--model", "hmm", "--floor", "0.5"])


def test_fit_recovers_sigma(tmp_path, capsys):
    true_sigma = 60.0
    folder = write_episode(synthetic_episode(true_sigma, segments=300, seconds=0.1, seed=7,
                                             episode_sigma=20.0), tmp_path / "calib")
    out = tmp_path / "fit.json"
    assert run_cli([str(folder), "--fit", "--filter", "none", "--leads", "0",
                    "--json", str(out)]) == 0
    fitted = json.loads(out.read_text())["fit"]["sigma"]
    assert fitted == pytest.approx(true_sigma, rel=0.2)
    assert "fitted by maximum likelihood" in capsys.readouterr().out


def test_fit_with_a_filter_runs(tmp_path):
    episode = synthetic_episode(20.0, segments=6, seconds=0.5)
    folder = write_episode(episode, tmp_path / "ep")
    out = tmp_path / "fit.json"
    assert run_cli([str(folder), "--fit", "--filter", "hmm", "--leads", "0,0.5",
                    "--json", str(out)]) == 0
    report = json.loads(out.read_text())
    assert report["fit"]["sigma"] > 0 and report["fit"]["hazard_rate"] > 0


# ---------------------------------------------------------------------------------------------
# Converters from Pupil exports
# ---------------------------------------------------------------------------------------------

def test_episode_from_world_markers(tmp_path):
    """Gaze at the marker of the goal (normalised, bottom-left) → pixels → accuracy 1."""
    width, height = 200, 100
    world_t = np.arange(60) / 30.0
    centres = {7: np.array([50.0, 25.0]), 9: np.array([150.0, 75.0])}  # pixels, top-left origin
    frames, uids, corners = [], [], []
    for frame in range(60):
        for tag, c in centres.items():
            if tag == 9 and 20 <= frame < 25:
                continue  # the can's marker is lost for five frames
            frames.append(frame)
            uids.append(f"apriltag_v3:tag36h11:{tag}")
            corners.append(c + np.array([[-5, -5], [5, -5], [5, 5], [-5, 5]]))
    detections = MarkerDetections(Path("marker_detections.csv"), np.array(frames),
                                  np.array(uids, dtype=object), np.array(corners, dtype=float),
                                  np.arange(len(frames)) + 2)
    goal_px = np.where((world_t < 1.0)[:, None], centres[7], centres[9])
    norm = np.column_stack([goal_px[:, 0] / width, 1.0 - goal_px[:, 1] / height])
    gaze = GazePositions(Path("gaze_positions.csv"), world_t + 0.001, np.arange(60),
                         np.full(60, 0.95), norm, np.full((60, 3), np.nan), np.arange(60) + 2)
    episode = episode_from_world(gaze, detections, world_t, {7: "cup", "apriltag_v3:tag36h11:9": "can"},
                                 (width, height), [(0.99, "cup"), (1.99, "can")])
    np.testing.assert_allclose(episode.gaze_xy[0], centres[7])
    assert np.all(np.isnan(episode.positions_at([22 / 30.0 + 0.01])[0, 1]))
    back = read_episode(write_episode(episode, tmp_path / "world"))
    report = summarize([score_episode(back, 10.0, make_filter("hmm"), [0.0])], [0.0])
    assert report["accuracy"]["0"] == 1.0


def test_episode_from_surface_and_events_csv(tmp_path):
    n = 30
    t = np.arange(n) / 30.0
    norm = np.tile([0.2, 0.8], (n, 1))
    gaze = SurfaceGaze(Path("s.csv"), "table", t, np.arange(n), t, norm, norm * 50.0,
                       np.ones(n, dtype=bool), np.ones(n), np.arange(n) + 2)
    (tmp_path / "annotations.csv").write_text("index,timestamp,label,duration\n29,0.99,left,0\n")
    events = read_events_csv(tmp_path / "annotations.csv")
    assert events == [(0.99, "left")]
    objects = {"left": np.array([0.2, 0.8]), "right": np.array([0.8, 0.8])}
    episode = episode_from_surface(gaze, objects, events)
    assert episode.units == "normalized"
    report = summarize([score_episode(episode, 0.05, make_filter("kalman"), [0.0])], [0.0])
    assert report["accuracy"]["0"] == 1.0
    scaled = episode_from_surface(gaze, {k: v * 50 for k, v in objects.items()}, events,
                                  scaled=True, units="cm")
    assert scaled.units == "cm" and scaled.gaze_xy[0].tolist() == [10.0, 40.0]


# ---------------------------------------------------------------------------------------------
# The vectorised engine: models, baselines, cross-validation, intervals, calibration
# ---------------------------------------------------------------------------------------------

from drake_sa.evaluation.fitting import cross_validate, fit_baseline  # noqa: E402
from drake_sa.evaluation.replay import (  # noqa: E402
    model_params,
    predict,
    predict_baseline,
    prepare,
    query_scores,
    reliability,
)
from drake_sa.evaluation.statistics import bootstrap_means  # noqa: E402


def _with_a_grasp(seed: int = 0):
    """The synthetic episode, with the "can" unknown from t = 3.21 s (between two samples)."""
    ep = synthetic_episode(20.0, segments=6, seconds=1.0, seed=seed)
    can = ep.objects.index("can")
    rows = np.flatnonzero(ep.object_index == can)
    object_t = np.append(ep.object_t, 3.21)
    order = np.argsort(object_t, kind="stable")
    return dataclasses_replace(
        ep, object_t=object_t[order], object_index=np.append(ep.object_index, can)[order],
        object_xy=np.vstack([ep.object_xy, [np.nan, np.nan]])[order]) if rows.size else ep


def dataclasses_replace(ep, **changes):
    import dataclasses
    return dataclasses.replace(ep, **changes)


@pytest.mark.parametrize("kind", ["kalman", "hmm", "none"])
def test_the_vectorised_filters_equal_the_step_by_step_ones(kind):
    episodes = [_with_a_grasp(0), synthetic_episode(20.0, segments=4, seconds=0.7, seed=5)]
    prep = prepare(episodes, DEFAULT_LEADS, sigmas=[25.0, 25.0])
    credit, log_p = query_scores(prep, predict(prep, kind, {**model_params(kind, "px"),
                                                            "sigma": None}))
    reference = [score_episode(ep, 25.0, make_filter(kind), DEFAULT_LEADS) for ep in episodes]
    np.testing.assert_allclose(log_p, np.concatenate([r.log_p_true.ravel() for r in reference]),
                               atol=1e-9)
    np.testing.assert_array_equal(credit, np.concatenate([r.correct.ravel() for r in reference]))


def test_attention_is_right_on_steady_gaze_and_sums_to_one():
    prep = prepare([synthetic_episode(5.0, segments=12)], DEFAULT_LEADS)
    params = {**model_params("attention", "px"), "sigma": 30.0}
    p = predict(prep, "attention", params)
    np.testing.assert_allclose(p.sum(axis=1), 1.0)
    assert np.all(p[~prep.candidates] == 0.0)
    credit, log_p = query_scores(prep, p)
    assert credit[prep.q_lead == 0].mean() == 1.0
    assert np.all(log_p[prep.q_lead == 0] > math.log(0.5))


def test_the_nearest_baseline_sees_a_grasped_object_where_it_was_just_before():
    gaze_t = np.arange(10) / 10.0
    ep = make_episode(gaze_t, np.tile([[100.0, 100.0]], (10, 1)),
                      {"cup": np.array([[0.0, 100.0, 100.0], [1.0, np.nan, np.nan]]),
                       "can": np.array([300.0, 100.0])}, [(1.0, "cup")],
                      candidates=[("cup", "can")])
    prep = prepare([ep], [0.0])
    credit, log_p = query_scores(prep, predict_baseline(prep, "last_gaze_nearest", 1.0))
    assert credit.tolist() == [1.0]
    # softmax(−d/σ) with d = 0 and 200 px, σ = the px default (35.6 px)
    expected = -math.log(1 + math.exp(-200.0 / DEFAULT_SIGMA["px"]))
    np.testing.assert_allclose(log_p, [expected])


def test_most_dwelled_counts_seconds_near_each_candidate():
    # 10 samples 0.1 s apart on the cup, 5 on the can, all within the last 5 s
    gaze_t = np.arange(15) / 10.0
    xy = np.array([[100.0, 100.0]] * 10 + [[300.0, 100.0]] * 5)
    ep = make_episode(gaze_t, xy, {"cup": np.array([100.0, 100.0]),
                                   "can": np.array([300.0, 100.0])}, [(1.5, "cup")])
    prep = prepare([ep], [0.0])
    np.testing.assert_allclose(prep.dwell[0], [1.0, 0.5])
    p = predict_baseline(prep, "most_dwelled", 0.5)
    np.testing.assert_allclose(p[0], [1.5 / 2.5, 1.0 / 2.5])
    assert fit_baseline(prep, "most_dwelled") == pytest.approx(1e-3)   # the goal won: least prior


def test_bootstrap_over_groups_by_hand():
    mean, lo, hi = bootstrap_means(np.array([1.0, 1.0, 0.0, 0.0]), np.array(["a", "a", "b", "b"]))
    assert mean == 0.5 and lo == 0.0 and hi == 1.0        # resampling {a, b}: 0, 0.5 or 1
    mean, lo, hi = bootstrap_means(np.array([0.2, 0.4]), np.array(["a", "a"]))
    assert mean == pytest.approx(0.3) and math.isnan(lo) and math.isnan(hi)


def test_reliability_and_ece_by_hand():
    p = np.array([[0.95, 0.05], [0.95, 0.05], [0.15, 0.85]])
    ece, conf, acc, counts = reliability(p, np.array([1.0, 0.0, 1.0]))
    assert counts[9] == 2 and counts[8] == 1 and counts.sum() == 3  # top p .95, .95 | .85
    np.testing.assert_allclose([conf[9], acc[9], conf[8], acc[8]], [0.95, 0.5, 0.85, 1.0])
    assert ece == pytest.approx((2 * 0.45 + 1 * 0.15) / 3)


def _participant_episode(tmp_path, pid: str, seed: int):
    ep = synthetic_episode(20.0, segments=8, seconds=0.6, seed=seed)
    folder = write_episode(ep, tmp_path / f"{pid}_{seed}")
    meta = json.loads((folder / "episode.json").read_text())
    (folder / "episode.json").write_text(json.dumps({**meta, "participant": pid}))
    return folder


def test_cross_validation_leaves_each_participant_out(tmp_path):
    folders = [_participant_episode(tmp_path, pid, s) for pid, s in
               (("p1", 1), ("p1", 2), ("p2", 3))]
    prep = prepare([read_episode(f) for f in folders], [0.0, 0.5])
    predictions, folds = cross_validate(prep, "none", {"sigma": 30.0, "units": "px"},
                                        iterations=20)
    assert [f["participant"] for f in folds] == ["p1", "p2"]
    for p in predictions.values():
        np.testing.assert_allclose(p.sum(axis=1), 1.0)
    # each fold is fitted on the other participant only: p2's σ on p1's 16 events and back
    assert folds[0]["params"]["sigma"] != folds[1]["params"]["sigma"]


def test_cli_cv_per_event_and_plots(tmp_path, capsys):
    folders = [_participant_episode(tmp_path, pid, s) for pid, s in (("p1", 1), ("p2", 2))]
    out, events = tmp_path / "r.json", tmp_path / "events.csv"
    assert run_cli([str(f) for f in folders] + ["--model", "kalman", "--cv", "participants",
                   "--leads", "0,1", "--json", str(out), "--per-event", str(events),
                   "--plots", str(tmp_path / "plots"), "--bootstrap", "50"]) == 0
    report = json.loads(out.read_text())
    assert report["participants"] == 2 and len(report["cv"]["folds"]) == 2
    assert set(report["models"]) == {"kalman", "last_gaze_nearest", "most_dwelled"}
    rows = events.read_text().splitlines()
    assert rows[0] == "episode,event,lead,true,predicted,p_true" and len(rows) == 1 + 16 * 2
    assert (tmp_path / "plots" / "accuracy_vs_lead.png").stat().st_size > 1000
    assert (tmp_path / "plots" / "reliability.png").stat().st_size > 1000
    assert "leave-one-participant-out" in capsys.readouterr().out
    # The plots draw no series in a study condition's colour: the model in a spare one of the
    # cycle, each baseline and chance in colours of their own.
    import cv2

    from drake_sa.cli.replay import replay_colors
    from drake_sa.evaluation.plots import BASELINE_COLORS, COLORS, REFERENCE_COLOR
    from drake_sa.sim.conditions import CONDITIONS

    def has(image, color):
        return bool(np.any(np.all(image == np.array(color, np.uint8), axis=-1)))

    accuracy = cv2.imread(str(tmp_path / "plots" / "accuracy_vs_lead.png"))
    reliability = cv2.imread(str(tmp_path / "plots" / "reliability.png"))
    for image in (accuracy, reliability):
        assert not any(has(image, c) for c in COLORS[:len(CONDITIONS)])
    colors = replay_colors(["kalman", "last_gaze_nearest", "most_dwelled", "chance"])
    assert colors == {"kalman": COLORS[len(CONDITIONS)], "last_gaze_nearest": BASELINE_COLORS[0],
                      "most_dwelled": BASELINE_COLORS[1], "chance": REFERENCE_COLOR}
    assert all(has(accuracy, c) for c in colors.values())
    assert has(reliability, REFERENCE_COLOR)  # "perfect"


def test_saved_parameters_load_back_with_their_provenance(tmp_path):
    from drake_sa.cli.replay import _save_params
    from drake_sa.gaze.attention import AttentionParams, load_params

    fitted = {"sigma": 2.5, "elsewhere_ratio": 3.0, "tau_fast_s": 0.1, "tau_slow_s": 3.0,
              "kappa_slow": 0.05, "alpha_s": 1e-4, "units": "cm"}
    args = argparse.Namespace(fit=True, episodes=["a", "b"], save_params=tmp_path / "p.json")
    _save_params(args, "attention", fitted, {"events": 5, "participants": 2})
    params, record = load_params(tmp_path / "p.json")
    assert params == AttentionParams(2.5, 3.0, 0.1, 3.0, 0.05, 1e-4)
    assert record["units"] == "cm" and record["fitted_on"] == {"episodes": 2, "events": 5,
                                                               "participants": 2}
    with pytest.raises(DrakeSaError, match="--save-params needs --fit"):
        _save_params(argparse.Namespace(fit=False), "attention", fitted, {})


def test_cli_leaves_out_an_episode_without_events_and_refuses_only_those(tmp_path, caplog):
    scored = write_episode(synthetic_episode(10.0, segments=2), tmp_path / "scored")
    empty = write_episode(synthetic_episode(10.0, segments=2), tmp_path / "empty")
    events = empty / "events.csv"
    events.write_text(events.read_text().splitlines()[0] + "\n")     # the header alone
    out = tmp_path / "r.json"
    with caplog.at_level(logging.WARNING):
        assert run_cli([str(scored), str(empty), "--json", str(out)]) == 0
    assert f"{empty}: no events in events.csv; left out of the scores" in caplog.text
    report = json.loads(out.read_text())
    assert report["episodes"] == 1 and report["warnings"]["episodes_without_events"] == 1
    assert report["excluded_episodes"] == [empty.name]
    with pytest.raises(DrakeSaError, match="no episode has an event"):
        run_cli([str(empty)])


def test_an_episode_json_that_is_not_utf8_has_a_key_twice_or_a_bom(tmp_path):
    folder = write_episode(synthetic_episode(10.0, segments=2), tmp_path / "ep")
    meta = folder / "episode.json"
    meta.write_bytes(b'{"units": "px",\n "description": "\xff"}')
    with pytest.raises(DrakeSaError, match=r"episode\.json:2: not UTF-8 text \(byte 0xff"):
        run_cli([str(folder)])
    meta.write_text('{"units": "px", "units": "cm"}')
    with pytest.raises(DrakeSaError, match="the key 'units' is given twice"):
        run_cli([str(folder)])
    meta.write_text("[" * 100_000 + "]" * 100_000)
    with pytest.raises(DrakeSaError, match=r"episode\.json:1: nested more than 64 levels deep"):
        run_cli([str(folder)])
    # 1,000 levels (within json's own recursion limit) and brackets in a string: the bound
    # counts only the structure.
    meta.write_text('{"description": "' + "[" * 1000 + '",\n "x": ' + "[" * 1000 + "]" * 1000
                    + "}")
    with pytest.raises(DrakeSaError, match=r"episode\.json:2: nested more than 64 levels deep"):
        run_cli([str(folder)])
    meta.write_text('{"description": "[[[ \\" {{{ ' + "[" * 100 + '"}')
    assert run_cli([str(folder)]) == 0
    meta.write_bytes(b'\xef\xbb\xbf{"units": "px"}')                 # a BOM is fine
    assert run_cli([str(folder)]) == 0
