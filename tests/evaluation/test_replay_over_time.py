"""Replay's over-time scores (drake_sa.evaluation.replay, drake_sa.evaluation.fitting): the query
times, the scores of a fixed model worked out by hand, the lead queries unchanged beside them,
the fitting objective, and ``drake-sa replay``'s options."""

from __future__ import annotations

import argparse
import json
import math

import numpy as np
import pytest

from drake_sa.cli.replay import add_parser as add_replay_parser
from drake_sa.errors import DrakeSaError
from drake_sa.evaluation.fitting import fit_baseline, fit_model, objective_terms, objective_value
from drake_sa.evaluation.replay import (
    BASELINES,
    DEFAULT_LEADS,
    MODELS,
    OVER_TIME,
    model_params,
    over_time_times,
    predict,
    predict_baseline,
    prepare,
    query_scores,
    report_for,
)
from drake_sa.trackers.episodes import make_episode, write_episode

#: Two objects 10 px apart; with σ = 10/ln 3 the last frame on one of them gives it 3/4.
TWO = {"a": np.array([0.0, 0.0]), "b": np.array([10.0, 0.0])}
SIGMA_3_TO_1 = 10.0 / math.log(3.0)


def two_grasps(switch_t: float = 1.2):
    """Gaze every 0.05 s from 0.2 s, on a until ``switch_t`` and on b from then; a grasped at
    1.0 s, b at 1.35 s (both stay candidates: fixed objects)."""
    gaze_t = np.round(0.2 + 0.05 * np.arange(24), 10)                    # 0.2 … 1.35
    xy = np.where((gaze_t < switch_t)[:, None], TWO["a"], TWO["b"])
    return make_episode(gaze_t, xy, TWO, [(1.0, "a"), (1.35, "b")], units="px")


def run_cli(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="drake-sa")
    add_replay_parser(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["replay"] + argv)
    return args.run(args)


# ---------------------------------------------------------------------------------------------
# The query times
# ---------------------------------------------------------------------------------------------

def test_query_times_by_hand():
    prep = prepare([two_grasps()], [0.0, 0.5], over_time_step=0.1)
    over = prep.q_lead == OVER_TIME
    # the lead queries come first, as without over-time queries: 2 events × 2 leads
    assert prep.q_lead[:4].tolist() == [0, 1, 0, 1] and np.all(over[4:])
    assert prep.q_event[over].tolist() == [0] * 9 + [1] * 4
    # first grasp: 0.2, 0.3, …, 1.0 from the first gaze sample; second: 1.05 … 1.35 from 1.0
    expected_t = np.concatenate([np.linspace(0.2, 1.0, 9), [1.05, 1.15, 1.25, 1.35]])
    start = np.array([0.2] * 9 + [1.0] * 4)
    # 1e-12: grasp − k·0.1 in floating point, a few ulps from the decimal times
    np.testing.assert_allclose(prep.q_elapsed[over], expected_t - start, atol=1e-12)
    np.testing.assert_allclose(prep.q_phase[over], (expected_t - start) / np.repeat([0.8, 0.35],
                                                                                    [9, 4]),
                               atol=1e-12)
    # 1.0 − 8 × 0.1 rounds below 0.2; the query is held at the start, so it sees sample 0
    assert prep.q_sample[over][0] == 0
    assert np.all(np.isnan(prep.q_phase[~over])) and np.all(np.isnan(prep.q_elapsed[~over]))


def test_query_times_at_the_edges():
    # a grasp before the first gaze sample has none; the next interval starts at that grasp;
    # a second grasp at the same instant has one query, at phase 1
    event, t, start = over_time_times(np.array([0.1, 0.3, 0.3]), 0.2, 0.1)
    assert event.tolist() == [1, 1, 1, 2]
    np.testing.assert_allclose(t, [0.1, 0.2, 0.3, 0.3], atol=1e-12)   # 1e-12: as above
    np.testing.assert_allclose(start, [0.1, 0.1, 0.1, 0.3], atol=0)
    prep = prepare([two_grasps()], [0.0], over_time_step=0.0)
    assert not np.any(prep.q_lead == OVER_TIME) and prep.num_queries == 2
    with pytest.raises(ValueError, match="over_time_step must be >= 0"):
        prepare([two_grasps()], [0.0], over_time_step=-0.1)


# ---------------------------------------------------------------------------------------------
# The scores by hand
# ---------------------------------------------------------------------------------------------

def test_over_time_scores_of_the_last_frame_by_hand():
    """The last frame gives 3/4 to the object looked at. Event 0 (a, 9 queries) is right all the
    way; event 1 (b, at 1.05 1.15 | 1.25 1.35) is wrong until the gaze moves to b at 1.2 s."""
    prep = prepare([two_grasps()], [0.0], over_time_step=0.1, sigmas=[SIGMA_3_TO_1])
    p = predict(prep, "none", {"sigma": None})
    report = report_for(prep, {"none": p}, draws=50)
    ot = report["models"]["none"]["over_time"]
    hi, lo = math.log(0.75), math.log(0.25)
    # per event, then over events: not the mean over the 13 queries (9 of them event 0's)
    event_1 = (2 * lo + 2 * hi) / 4
    assert ot["log_p_true"] == pytest.approx((hi + event_1) / 2, abs=1e-12)
    # Brier: right at 3/4, 2·(1/4)² = 0.125; wrong at 3/4, 2·(3/4)² = 1.125
    assert ot["brier"] == pytest.approx((0.125 + (2 * 1.125 + 2 * 0.125) / 4) / 2, abs=1e-12)
    assert ot["accuracy"] == pytest.approx((1.0 + 0.5) / 2, abs=1e-12)
    # ECE over the queries: all at top 3/4, 11 of 13 right
    assert ot["ece"] == pytest.approx(abs(11 / 13 - 0.75), abs=1e-12)
    # quarters: event 1 has one query in each (phases 1/7, 3/7, 5/7, 1), wrong in the first two
    quarters = [q["log_p_true"] for q in ot["by_quarter"]]
    np.testing.assert_allclose(quarters, [(hi + lo) / 2, (hi + lo) / 2, hi, hi], atol=1e-12)
    assert [q["accuracy"] for q in ot["by_quarter"]] == pytest.approx([0.5, 0.5, 1.0, 1.0])
    # the first 0.2 s: 0.2, 0.3, 0.4 of event 0 and 1.05, 1.15 of event 1, all at 3/4
    assert ot["early_peak_mean"] == pytest.approx(0.75, abs=1e-12)
    assert ot["early_peak_p90"] == pytest.approx(0.75, abs=1e-12)
    top = report["over_time"]
    assert top["queries"] == 13 and top["events"] == 2 and top["step_s"] == 0.1
    assert top["chance"] == pytest.approx({"accuracy": 0.5, "log_p_true": math.log(0.5),
                                           "brier": 0.5})
    # 1e-12 throughout: sums of a dozen terms of order 1


def test_early_peak_sees_only_the_first_fifth_of_a_second():
    """Gaze halfway between a and b (1/2 each) except on a over 0.35–1.0 s and on b from 1.2 s.
    Event 0's first 0.2 s (0.2, 0.3, 0.4, the last at the window's edge) peak at 3/4; event 1's
    (1.05, 1.15) at 1/2, its 3/4 at 1.25 s coming 0.25 s in, after the window."""
    gaze_t = np.round(0.2 + 0.05 * np.arange(24), 10)
    xy = np.tile([5.0, 0.0], (gaze_t.size, 1))
    xy[(gaze_t >= 0.35) & (gaze_t < 1.0)] = TWO["a"]
    xy[gaze_t >= 1.2] = TWO["b"]
    ep = make_episode(gaze_t, xy, TWO, [(1.0, "a"), (1.35, "b")], units="px")
    prep = prepare([ep], [0.0], over_time_step=0.1, sigmas=[SIGMA_3_TO_1])
    p = predict(prep, "none", {"sigma": None})
    ot = report_for(prep, {"none": p}, draws=50)["models"]["none"]["over_time"]
    assert ot["early_peak_mean"] == pytest.approx((0.75 + 0.5) / 2, abs=1e-12)
    assert ot["early_peak_p90"] == pytest.approx(0.5 + 0.9 * 0.25, abs=1e-12)  # numpy's linear
    # a 2-way tie that includes the goal earns 1/2: event 0's 0.2 and 0.3 s, event 1's first two
    assert ot["by_quarter"][0]["accuracy"] == pytest.approx((0.5 + 0.5) / 2)


def test_most_dwelled_over_time_by_hand():
    """most_dwelled with a prior of 0.1 s: at 1.35 s the window holds 20 samples on a and 4 on b
    (0.05 s each, the first too: one median interval), so p = (1.0 + 0.1, 0.2 + 0.1)/1.4."""
    prep = prepare([two_grasps()], [0.0], over_time_step=0.1)
    over = np.flatnonzero(prep.q_lead == OVER_TIME)
    dwell = prep.dwell[over]
    # at 0.2 s one sample on a; at 1.0 s 17; at 1.35 s 20 on a (to 1.15) and 4 on b (1.2–1.35)
    np.testing.assert_allclose(dwell[[0, 8, 12]], [[0.05, 0.0], [0.85, 0.0], [1.0, 0.2]],
                               atol=1e-12)   # 1e-12: sums of twenty 0.05 s
    p = predict_baseline(prep, "most_dwelled", 0.1)
    np.testing.assert_allclose(p[over[12]], [1.1 / 1.4, 0.3 / 1.4], atol=1e-12)


# ---------------------------------------------------------------------------------------------
# The lead queries beside the over-time ones
# ---------------------------------------------------------------------------------------------

def _episodes():
    from tests.evaluation.test_replay import _with_a_grasp, synthetic_episode
    return [_with_a_grasp(0), synthetic_episode(20.0, segments=4, seconds=0.7, seed=5)]


@pytest.mark.parametrize("model", MODELS)
def test_lead_results_do_not_change_with_over_time_queries(model):
    episodes = _episodes()
    alone = prepare(episodes, DEFAULT_LEADS, sigmas=[25.0, 25.0])
    both = prepare(episodes, DEFAULT_LEADS, sigmas=[25.0, 25.0], over_time_step=0.1)
    lead = both.q_lead >= 0
    assert lead.sum() == alone.num_queries and np.all(lead[:alone.num_queries])
    params = {**model_params(model, "px"), "sigma": None}
    # Exactly equal, not within a tolerance: the lead queries' arithmetic is the same code on the
    # same numbers in the same process; any difference means the over-time queries leaked in.
    np.testing.assert_array_equal(predict(both, model, params)[lead], predict(alone, model, params))
    for name in BASELINES:
        np.testing.assert_array_equal(predict_baseline(both, name, 1.0)[lead],
                                      predict_baseline(alone, name, 1.0))
    # the over-time query at each grasp (k = 0) is the lead-0 query, by another route
    over = np.flatnonzero(both.q_lead == OVER_TIME)
    at_grasp = over[np.r_[np.diff(both.q_event[over]) != 0, True]
                    | np.r_[np.diff(both.q_episode[over]) != 0, True]]
    lead0 = np.flatnonzero(both.q_lead == 0)
    assert at_grasp.size == lead0.size
    p = predict(both, model, params)
    np.testing.assert_array_equal(p[at_grasp], p[lead0])     # the same sample, age and state
    # the dwell by prefix sums against the lead's sum per window: rounding of ~100 terms ≤ 0.1 s
    np.testing.assert_allclose(both.dwell[at_grasp], both.dwell[lead0], atol=1e-12)
    np.testing.assert_array_equal(both.near_dist[at_grasp], both.near_dist[lead0])


# ---------------------------------------------------------------------------------------------
# The objective
# ---------------------------------------------------------------------------------------------

def test_the_over_time_objective_weights_each_event_once():
    prep = prepare([two_grasps()], [0.0], over_time_step=0.1, sigmas=[SIGMA_3_TO_1])
    scored, weight = objective_terms(prep, "over_time")
    assert scored.num_queries == 13 and weight.sum() == pytest.approx(2.0)
    _, log_p = query_scores(scored, predict(scored, "none", {"sigma": None}))
    hi, lo = math.log(0.75), math.log(0.25)
    assert objective_value(log_p, weight) == pytest.approx(hi + (2 * lo + 2 * hi) / 4, abs=1e-12)
    scored, weight = objective_terms(prep, "leads")
    assert weight is None and scored.num_queries == 2 and np.all(scored.q_lead == 0)
    with pytest.raises(ValueError, match="unknown objective"):
        objective_terms(prep, "grasps")
    with pytest.raises(ValueError, match="needs over-time queries"):
        objective_terms(prepare([two_grasps()], [0.0]), "over_time")


def test_each_objective_fits_its_own_figure():
    """Steady gaze near each goal (200 px apart, σ 60 px): at lead 0 the last sample is on the
    goal, and the leads fit sharpens σ; over time, the first queries of each interval still see
    the previous goal, and the over-time fit widens σ to hedge. Each fit is the better on its
    own figure; the leads fit is the one without over-time queries, query for query."""
    from tests.evaluation.test_replay import synthetic_episode
    episodes = [synthetic_episode(60.0, segments=30, seconds=1.0, seed=s) for s in (1, 2)]
    prep = prepare(episodes, [0.0], over_time_step=0.1)
    start = {"sigma": 30.0, "units": "px"}
    leads, _ = fit_model(prep, "none", start, iterations=60)
    over, _ = fit_model(prep, "none", start, iterations=60, objective="over_time")
    alone, _ = fit_model(prepare(episodes, [0.0]), "none", start, iterations=60)
    assert leads["sigma"] == pytest.approx(alone["sigma"], rel=1e-12)
    assert over["sigma"] > 1.2 * leads["sigma"]          # measured: 68 px against 48

    def figure(params: dict, objective: str) -> float:
        scored, weight = objective_terms(prep, objective)
        return objective_value(query_scores(scored, predict(scored, "none", params))[1], weight)

    assert figure(over, "over_time") > figure(leads, "over_time")
    assert figure(leads, "leads") > figure(over, "leads")
    for name in BASELINES:
        assert fit_baseline(prep, name) == fit_baseline(prepare(episodes, [0.0]), name)


# ---------------------------------------------------------------------------------------------
# The command
# ---------------------------------------------------------------------------------------------

def test_cli_over_time_table_json_and_plots(tmp_path, capsys):
    folder = write_episode(two_grasps(), tmp_path / "ep")
    out, off = tmp_path / "r.json", tmp_path / "off.json"
    assert run_cli([str(folder), "--model", "none", "--sigma", str(SIGMA_3_TO_1), "--json",
                    str(out), "--plots", str(tmp_path / "plots"), "--bootstrap", "20"]) == 0
    printed = capsys.readouterr().out
    assert "over time: every 0.1 s" in printed and "13 queries, 2 events" in printed
    report = json.loads(out.read_text())
    assert report["over_time"]["queries"] == 13
    assert report["models"]["none"]["over_time"]["accuracy"] == pytest.approx(0.75)
    assert set(report["models"]["most_dwelled"]["over_time"]) >= {"log_p_true", "brier", "ece",
                                                                  "by_quarter", "early_peak_p90"}
    assert (tmp_path / "plots" / "reliability_over_time.png").stat().st_size > 1000
    assert run_cli([str(folder), "--model", "none", "--sigma", str(SIGMA_3_TO_1), "--json",
                    str(off), "--over-time-step", "0", "--bootstrap", "20"]) == 0
    without = json.loads(off.read_text())
    assert "over_time" not in without and "over_time" not in without["models"]["none"]
    for key in ("accuracy", "mean_log_p_true", "ece"):
        assert without["models"]["none"][key] == report["models"]["none"][key]


def test_cli_objective(tmp_path, capsys):
    folder = write_episode(two_grasps(), tmp_path / "ep")
    out = tmp_path / "fit.json"
    assert run_cli([str(folder), "--model", "none", "--fit", "--objective", "over_time",
                    "--iterations", "20", "--json", str(out)]) == 0
    fit = json.loads(out.read_text())["fit"]
    assert fit["objective"] == "over_time"
    assert fit["sum_over_events_time_averaged_log_p_true"] < 0 and fit["sigma"] > 0
    assert "fitted by maximum likelihood (over_time)" in capsys.readouterr().out
    with pytest.raises(DrakeSaError, match="--objective is what --fit or --cv maximises"):
        run_cli([str(folder), "--objective", "over_time"])
    with pytest.raises(DrakeSaError, match="needs over-time queries"):
        run_cli([str(folder), "--fit", "--objective", "over_time", "--over-time-step", "0"])
    with pytest.raises(DrakeSaError, match="--over-time-step must be >= 0"):
        run_cli([str(folder), "--over-time-step", "-1"])
