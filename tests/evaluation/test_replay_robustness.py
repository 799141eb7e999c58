"""Bad recorded episodes and bad output paths in ``drake-sa replay``: an error naming the file,
line and column (or the flag), or a warning counted in the report; and the long-episode engine
(fast reading, blocked filters) against the short-episode one."""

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
from drake_sa.evaluation import replay
from drake_sa.evaluation.replay import DEFAULT_LEADS, model_params, predict, prepare, query_scores
from drake_sa.trackers.episodes import make_episode, read_episode, write_episode
from drake_sa.trackers.pupil import DataFileError
from tests.support.stepwise_replay import make_filter, score_episode

GAZE = "t,x,y\n0.0,0.5,0.2\n1.0,0.0,0.1\n1.9,0.1,0.0\n"
OBJECTS = "t,object,x,y\n0,cup,0,0\n0,can,10,0\n1.5,box,0,10\n"
EVENTS = "t,object\n2.0,cup\n"


def run_cli(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="drake-sa")
    add_replay_parser(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["replay"] + argv)
    return args.run(args)


def episode(folder: Path, gaze: str = GAZE, objects: str = OBJECTS, events: str = EVENTS,
            meta: dict | None = None, encoding: str = "utf-8") -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    for name, text in (("gaze.csv", gaze), ("objects.csv", objects), ("events.csv", events)):
        (folder / name).write_text(text, encoding=encoding)
    if meta is not None:
        (folder / "episode.json").write_text(json.dumps(meta))
    return folder


# ---------------------------------------------------------------------------------------------
# Errors naming the file, the line and the column
# ---------------------------------------------------------------------------------------------

BAD = [
    # (file changed, its text, episode.json, line, column, message)
    ("gaze.csv", "t,x,y\n0.0,0.5,0.2\n1.0,inf,0.1\n", None, 3, "x",
     "expected a finite number, got inf"),
    ("gaze.csv", "t,x,y,confidence\n0.0,0.5,0.2,7.5\n", None, 2, "confidence",
     "confidence must be in [0, 1], got 7.5"),
    ("gaze.csv", "t,x,y,confidence\n0.0,0.5,0.2,1\n1.0,0.5,0.2,-1\n", None, 3, "confidence",
     "confidence must be in [0, 1], got -1"),
    ("gaze.csv", "t,x,y\n0,0.5,0.2\n0,0.4,0.2\n0,0.3,0.2\n", None, 3, "t",
     "times must increase (0.0 after 0.0)"),
    ("gaze.csv", "t,x,y\n0,0.5,0.2\nnan,0.4,0.2\n", None, 3, "t",
     "expected a number, got an empty cell or nan"),
    ("objects.csv", "t,object,x,y\n0,cup,0,0\n0,can,inf,0\n", None, 3, "x",
     "expected a finite number, got inf"),
    ("objects.csv", "t,object,x,y\n0,cup,0,0\n1.5,can,1,0\n1.0,box,0,1\n", None, 4, "t",
     "times must not decrease (1.0 after 1.5)"),
    ("objects.csv", "t,object,x,y,x0,y0,x1,y1,x2,y2,x3,y3\n0,cup,0,0,-1,-1,1,-1,1,inf,-1,1\n",
     None, 2, "y2", "expected a finite number, got inf"),
    ("events.csv", "t,object,candidates\n2.0,cup,cup;can;cup\n", None, 2, "candidates",
     "'cup' listed more than once"),
    ("events.csv", "t,object\n2.0,cup\n1.0,can\n", None, 3, "t",
     "times must not decrease (1.0 after 2.0)"),
    # One coordinate alone is a broken row, not a blink.
    ("gaze.csv", "t,x,y\n0.0,0.5,0.2\n1.0,,0.1\n", None, 3, "x",
     "x and y must both be given or both be empty"),
    ("gaze.csv", "t,x,y\n0.0,0.5,0.2\n1.0,0.4,nan\n", None, 3, "y",
     "x and y must both be given or both be empty"),
    # A misspelt or recased documented column: its data would be dropped silently (every sample
    # then at confidence 1, every candidate list the default).
    ("gaze.csv", "t,x,y,confidense\n0.0,0.5,0.2,0.1\n", None, 1, "confidense",
     "unknown column; did you mean 'confidence'? (the columns are t, x, y, confidence)"),
    ("gaze.csv", "t,x,y,Confidence\n0.0,0.5,0.2,0.1\n", None, 1, "Confidence",
     "unknown column; did you mean 'confidence'?"),
    ("events.csv", "t,object,candidate\n2.0,cup,cup;can\n", None, 1, "candidate",
     "unknown column; did you mean 'candidates'?"),
    ("objects.csv", "t,object,x,y,X0\n0,cup,0,0,1\n", None, 1, "X0",
     "unknown column; did you mean 'x0'?"),
    # pixels declared normalized: the objects (every row) ...
    ("objects.csv", "t,object,x,y\n0,cup,0.2,0.3\n0,can,640,360\n", {"units": "normalized"}, 3,
     "x", "640 is outside [-1, 2], but the units are 'normalized' (episode.json): are these "
     "pixels or a length?"),
    # cm declared m: a table's objects 50 m apart
    ("objects.csv", "t,object,x,y\n0,cup,0.2,0.3\n0,can,55,30\n", {"units": "m"}, 3, "x",
     "55 is outside [-20, 20], but the units are 'm' (episode.json): are these cm or pixels?"),
    ("gaze.csv", "t,x,y\n0,0.5,0.5\n1,64,36\n1.9,70,30\n", {"units": "m"}, 3, "x",
     "2 of 3 gaze positions lie outside [-20, 20], the first here (64), but the units are 'm' "
     "(episode.json): are these cm or pixels?"),
    # ... and the gaze (most of it: gaze may leave a surface now and then)
    ("gaze.csv", "t,x,y\n0,0.5,0.5\n1,640,360\n1.9,700,300\n", {"units": "normalized"}, 3, "x",
     "2 of 3 gaze positions lie outside [-1, 2], the first here (640), but the units are "
     "'normalized' (episode.json): are these pixels or a length?"),
]


@pytest.mark.parametrize("name, text, meta, line, column, message", BAD)
def test_bad_data_names_file_line_and_column(tmp_path, name, text, meta, line, column, message):
    folder = episode(tmp_path / "ep", meta=meta)
    (folder / name).write_text(text)
    if meta and meta.get("units") in ("normalized", "m") and name != "objects.csv":
        (folder / "objects.csv").write_text("t,object,x,y\n0,cup,0.5,0.5\n0,can,0.1,0.9\n")
    with pytest.raises(DataFileError) as info:
        read_episode(folder)
    assert str(info.value).startswith(f"{folder / name}:{line}: column {column!r}: {message}")
    with pytest.raises(DrakeSaError, match="^" + str(folder / name).replace(".", r"\.")):
        run_cli([str(folder)])                 # the command: one line, exit status 2, no trace


def test_an_event_far_from_the_gaze_is_refused_or_has_no_over_time_queries(tmp_path):
    # 1e7 s after the gaze (a clock in another unit): 1e8 over-time queries every 0.1 s; 1e308
    # overflowed their count.
    for t in ("1e7", "1e308"):
        folder = episode(tmp_path / t, events=f"t,object\n{t},cup\n")
        with pytest.raises(DrakeSaError, match=rf"episode {t}: events.csv: event 1 \(t = "
                           r".* s after the first gaze sample: over-time queries every 0.1 s "
                           r"would number .* \(at most 3,600,000\); are the times in seconds"):
            run_cli([str(folder)])
    assert run_cli([str(tmp_path / "1e7"), "--over-time-step", "0"]) == 0   # leads only: fine
    # Long before the first gaze sample: no over-time queries (their arrays were indexed empty).
    folder = episode(tmp_path / "before", events="t,object\n-1e308,cup\n")
    assert run_cli([str(folder)]) == 0


def test_an_undocumented_column_or_a_spaced_name_is_a_warning(tmp_path, caplog):
    folder = episode(tmp_path / "ep", gaze="t,x,y,confidence ,pupil_mm\n0.0,0.5,0.2,0.2,3\n"
                     "1.0,0.0,0.1,0.9,3\n1.9,0.1,0.0,0.8,3\n")
    with caplog.at_level(logging.WARNING):
        got = read_episode(folder)
    gaze = folder / "gaze.csv"
    assert f"{gaze}:1: column(s) 'pupil_mm' are not gaze.csv's and are ignored" in caplog.text
    assert f"{gaze}:1: column name(s) 'confidence ' have spaces around them; read as " \
           "'confidence'" in caplog.text
    np.testing.assert_array_equal(got.gaze_confidence, [0.2, 0.9, 0.8])   # read, not dropped


def test_normalized_gaze_may_leave_the_surface_sometimes(tmp_path):
    folder = episode(tmp_path / "ep", gaze="t,x,y\n0,0.5,0.5\n1,4.0,0.2\n1.9,0.4,0.6\n",
                     objects="t,object,x,y\n0,cup,0.5,0.5\n0,can,0.1,0.9\n",
                     meta={"units": "normalized"})
    assert read_episode(folder).gaze_xy[1].tolist() == [4.0, 0.2]   # 1 of 3 outside: kept


def test_a_byte_order_mark_reads_like_none(tmp_path):
    plain = read_episode(episode(tmp_path / "plain"))
    bom = read_episode(episode(tmp_path / "bom", encoding="utf-8-sig"))
    assert (tmp_path / "bom" / "gaze.csv").read_bytes()[:3] == b"\xef\xbb\xbf"
    np.testing.assert_array_equal(bom.gaze_t, plain.gaze_t)
    np.testing.assert_array_equal(bom.object_xy, plain.object_xy)
    assert bom.objects == plain.objects == ("cup", "can", "box")
    assert bom.event_object.tolist() == plain.event_object.tolist() == [0]


def test_one_sigma_needs_one_unit(tmp_path):
    px = episode(tmp_path / "px")
    cm = episode(tmp_path / "cm", meta={"units": "cm"})
    with pytest.raises(DrakeSaError, match=r"--sigma is in the episodes' units, and these are in "
                       r"cm, px: score each unit separately, or drop --sigma"):
        run_cli([str(px), str(cm), "--sigma", "30"])
    assert run_cli([str(px), str(cm), "--bootstrap", "10"]) == 0     # each unit's own σ


# ---------------------------------------------------------------------------------------------
# Warnings counted in the report
# ---------------------------------------------------------------------------------------------

def test_an_episode_without_gaze_is_left_out_and_counted(tmp_path, capsys, caplog):
    good = episode(tmp_path / "good", events="t,object\n1.0,cup\n2.0,cup\n")
    empty = episode(tmp_path / "empty", gaze="t,x,y\n")                      # header only
    blinks = episode(tmp_path / "blinks", gaze="t,x,y,confidence\n0,,,0\n1,0.5,0.2,0.3\n")
    out = tmp_path / "r.json"
    assert run_cli([str(good), str(empty), str(blinks), "--json", str(out),
                    "--bootstrap", "10"]) == 0
    report = json.loads(out.read_text())
    # the event at 1.0 s has no gaze 2 s before it: its lead-2 query is the prior's
    assert report["warnings"] == {"episodes_without_gaze": 2, "episodes_without_events": 0,
                                  "queries_without_gaze": 1}
    assert report["excluded_episodes"] == ["empty", "blinks"]
    assert report["episodes"] == 1 and report["events"] == 2 and list(report["sigma"]) == ["good"]
    printed = capsys.readouterr().out
    assert "warning: 2 episode(s) without usable gaze left out: empty, blinks" in printed
    assert ("warning: 1 of 10 queries (event x lead) have no usable gaze before them; every "
            "model gives them its prior") in printed
    assert "empty: no usable gaze (0 samples" in caplog.text
    assert "blinks: no usable gaze (2 samples" in caplog.text
    with pytest.raises(DrakeSaError, match=r"no episode has usable gaze .*: empty$"):
        run_cli([str(empty)])


def test_no_warnings_is_zero_counts(tmp_path):
    out = tmp_path / "r.json"
    assert run_cli([str(episode(tmp_path / "ep")), "--json", str(out), "--bootstrap", "10"]) == 0
    report = json.loads(out.read_text())
    assert report["warnings"] == {"episodes_without_gaze": 0, "episodes_without_events": 0,
                                  "queries_without_gaze": 0}
    assert report["excluded_episodes"] == []


# ---------------------------------------------------------------------------------------------
# Output paths: checked before any work
# ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("flag", ["--json", "--per-event", "--save-params"])
def test_an_output_file_that_cannot_be_written_is_refused_first(tmp_path, flag):
    missing = str(tmp_path / "no-such-episode")       # never read: the path check comes first
    folder = tmp_path / "a-folder"
    folder.mkdir()
    with pytest.raises(DrakeSaError, match=rf"^{flag} {folder}: is a folder; give a file name$"):
        run_cli([missing, flag, str(folder)])
    plain = tmp_path / "plain.txt"
    plain.write_text("")
    under = plain / "report.json"
    with pytest.raises(DrakeSaError, match=rf"^{flag} {under}: {plain} is a file, so no folder "
                       "can be made under it$"):
        run_cli([missing, flag, str(under)])
    deeper = plain / "sub" / "report.json"
    with pytest.raises(DrakeSaError, match=rf"^{flag} {deeper}: {plain} is a file, so no folder "
                       "can be made under it$"):
        run_cli([missing, flag, str(deeper)])


@pytest.mark.skipif(not Path("/proc/self").is_dir(), reason="needs Linux's /proc")
def test_an_unwritable_folder_is_refused_first_even_for_root(tmp_path):
    target = Path("/proc/drake-sa-replay/report.json")       # /proc takes no new files
    with pytest.raises(DrakeSaError, match=rf"^--json {target}: /proc is not writable \("):
        run_cli([str(tmp_path / "no-such-episode"), "--json", str(target)])


def test_a_plots_path_that_is_a_file_is_refused_first(tmp_path):
    plain = tmp_path / "plain.txt"
    plain.write_text("")
    with pytest.raises(DrakeSaError, match=rf"^--plots {plain}: is a file; give a folder$"):
        run_cli([str(tmp_path / "no-such-episode"), "--plots", str(plain)])


def test_output_folders_are_made_when_the_run_writes(tmp_path):
    out, rows = tmp_path / "new" / "deeper" / "r.json", tmp_path / "new2" / "rows.csv"
    assert run_cli([str(episode(tmp_path / "ep")), "--json", str(out), "--per-event", str(rows),
                    "--bootstrap", "10"]) == 0
    assert json.loads(out.read_text())["events"] == 1
    assert len(rows.read_text().splitlines()) == 1 + len(DEFAULT_LEADS)


# ---------------------------------------------------------------------------------------------
# The long-episode engine equals the short-episode one
# ---------------------------------------------------------------------------------------------

def long_episode(rows: int, seed: int = 0):
    """120 Hz gaze near one of 4 objects (a new goal every 5 s, an event at its end), with
    blinks (empty rows, confidence 0) and varying confidence."""
    rng = np.random.default_rng(seed)
    centres = {f"object{g}": rng.uniform(100.0, 1100.0, 2) for g in range(4)}
    names = list(centres)
    segment = 600
    goals = rng.integers(4, size=rows // segment + 1)
    k = np.arange(rows)
    xy = np.array([centres[names[g]] for g in goals[k // segment]]) + rng.normal(0, 60, (rows, 2))
    confidence = rng.uniform(0.3, 1.0, rows)
    blink = (k % 1200) < 24
    xy[blink], confidence[blink] = np.nan, 0.0
    events = [((s + 1) * segment / 120.0 - 0.001, names[goals[s]]) for s in range(rows // segment)]
    return make_episode(k / 120.0, xy, centres, events, gaze_confidence=confidence, units="px")


@pytest.fixture(scope="module")
def long_prep(tmp_path_factory):
    folder = write_episode(long_episode(200_000), tmp_path_factory.mktemp("long") / "ep")
    read = read_episode(folder)
    return read, prepare([read])


def test_a_200k_row_episode_reads_back_exactly(long_prep):
    read, _ = long_prep
    written = long_episode(200_000)
    np.testing.assert_array_equal(read.gaze_t, written.gaze_t)
    np.testing.assert_array_equal(read.gaze_xy, written.gaze_xy)
    np.testing.assert_array_equal(read.gaze_confidence, written.gaze_confidence)


@pytest.mark.parametrize("model", ["attention", "kalman", "none"])
def test_blocked_filters_equal_the_stepwise_ones_on_200k_rows(long_prep, model, monkeypatch):
    _, prep = long_prep
    assert prep.dist.shape[1] > replay.SEQUENTIAL_MAX_T                  # the blocked path
    params = model_params(model, "px")
    blocked = predict(prep, model, params)
    monkeypatch.setattr(replay, "SEQUENTIAL_MAX_T", math.inf)           # one sample a step
    stepwise = predict(prep, model, params)
    np.testing.assert_allclose(blocked, stepwise, rtol=1e-9, atol=1e-12)
    np.testing.assert_array_equal(query_scores(prep, blocked)[0], query_scores(prep, stepwise)[0])


def test_the_engine_equals_the_step_by_step_filters_with_padding():
    """Episodes with different numbers of objects (padding) and lengths, every model."""
    rng = np.random.default_rng(4)
    episodes = []
    for g, n in ((2, 90), (5, 140)):
        objects = {f"o{j}": rng.uniform(0, 400, 2) for j in range(g)}
        t = np.sort(rng.uniform(0, 6, n))
        xy = np.array(list(objects.values()))[rng.integers(g, size=n)] + rng.normal(0, 20, (n, 2))
        events = [(float(v), f"o{rng.integers(g)}") for v in (2.5, 4.0, 5.9)]
        episodes.append(make_episode(t, xy, objects, events,
                                     gaze_confidence=rng.uniform(0.4, 1, n)))
    prep = prepare(episodes, DEFAULT_LEADS, sigmas=[30.0, 30.0])
    for kind in ("kalman", "hmm", "none"):
        _, log_p = query_scores(prep, predict(prep, kind, {**model_params(kind, "px"),
                                                           "sigma": None}))
        reference = [score_episode(ep, 30.0, make_filter(kind), DEFAULT_LEADS) for ep in episodes]
        np.testing.assert_allclose(log_p, np.concatenate([r.log_p_true.ravel()
                                                          for r in reference]), atol=1e-9)
