"""The study's figures and summary.md, from hand-made trial rows (no trials run): fixed colours
per condition, a completion-time axis from 0, the paired-difference chart, one sign convention
(condition − shared) and the warning under 10 pairs."""

from __future__ import annotations

import logging

import cv2
import numpy as np
import pytest

from drake_sa.evaluation import plots
from drake_sa.evaluation.plots import COLORS, DARK, MUTED, color_of, plot_area
from drake_sa.evaluation.statistics import CURVE_POINTS
from drake_sa.sim.conditions import CONDITIONS
from drake_sa.study import report
from drake_sa.study.plan import ACCURACY_FRACTIONS, StudyConfig, parse_sweep
from drake_sa.study.report import (
    PAIRED_METRICS,
    PAIRED_PANEL,
    condition_color,
    plot_group,
    plot_paired_differences,
    plot_sweep,
    summarize,
    summary_markdown,
)

PANEL = (800, 500)
LEFT, TOP, RIGHT, BOTTOM = plot_area(PANEL)
MIDDLE = slice(LEFT + (RIGHT - LEFT) // 3, LEFT + 2 * (RIGHT - LEFT) // 3)


#: A panel of the paired chart and its data area.
P_WIDTH, P_HEIGHT = PAIRED_PANEL
P_AREA = plot_area(PAIRED_PANEL)
P_MIDDLE = slice(P_AREA[0] + (P_AREA[2] - P_AREA[0]) // 3,
                 P_AREA[0] + 2 * (P_AREA[2] - P_AREA[0]) // 3)


def row_of(y: float, ylim: tuple[float, float], area=(LEFT, TOP, RIGHT, BOTTOM)) -> int:
    """The linear y mapping documented in drake_sa.evaluation.plots (y upward)."""
    top, bottom = area[1], area[3]
    return int(round(top + (bottom - top) * (ylim[1] - y) / (ylim[1] - ylim[0])))


def col_of(x: float, xlim: tuple[float, float], area=(LEFT, TOP, RIGHT, BOTTOM)) -> int:
    left, right = area[0], area[2]
    return int(round(left + (right - left) * (x - xlim[0]) / (xlim[1] - xlim[0])))


def padded(lo: float, hi: float) -> tuple[float, float]:
    return lo - 0.05 * (hi - lo), hi + 0.05 * (hi - lo)


def is_color(pixels: np.ndarray, color: tuple[int, int, int]) -> np.ndarray:
    return np.all(pixels == np.array(color, np.uint8), axis=-1)


def trial_row(user: int, scene: int, condition: str, time: float, *,
              sweep_value: float | None = None) -> dict:
    """A successful trial's row with the metrics the summary reads."""
    row = {"user": user, "scene": scene, "condition": condition, "sweep_value": sweep_value,
           "error": "", "diverged": False, "success": True, "completion_time_s": time,
           "active_fraction": 0.9, "input_integral": 0.8 * time,
           "stabilization_fraction": 0.1, "p_true_final": 0.9}
    for fraction in ACCURACY_FRACTIONS:
        row[f"accuracy_at_{fraction}"] = True
        row[f"p_true_at_{fraction}"] = 0.5
    return row


def study_rows(config: StudyConfig, times: dict[str, float]) -> list[dict]:
    """Every (user, scene) pair under every condition; ``times[c]`` s plus a per-pair spread."""
    return [trial_row(u, m, c, times[c] + 0.1 * u + 0.05 * m)
            for u in range(config.users) for m in range(config.scenes)
            for c in config.conditions]


def interval(estimate: float, low: float, high: float, n: int = 12) -> dict:
    return {"estimate": estimate, "low": low, "high": high, "n": n}


def paired_cells(completion: tuple, integral: tuple, stabilization: tuple,
                 log_p_true: tuple = (0.0, 0.0, 0.0), n: int = 12) -> dict:
    """A condition's paired_vs_shared entry from hand-given (estimate, low, high) triples."""
    cells = {m: interval(0.0, 0.0, 0.0, n) for m in PAIRED_METRICS}
    cells.update(completion_time_s=interval(*completion, n), input_integral=interval(*integral, n),
                 stabilization_fraction=interval(*stabilization, n),
                 log_p_true_mean=interval(*log_p_true, n))
    return cells


def panel_of(image: np.ndarray, index: int) -> np.ndarray:
    """The paired chart's panel ``index``: two PAIRED_PANEL panels a row, left to right."""
    row, column = divmod(index, 2)
    return image[P_HEIGHT * row:P_HEIGHT * (row + 1), P_WIDTH * column:P_WIDTH * (column + 1)]


# --------------------------------------------------------------------------------------------
# Colours
# --------------------------------------------------------------------------------------------

def test_each_condition_has_its_own_fixed_colour():
    colors = [condition_color(c) for c in CONDITIONS]
    assert colors == list(COLORS[:len(CONDITIONS)])
    assert len(set(colors)) == len(CONDITIONS)
    # Another name takes a spare entry, the same every time.
    assert condition_color("my_condition") == condition_color("my_condition")
    assert condition_color("my_condition") in COLORS[len(CONDITIONS):]


def test_a_condition_keeps_its_colour_in_studies_of_other_conditions(tmp_path):
    green = condition_color("shared_gaze")
    for conditions in (("teleop", "shared_gaze"), ("shared_gaze", "oracle")):
        # By index it would be orange in the first study and blue in the second.
        assert color_of(conditions.index("shared_gaze")) != green
        rows = [trial_row(u, 0, c, 5.0 + u) for u in range(3) for c in conditions]
        p_true = {"teleop": 0.2, "oracle": 0.5, "shared_gaze": 0.8}
        curves = [[p_true[r["condition"]]] * CURVE_POINTS for r in rows]
        out = tmp_path / "-".join(conditions)
        out.mkdir()
        plot_group(out, "", conditions, rows, curves, "")
        p_true = cv2.imread(str(out / "p_true.png"))
        assert np.all(is_color(p_true[row_of(0.8, (0.0, 1.0)), MIDDLE], green))
        completion = cv2.imread(str(out / "completion_time.png"))
        column = conditions.index("shared_gaze")
        xlim = (-0.5, 1.5)
        box = completion[TOP:BOTTOM, col_of(column - 0.2, xlim):col_of(column + 0.2, xlim)]
        assert np.count_nonzero(is_color(box, green)) > 20
        # The colour its index would give is nowhere (it belongs to a condition not run).
        for image in (p_true, completion):
            assert not np.any(is_color(image, color_of(column)))


# --------------------------------------------------------------------------------------------
# The completion-time axis
# --------------------------------------------------------------------------------------------

def test_the_completion_time_axis_starts_at_zero(tmp_path):
    conditions = ("teleop", "shared")
    rows = [trial_row(u, 0, c, t + 0.05 * u) for u in range(3)
            for c, t in zip(conditions, (5.0, 5.15))]
    plot_group(tmp_path, "", conditions, rows, [[0.5] * CURVE_POINTS] * len(rows), "")
    image = cv2.imread(str(tmp_path / "completion_time.png"))
    ylim = (0.0, 1.05 * 5.25)  # (0, 1.05 × the longest time)
    for column, median in enumerate((5.05, 5.2)):
        center = col_of(column, (-0.5, 1.5))
        assert np.all(is_color(image[row_of(median, ylim), center - 20:center + 20], DARK))
    # Value 0 is the bottom edge of the data area, where the lowest tick sits.
    assert np.all(is_color(image[BOTTOM, LEFT - 5:LEFT], DARK))
    # The 0.15 s difference is a few pixels, not the axis.
    assert row_of(5.05, ylim) - row_of(5.2, ylim) < 15


# --------------------------------------------------------------------------------------------
# The paired-difference chart and the sign convention
# --------------------------------------------------------------------------------------------

def test_the_paired_chart_draws_each_difference_at_its_rows(tmp_path):
    # teleop is slower than shared, shared_gaze faster: condition − shared < 0 means faster.
    paired = {"teleop": paired_cells((1.3, 0.9, 1.9), (1.5, 0.9, 2.4), (0.0, -0.01, 0.01),
                                     (-0.5, -0.9, -0.2)),
              "shared_gaze": paired_cells((-0.4, -0.7, -0.1), (-0.3, -0.6, 0.1),
                                          (0.2, 0.1, 0.3), (0.3, 0.1, 0.45))}
    path = plot_paired_differences(tmp_path, "-x_1", {"paired_vs_shared": paired}, " (x = 1)")
    assert path == tmp_path / "paired_differences-x_1.png"
    image = cv2.imread(str(path))
    # Two 560 x 520 panels a row: about a paper column's proportions (it was 1600 x 1000, and a
    # 2400 x 500 row before that).
    assert image.shape == (2 * 520, 2 * 560, 3)
    xlim = (-0.5, 1.5)
    panels = ("completion_time_s", "input_integral", "stabilization_fraction", "log_p_true_mean")
    for panel, metric in enumerate(panels):
        chart = panel_of(image, panel)
        triples = {c: [paired[c][metric][k] for k in ("estimate", "low", "high")]
                   for c in paired}
        values = [v for t in triples.values() for v in t]
        ylim = padded(min(min(values), 0.0), max(max(values), 0.0))
        zero = row_of(0.0, ylim, P_AREA)
        assert np.any(is_color(chart[zero, P_MIDDLE], MUTED))  # the dashed zero line
        for column, (name, (estimate, low, high)) in enumerate(triples.items()):
            col, color = col_of(column, xlim, P_AREA), condition_color(name)
            assert np.all(is_color(chart[row_of(high, ylim, P_AREA):
                                         row_of(low, ylim, P_AREA) + 1, col], color))
            assert np.all(is_color(chart[row_of(estimate, ylim, P_AREA), col - 3:col + 4],
                                   color))
    # Faster than shared: the whole completion interval is below the zero line.
    completion = panel_of(image, 0)
    ylim = padded(-0.7, 1.9)
    col = col_of(1, xlim, P_AREA)
    drawn = np.flatnonzero(is_color(completion[:, col], condition_color("shared_gaze")))
    assert drawn.min() > row_of(0.0, ylim, P_AREA)
    # The y label states the convention; the panel's title names the metric.
    assert report.difference_label("completion_time_s", "shared") == \
        "condition - shared (below 0: faster)"


def test_the_paired_chart_draws_each_pair_behind_the_mean_and_interval(tmp_path):
    from drake_sa.evaluation.plots import pale

    # Four (user, scene) pairs: teleop 1.0, 1.5, 2.0 and 3.5 s slower than shared.
    config = StudyConfig(users=2, scenes=2, conditions=("teleop", "shared"))
    slower = {(0, 0): 1.0, (0, 1): 1.5, (1, 0): 2.0, (1, 1): 3.5}
    rows = [trial_row(u, m, c, 5.0 + (slower[u, m] if c == "teleop" else 0.0))
            for (u, m) in slower for c in config.conditions]
    group = summarize(config, rows)["groups"][0]
    path = plot_paired_differences(tmp_path, "", group, "", rows)
    chart = panel_of(cv2.imread(str(path)), 0)
    cell = group["paired_vs_shared"]["teleop"]["completion_time_s"]
    assert cell["estimate"] == pytest.approx(2.0)
    ylim = padded(0.0, 3.5)  # the pairs reach past the interval: the range holds them
    col = col_of(0, (-0.5, 0.5), P_AREA)
    blue, light = condition_color("teleop"), pale(condition_color("teleop"))
    # Each pair is a pale dot at its row, a little beside the column (the strip chart's jitter).
    for value, offset in zip(slower.values(), plots.jitter_offsets(4)):
        x = col_of(offset, (-0.5, 0.5), P_AREA)
        assert is_color(chart[row_of(value, ylim, P_AREA), x], light), value
    # The mean's dot, on top, in the condition's own colour (the 2.0 s pair is under it).
    assert np.all(is_color(chart[row_of(2.0, ylim, P_AREA), col - 3:col + 4], blue))
    # Without the rows, no pairs: only the summary is drawn.
    bare = panel_of(cv2.imread(str(plot_paired_differences(tmp_path, "-bare", group, ""))), 0)
    assert not np.any(is_color(bare, light))


def test_the_paired_chart_notes_the_pairs_and_needs_paired_entries(tmp_path):
    cells = paired_cells((1.0, 0.5, 1.5), (1.0, 0.5, 1.5), (0.1, 0.0, 0.2), n=12)
    many = plot_paired_differences(tmp_path, "", {"paired_vs_shared": {"teleop": cells}}, "")
    many = cv2.imread(str(many))
    few = {"teleop": {m: dict(c, n=4) for m, c in cells.items()}}
    few = cv2.imread(str(plot_paired_differences(tmp_path, "", {"paired_vs_shared": few}, "")))
    for panel in range(4):  # in each panel, only the notes under the labels change
        changed = np.flatnonzero(np.any(panel_of(many, panel) != panel_of(few, panel),
                                        axis=(1, 2)))
        assert changed.size > 0 and changed.min() > P_AREA[3] + 20
        assert np.any(is_color(panel_of(few, panel)[P_AREA[3] + 20:], MUTED))
    assert plot_paired_differences(tmp_path, "-none", {"conditions": {}}, "") is None
    assert plot_paired_differences(tmp_path, "-empty", {"paired_vs_shared": {}}, "") is None
    assert not (tmp_path / "paired_differences-none.png").exists()


def test_the_sweep_chart_plots_condition_minus_shared(tmp_path):
    values = [0.1, 0.3, 0.5]
    completion = [(-0.5, -0.8, -0.2), (-0.4, -0.6, -0.1), (-0.3, -0.5, -0.05)]
    groups = [{"sweep_value": v, "paired_vs_shared": {"shared_gaze": paired_cells(
        c, (0.0, 0.0, 0.0), (0.2, 0.1, 0.3))}} for v, c in zip(values, completion)]
    summary = {"study": {"conditions": ["shared", "shared_gaze"], "reference": "shared",
                         "sweep": {"field": "goal_fixation_share", "values": values}},
               "groups": groups}
    path = plot_sweep(tmp_path, summary)
    image = cv2.imread(str(path))
    assert image.shape == (500, 1600, 3)
    chart = image[:, 800:]  # the completion-time panel
    ylim = padded(-0.8, 0.0)  # every difference is negative, and the range reaches 0
    col = col_of(0.3, padded(0.1, 0.5))
    green = condition_color("shared_gaze")
    zero = row_of(0.0, ylim)
    assert np.all(is_color(chart[row_of(-0.1, ylim):row_of(-0.6, ylim) + 1, col], green))
    assert not np.any(is_color(chart[TOP:zero, col], green))  # nothing above 0: not flipped
    assert np.any(is_color(chart[zero, MIDDLE], MUTED))
    # The stabilisation panel: +0.2 (later) stays above its zero line.
    stabilisation = image[:, :800]
    ylim = padded(0.0, 0.3)
    assert np.all(is_color(stabilisation[row_of(0.3, ylim):row_of(0.1, ylim) + 1, col], green))


# --------------------------------------------------------------------------------------------
# Under 10 pairs
# --------------------------------------------------------------------------------------------

def test_fewer_than_ten_pairs_are_flagged_in_summary_md_and_logged_once(caplog):
    config = StudyConfig(users=2, scenes=2, conditions=("teleop", "shared", "shared_gaze"))
    rows = study_rows(config, {"teleop": 6.0, "shared": 5.0, "shared_gaze": 4.9})
    with caplog.at_level(logging.WARNING, logger="drake_sa.study.report"):
        summary = summarize(config, rows)
    warnings = [r for r in caplog.records if r.name == "drake_sa.study.report"]
    assert len(warnings) == 1 and warnings[0].levelno == logging.WARNING
    assert "only 4 (user, scene) pairs" in warnings[0].getMessage()
    shared_gaze = summary["groups"][0]["paired_vs_shared"]["shared_gaze"]
    assert shared_gaze["completion_time_s"]["estimate"] == pytest.approx(-0.1)
    text = summary_markdown(summary)
    assert "Only 4 pairs (the fewest in this table): the intervals are rough; run more " \
           "users/scenes." in text
    table = text.index("| shared_gaze | 0.00 [0.00, 0.00] (4) |")
    assert table < text.index("Only 4 pairs")


def test_ten_pairs_or_more_are_not_flagged(caplog):
    config = StudyConfig(users=5, scenes=2, conditions=("teleop", "shared"))
    rows = study_rows(config, {"teleop": 6.0, "shared": 5.0})
    with caplog.at_level(logging.WARNING, logger="drake_sa.study.report"):
        summary = summarize(config, rows)
    assert not [r for r in caplog.records if r.name == "drake_sa.study.report"]
    assert "Only" not in summary_markdown(summary)
    # Without the reference there is nothing to compare, nor to flag.
    alone = StudyConfig(users=1, scenes=1, conditions=("teleop",))
    with caplog.at_level(logging.WARNING, logger="drake_sa.study.report"):
        assert "Only" not in summary_markdown(summarize(alone, study_rows(alone,
                                                                          {"teleop": 5.0})))
    assert not [r for r in caplog.records if r.name == "drake_sa.study.report"]


# --------------------------------------------------------------------------------------------
# run_study writes the figures
# --------------------------------------------------------------------------------------------

def test_run_study_writes_a_paired_chart_per_sweep_value(tmp_path, monkeypatch, caplog):
    import drake_sa.study.run as study

    def fake_trials(config, specs, jobs, backend, ray_address, finished):
        times = {"shared": 5.0, "shared_gaze": 4.8}
        for i, spec in enumerate(specs):
            row = trial_row(spec.user, spec.scene, spec.condition, times[spec.condition],
                            sweep_value=spec.sweep_value)
            finished(i, {"row": row, "curve": [0.5] * CURVE_POINTS})

    monkeypatch.setattr(study, "run_trials", fake_trials)
    config = StudyConfig(users=2, scenes=1, conditions=("shared", "shared_gaze"),
                         sweep=parse_sweep("goal_fixation_share=0.1,0.5"))
    with caplog.at_level(logging.WARNING, logger="drake_sa.study.report"):
        study.run_study(config, tmp_path, jobs=1, progress=False)
    for value in ("0.1", "0.5"):
        image = cv2.imread(str(tmp_path / f"paired_differences-goal_fixation_share_{value}.png"))
        assert image is not None and image.shape == (1040, 1120, 3)
        assert np.any(is_color(image, condition_color("shared_gaze")))
        assert not np.any(is_color(image, condition_color("shared")))  # the reference
    assert cv2.imread(str(tmp_path / "differences_vs_goal_fixation_share.png")) is not None
    assert not [p.name for p in tmp_path.iterdir() if "=" in p.name]
    assert (tmp_path / "summary.md").read_text().count("Only 2 pairs") == 2
    assert len([r for r in caplog.records if r.name == "drake_sa.study.report"]) == 1
