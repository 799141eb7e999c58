"""Tests of the OpenCV study-figure charts: pixels land where the data say they should."""

from __future__ import annotations

import re

import cv2
import numpy as np
import pytest

from drake_sa.evaluation import plots
from drake_sa.evaluation.plots import (
    BACKGROUND,
    BAND_ALPHA,
    COLORS,
    DARK,
    MUTED,
    band_chart,
    color_of,
    difference_chart,
    errorbar_chart,
    jitter_offsets,
    nice_ticks,
    plot_area,
    range_with_zero,
    strip_chart,
    tick_labels,
)

SIZE = (800, 500)
LEFT, TOP, RIGHT, BOTTOM = plot_area(SIZE)


def row_of(y: float, ylim: tuple[float, float]) -> int:
    """The documented linear y mapping onto the data area (y upward)."""
    return int(round(TOP + (BOTTOM - TOP) * (ylim[1] - y) / (ylim[1] - ylim[0])))


def col_of(x: float, xlim: tuple[float, float]) -> int:
    """The documented linear x mapping onto the data area."""
    return int(round(LEFT + (RIGHT - LEFT) * (x - xlim[0]) / (xlim[1] - xlim[0])))


def padded(lo: float, hi: float) -> tuple[float, float]:
    """The documented automatic limits: the data range plus 5 % on each side."""
    return lo - 0.05 * (hi - lo), hi + 0.05 * (hi - lo)


def is_color(pixels: np.ndarray, color: tuple[int, int, int]) -> np.ndarray:
    """Which pixels are exactly ``color``."""
    return np.all(pixels == np.array(color, np.uint8), axis=-1)


def band_color(index: int) -> np.ndarray:
    """The colour of series ``index``'s band over the white background."""
    color = np.array(color_of(index), float)
    return np.round(255 * (1 - BAND_ALPHA) + color * BAND_ALPHA).astype(np.uint8)


# Columns of the middle third of the data area: away from the frame and any legend corner.
MIDDLE = slice(LEFT + (RIGHT - LEFT) // 3, LEFT + 2 * (RIGHT - LEFT) // 3)


def test_plot_area_has_fixed_margins():
    assert plot_area((800, 500)) == (80, 48, 775, 433)
    assert plot_area((640, 480)) == (80, 48, 615, 413)
    with pytest.raises(ValueError):
        plot_area((50, 50))


def test_axes_maps_data_linearly_onto_the_plot_area():
    ax = plots._Axes(SIZE, (0.0, 10.0), (-1.0, 1.0))
    assert (ax.px(0.0), ax.px(10.0)) == (LEFT, RIGHT)
    assert ax.px(2.5) == round(LEFT + (RIGHT - LEFT) * 0.25)
    assert (ax.py(1.0), ax.py(-1.0)) == (TOP, BOTTOM)
    assert ax.py(0.5) == round(TOP + (BOTTOM - TOP) * 0.25)
    assert ax.py(0.9) < ax.py(0.1)  # y upward


def test_colors_are_distinct_and_cycle():
    assert len(set(COLORS)) == len(COLORS) >= 8
    assert all(len(set(c)) > 1 for c in COLORS)  # no greys: never confused with axes/text
    assert color_of(0) == COLORS[0]
    assert color_of(len(COLORS) + 2) == COLORS[2]


@pytest.mark.parametrize("lo, hi, expected", [
    (0.0, 1.0, [0.0, 0.2, 0.4, 0.6, 0.8, 1.0]),
    (0.0, 100.0, [0, 20, 40, 60, 80, 100]),
    (-1.0, 1.0, [-1.0, -0.5, 0.0, 0.5, 1.0]),
    (0.1, 18.1, [2.5, 5.0, 7.5, 10.0, 12.5, 15.0, 17.5]),
    (-0.05, 1.05, [0.0, 0.2, 0.4, 0.6, 0.8, 1.0]),
    (2.5, 3.5, [2.6, 2.8, 3.0, 3.2, 3.4]),
    (1000.0, 1003.0, [1000.0, 1000.5, 1001.0, 1001.5, 1002.0, 1002.5, 1003.0]),
])
def test_nice_ticks_hand_checked(lo, hi, expected):
    np.testing.assert_array_equal(nice_ticks(lo, hi), expected)


def test_nice_ticks_give_4_to_8_nice_values_for_any_range():
    for lo in (-123.4, -1.0, 0.0, 0.013, 7.0):
        for span in np.geomspace(1e-4, 1e6, 97):
            ticks = nice_ticks(lo, lo + span)
            assert 4 <= ticks.size <= 8, (lo, span, ticks)
            assert ticks[0] >= lo - 1e-9 * span and ticks[-1] <= lo + span + 1e-9 * span
            step = ticks[1] - ticks[0]
            np.testing.assert_allclose(np.diff(ticks), step, rtol=1e-6)
            mantissa = step / 10 ** np.floor(np.log10(step) + 1e-6)
            assert any(np.isclose(mantissa, m) for m in (1, 2, 2.5, 5)), (lo, span, step)


def test_nice_ticks_degenerate_ranges():
    assert nice_ticks(np.nan, 1.0).size == 0
    np.testing.assert_array_equal(nice_ticks(3.0, 3.0), [3.0])
    np.testing.assert_array_equal(nice_ticks(1.0, 0.0), nice_ticks(0.0, 1.0))


def test_tick_labels_are_compact():
    assert tick_labels(nice_ticks(0, 1)) == ["0", "0.2", "0.4", "0.6", "0.8", "1"]
    assert tick_labels([0.0, 0.25, 0.5, 0.75, 1.0]) == ["0", "0.25", "0.5", "0.75", "1"]
    assert tick_labels([10.0, 20.0, 30.0]) == ["10", "20", "30"]
    assert tick_labels([0, 200, 400, 600, 800, 1000]) == ["0", "200", "400", "600", "800",
                                                          "1000"]
    assert tick_labels([-0.5, 0.0, 0.5]) == ["-0.5", "0", "0.5"]
    assert tick_labels([0.0, 5e4, 1e5, 1.5e5]) == ["0", "5e+04", "1e+05", "1.5e+05"]
    assert tick_labels([1e-4, 2e-4]) == ["0.0001", "0.0002"]
    assert tick_labels([]) == []


def test_band_chart_constant_curve_draws_the_median_row_only():
    x = np.linspace(0.0, 1.0, 21)
    img = band_chart(x, {"a": np.full((3, x.size), 0.5)}, title="t", xlabel="x", ylabel="y",
                     ylim=(0.0, 1.0))
    assert img.shape == (500, 800, 3) and img.dtype == np.uint8
    row = round(TOP + (BOTTOM - TOP) * (1 - 0.5))
    assert np.all(is_color(img[row, MIDDLE], color_of(0)))
    hits = np.flatnonzero(np.any(is_color(img[TOP:BOTTOM + 1, MIDDLE], color_of(0)), axis=1))
    assert hits.size > 0 and np.all(np.abs(hits + TOP - row) <= 2)
    # Nothing at all is drawn in the middle columns far from that row.
    middle = img[TOP + 2:BOTTOM - 1, MIDDLE]
    drawn = np.flatnonzero(np.any(middle != BACKGROUND, axis=(1, 2))) + TOP + 2
    assert np.all(np.abs(drawn - row) <= 3)


def test_band_chart_band_covers_the_quartiles():
    x = np.linspace(0.0, 4.0, 9)
    levels = np.array([0.2, 0.4, 0.6, 0.8, 1.0])  # 25th, 50th, 75th percentiles: 0.4, 0.6, 0.8
    curves = np.repeat(levels[:, None], x.size, axis=1)
    ylim = (0.0, 1.2)
    img = band_chart(x, {"a": curves}, title="t", xlabel="x", ylabel="y", ylim=ylim)
    column = img[:, (LEFT + RIGHT) // 2]
    r75, r50, r25 = row_of(0.8, ylim), row_of(0.6, ylim), row_of(0.4, ylim)
    assert np.all(is_color(column[r50 - 1:r50 + 2], color_of(0)))
    band = np.r_[r75 + 1:r50 - 2, r50 + 3:r25]
    assert np.all(is_color(column[band], band_color(0)))
    assert np.all(column[TOP + 2:r75 - 1] == BACKGROUND)
    assert np.all(column[r25 + 2:BOTTOM - 1] == BACKGROUND)


def test_band_chart_ignores_nans_per_column_and_breaks_on_all_nan_columns():
    x = np.arange(11.0)
    curves = np.full((4, x.size), 0.5)
    curves[:, 4:7] = np.nan  # x = 4, 5, 6 have no data: a gap in the line
    curves[0, 1] = np.nan  # one NaN is just ignored
    with_nan_row = np.vstack([curves, np.full(x.size, np.nan)])
    ylim = (0.0, 1.0)
    img = band_chart(x, {"a": curves}, title="t", xlabel="x", ylabel="y", ylim=ylim)
    row, xlim = row_of(0.5, ylim), padded(0.0, 10.0)
    assert np.all(is_color(img[row, col_of(1, xlim):col_of(3, xlim)], color_of(0)))
    assert np.all(is_color(img[row, col_of(7.2, xlim):col_of(9, xlim)], color_of(0)))
    assert np.all(img[TOP + 2:BOTTOM - 1, col_of(4.2, xlim):col_of(5.8, xlim)] == BACKGROUND)
    # An all-NaN curve changes nothing, not even the legend's n (it counts curves with data).
    again = band_chart(x, {"a": with_nan_row}, title="t", xlabel="x", ylabel="y", ylim=ylim)
    np.testing.assert_array_equal(again, img)


def test_band_chart_degenerate_and_empty_inputs():
    x = np.linspace(0.0, 1.0, 5)
    # All values equal, no ylim: the range widens to 3 ± 0.5, so the line is mid-height.
    img = band_chart(x, {"a": np.full((2, 5), 3.0)}, title="t", xlabel="x", ylabel="y")
    assert np.all(is_color(img[row_of(3.0, (2.5, 3.5)), MIDDLE], color_of(0)))
    for series in ({"a": np.full((3, 5), np.nan)}, {}, {"a": np.empty((0, 5))}):
        img = band_chart(x, series, title="t", xlabel="x", ylabel="y")
        assert img.shape == (500, 800, 3)
        assert np.all(img[TOP + 2:BOTTOM - 1, MIDDLE] == BACKGROUND)
    img = band_chart(np.empty(0), {"a": np.empty((1, 0))}, title="", xlabel="", ylabel="",
                     size=(640, 480))
    assert img.shape == (480, 640, 3)
    with pytest.raises(ValueError):
        band_chart(x, {"a": np.zeros((2, 4))}, title="t", xlabel="x", ylabel="y")


def test_band_chart_clips_data_outside_ylim():
    x = np.linspace(0.0, 1.0, 5)
    img = band_chart(x, {"a": np.full((1, 5), 2.0)}, title="t", xlabel="x", ylabel="y",
                     ylim=(0.0, 1.0))
    assert not np.any(is_color(img[:TOP], color_of(0)))
    assert not np.any(is_color(img[TOP:BOTTOM + 1, MIDDLE], color_of(0)))


def test_band_chart_series_use_the_color_cycle():
    x = np.linspace(0.0, 1.0, 5)
    img = band_chart(x, {"a": np.full((1, 5), 0.25), "b": np.full((1, 5), 0.75)}, title="t",
                     xlabel="x", ylabel="y", ylim=(0.0, 1.0))
    assert np.all(is_color(img[row_of(0.25, (0, 1)), MIDDLE], color_of(0)))
    assert np.all(is_color(img[row_of(0.75, (0, 1)), MIDDLE], color_of(1)))


def test_strip_chart_median_bar_box_and_dots():
    values = np.array([1.0, 2.0, 3.0, 4.0, 5.0])  # quartiles 2, 3, 4
    img = strip_chart({"a": values}, title="t", ylabel="y")
    ylim, xlim = padded(1.0, 5.0), (-0.5, 0.5)
    center = col_of(0.0, xlim)
    bar = img[row_of(3.0, ylim), col_of(-0.24, xlim):col_of(0.24, xlim)]
    assert np.all(is_color(bar, DARK))
    # The box outline: its top and bottom edges at the 75th and 25th percentiles ...
    for q in (2.0, 4.0):
        edge = img[row_of(q, ylim), col_of(-0.15, xlim):col_of(0.15, xlim)]
        assert np.all(is_color(edge, color_of(0)))
    # ... and its sides at ± 0.2 category widths, between them.
    for side in (-0.2, 0.2):
        sides = img[row_of(3.6, ylim):row_of(3.4, ylim), col_of(side, xlim)]
        assert np.all(is_color(sides, color_of(0)))
    # Each dot sits at its value, shifted by the deterministic jitter (those off the box).
    for value, offset in list(zip(values, jitter_offsets(values.size)))[::4]:
        assert is_color(img[row_of(value, ylim), col_of(offset, xlim)], color_of(0))
    # Inside the box, away from the edges, the bar and the dots, it is empty.
    inside = img[row_of(3.8, ylim):row_of(3.2, ylim), center + 60:col_of(0.18, xlim)]
    assert np.all(inside == BACKGROUND)


def test_strip_chart_jitter_is_deterministic_and_bounded():
    offsets = jitter_offsets(200)
    assert np.all(np.abs(offsets) <= 0.15)
    assert np.ptp(offsets) > 0.29  # it does spread the dots
    np.testing.assert_array_equal(offsets, jitter_offsets(200))
    data = {"a": np.linspace(0, 1, 50), "b": np.linspace(2, 3, 7)}
    np.testing.assert_array_equal(strip_chart(data, title="t", ylabel="y"),
                                  strip_chart(data, title="t", ylabel="y"))


def test_strip_chart_empty_and_nan_categories_draw_only_the_label():
    img = strip_chart({"a": np.array([1.0, 2.0]), "none": np.array([]),
                       "nan": np.array([np.nan])}, title="t", ylabel="y")
    xlim = (-0.5, 2.5)
    for index in (1, 2):
        area = img[TOP + 2:BOTTOM - 1, col_of(index - 0.4, xlim):col_of(index + 0.4, xlim)]
        assert np.all(area == BACKGROUND)
        label = img[BOTTOM + 8:, col_of(index - 0.4, xlim):col_of(index + 0.4, xlim)]
        assert np.any(label != BACKGROUND)
    assert strip_chart({}, title="t", ylabel="y").shape == (500, 800, 3)
    assert strip_chart({"x": np.array([])}, title="", ylabel="").shape == (500, 800, 3)


def test_strip_chart_notes_are_drawn_under_the_labels():
    data = {"a": np.array([1.0, 2.0, 3.0]), "b": np.array([2.0])}
    plain = strip_chart(data, title="t", ylabel="y")
    noted = strip_chart(data, title="t", ylabel="y", notes={"b": "9/12 succeeded"})
    changed = np.flatnonzero(np.any(plain != noted, axis=(1, 2)))
    assert changed.size > 0 and changed.min() > BOTTOM + 20
    columns = np.flatnonzero(np.any(plain != noted, axis=(0, 2)))
    assert columns.min() > col_of(0.5, (-0.5, 1.5))  # only under category "b"
    # The note is written in the muted colour.
    assert np.any(is_color(noted[BOTTOM + 20:], MUTED))


def test_errorbar_chart_bar_spans_lower_to_upper():
    x = np.array([0.0, 1.0, 2.0])
    est = np.array([0.0, 1.0, 2.0])
    img = errorbar_chart(x, {"a": (est, est - 0.5, est + 0.5)}, title="t", xlabel="x",
                         ylabel="y")
    ylim, xlim = padded(-0.5, 2.5), padded(0.0, 2.0)
    col = col_of(1.0, xlim)
    top, bottom = row_of(1.5, ylim), row_of(0.5, ylim)
    assert np.all(is_color(img[top:bottom + 1, col], color_of(0)))
    assert np.all(img[TOP + 2:top - 3, col] == BACKGROUND)
    assert np.all(img[bottom + 3:row_of(0.0, ylim) - 2, col] == BACKGROUND)
    for row in (top, bottom):  # caps, ± 4 px
        assert np.all(is_color(img[row, col - 3:col + 4], color_of(0)))
        assert not is_color(img[row, col + 7], color_of(0))
    # The marker at the estimate, and the line joining markers through the midpoint.
    assert np.all(is_color(img[row_of(1.0, ylim) - 3:row_of(1.0, ylim) + 4, col], color_of(0)))
    mid = (col_of(0.5, xlim), row_of(0.5, ylim))
    assert is_color(img[mid[1], mid[0]], color_of(0))
    # The dashed zero line: muted dashes on y = 0, in the data area's middle.
    assert np.any(is_color(img[row_of(0.0, ylim), MIDDLE], MUTED))
    assert np.any(img[row_of(0.0, ylim), MIDDLE] == BACKGROUND)


def test_errorbar_chart_zero_line_only_when_wanted_and_in_range():
    x = np.array([0.0, 1.0])
    est = np.array([-1.0, 1.0])
    ylim = padded(-1.0, 1.0)
    off = errorbar_chart(x, {"a": (est, est, est)}, title="t", xlabel="x", ylabel="y",
                         zero_line=False)
    assert not np.any(is_color(off[TOP:BOTTOM + 1, MIDDLE], MUTED))
    positive = errorbar_chart(x, {"a": (est + 5, est + 4, est + 6)}, title="t", xlabel="x",
                              ylabel="y")
    assert not np.any(is_color(positive[TOP + 1:BOTTOM, MIDDLE], MUTED))
    on = errorbar_chart(x, {"a": (est, est, est)}, title="t", xlabel="x", ylabel="y")
    assert np.any(is_color(on[row_of(0.0, ylim), MIDDLE], MUTED))


def test_errorbar_chart_offsets_series_and_skips_nan_points():
    x = np.array([0.0, 1.0, 2.0])
    est = np.array([0.0, 1.0, 2.0])
    nan_mid = np.array([0.0, np.nan, 2.0])
    img = errorbar_chart(x, {"a": (est, est - 0.5, est + 0.5),
                             "b": (nan_mid, nan_mid - 0.5, nan_mid + 0.5)},
                         title="t", xlabel="x", ylabel="y", zero_line=False)
    ylim, xlim = padded(-0.5, 2.5), padded(0.0, 2.0)
    rows = slice(row_of(2.4, ylim), row_of(1.6, ylim))
    col = col_of(2.0, xlim)
    assert np.all(is_color(img[rows, col - 4], color_of(0)))
    assert np.all(is_color(img[rows, col + 4], color_of(1)))
    assert not np.any(is_color(img[rows, col + 4], color_of(0)))
    # Series b has no point at x = 1 (nor a line through it); a's bar is there, shifted left.
    area = img[TOP + 2:BOTTOM - 1, col_of(0.8, xlim):col_of(1.2, xlim)]
    assert not np.any(is_color(area, color_of(1)))
    assert np.any(is_color(area, color_of(0)))


def test_errorbar_chart_degenerate_inputs():
    x = np.array([3.0])
    img = errorbar_chart(x, {"a": (np.array([1.0]), np.array([1.0]), np.array([1.0]))},
                         title="t", xlabel="x", ylabel="y")
    # One point: both ranges widen to ± 0.5, so the marker is at the centre of the area.
    assert is_color(img[(TOP + BOTTOM + 1) // 2, (LEFT + RIGHT + 1) // 2], color_of(0))
    nan = np.full(2, np.nan)
    img = errorbar_chart(np.arange(2.0), {"a": (nan, nan, nan)}, title="t", xlabel="x",
                         ylabel="y")
    # No finite data: y in [0, 1], so the zero line lies on the frame's bottom edge.
    assert np.all(img[TOP + 1:BOTTOM, MIDDLE] == BACKGROUND)
    assert np.all(is_color(img[BOTTOM, MIDDLE], DARK))
    assert errorbar_chart(np.empty(0), {}, title="", xlabel="", ylabel="").shape == (500, 800, 3)
    with pytest.raises(ValueError):
        errorbar_chart(np.arange(3.0), {"a": (np.zeros(3), np.zeros(2), np.zeros(3))},
                       title="t", xlabel="x", ylabel="y")


def test_charts_take_colors_by_name_and_fall_back_to_the_index():
    x = np.linspace(0.0, 1.0, 5)
    colors = {"b": COLORS[5]}  # "a" is not named: it keeps color_of(0)
    band = band_chart(x, {"a": np.full((1, 5), 0.25), "b": np.full((1, 5), 0.75)}, title="t",
                      xlabel="x", ylabel="y", ylim=(0.0, 1.0), colors=colors)
    assert np.all(is_color(band[row_of(0.25, (0, 1)), MIDDLE], color_of(0)))
    assert np.all(is_color(band[row_of(0.75, (0, 1)), MIDDLE], COLORS[5]))
    assert not np.any(is_color(band, color_of(1)))
    strip = strip_chart({"a": np.arange(5.0), "b": np.arange(5.0)}, title="t", ylabel="y",
                        colors=colors)
    ylim, xlim = padded(0.0, 4.0), (-0.5, 1.5)
    for index, color in enumerate((color_of(0), COLORS[5])):  # the boxes' 75th-pct. edges
        edge = strip[row_of(3.0, ylim), col_of(index - 0.15, xlim):col_of(index + 0.15, xlim)]
        assert np.all(is_color(edge, color))
    assert not np.any(is_color(strip, color_of(1)))
    est = np.array([0.0, 1.0])
    bars = errorbar_chart(np.array([0.0, 1.0]), {"b": (est, est - 0.5, est + 0.5)}, title="t",
                          xlabel="x", ylabel="y", colors=colors)
    col = col_of(1.0, padded(0.0, 1.0))
    assert np.all(is_color(bars[row_of(1.4, padded(-0.5, 1.5)):row_of(0.6, padded(-0.5, 1.5)),
                                col], COLORS[5]))
    assert not np.any(is_color(bars, color_of(0)))


def test_strip_chart_ylim_from_zero_maps_zero_to_the_bottom_edge():
    values = np.array([4.9, 5.0, 5.1])  # a 0.2 s spread
    ylim = (0.0, 1.05 * 5.1)
    img = strip_chart({"a": values}, title="t", ylabel="y", ylim=ylim)
    xlim = (-0.5, 0.5)
    bar = img[row_of(5.0, ylim), col_of(-0.24, xlim):col_of(0.24, xlim)]
    assert np.all(is_color(bar, DARK))
    # The dots and box (4.9 .. 5.1) span about 20 of the 385 rows, not the whole axis.
    drawn = np.flatnonzero(np.any(is_color(img[:, col_of(-0.18, xlim):col_of(0.18, xlim)],
                                           color_of(0)), axis=1))
    assert drawn.min() >= row_of(5.1, ylim) - 3 and drawn.max() <= row_of(4.9, ylim) + 3
    # The tick of 0 sits on the bottom edge, with its label left of it.
    assert np.all(is_color(img[BOTTOM, LEFT - plots._TICK_LENGTH:LEFT], DARK))
    label = img[BOTTOM - 6:BOTTOM + 7, LEFT - 25:LEFT - plots._TICK_LENGTH - 1]
    assert np.any(label != BACKGROUND)
    # Values above the given ylim are clipped, not drawn over the title.
    clipped = strip_chart({"a": np.array([1.0, 20.0])}, title="", ylabel="", ylim=(0.0, 5.0))
    assert not np.any(is_color(clipped[:TOP], color_of(0)))


def test_range_with_zero_pads_the_data_and_zero():
    assert range_with_zero([np.array([1.0, 3.0])]) == pytest.approx(padded(0.0, 3.0))
    assert range_with_zero([np.array([-2.0, np.nan]), np.array([-1.0])]) == pytest.approx(
        padded(-2.0, 0.0))
    assert range_with_zero([np.array([-1.0, 2.0])]) == pytest.approx(padded(-1.0, 2.0))
    assert range_with_zero([]) == (-0.5, 0.5)  # zero alone widens to ± 0.5


def test_difference_chart_draws_each_interval_at_its_rows():
    values = {"a": (-0.5, -0.8, -0.2), "b": (0.3, 0.1, 0.6), "c": (1.0, 0.7, 1.2)}
    colors = {"a": COLORS[3], "b": COLORS[0], "c": COLORS[6]}
    img = difference_chart(values, title="t", ylabel="y", colors=colors)
    ylim, xlim = padded(-0.8, 1.2), (-0.5, 2.5)
    zero = row_of(0.0, ylim)
    for index, (name, (estimate, low, high)) in enumerate(values.items()):
        col, color = col_of(index, xlim), colors[name]
        top, bottom = row_of(high, ylim), row_of(low, ylim)
        assert np.all(is_color(img[top:bottom + 1, col], color))
        for empty in (img[TOP + 2:top - 3, col], img[bottom + 3:BOTTOM - 1, col]):
            assert np.all(is_color(empty, BACKGROUND) | is_color(empty, MUTED))  # zero line
        for row in (top, bottom):  # caps, ± 8 px
            assert np.all(is_color(img[row, col - 7:col + 8], color))
            assert not is_color(img[row, col + 11], color)
        # The dot of radius 5 at the estimate, wider than the 2-px bar.
        assert np.all(is_color(img[row_of(estimate, ylim), col - 3:col + 4], color))
    # The negative one lies wholly below the dashed zero line, the others above it.
    assert row_of(-0.2, ylim) > zero > row_of(0.1, ylim)
    assert np.any(is_color(img[zero, MIDDLE], MUTED))
    assert np.any(img[zero, MIDDLE] == BACKGROUND)


def test_difference_chart_keeps_zero_inside_and_notes_under_the_labels():
    values = {"a": (0.5, 0.4, 0.6), "b": (np.nan, np.nan, np.nan)}
    plain = difference_chart(values, title="t", ylabel="y")
    ylim = padded(0.0, 0.6)  # all positive: the range still reaches 0, plus padding
    zero = row_of(0.0, ylim)
    assert TOP < zero < BOTTOM and np.any(is_color(plain[zero, MIDDLE], MUTED))
    assert is_color(plain[row_of(0.5, ylim), col_of(0, (-0.5, 1.5))], color_of(0))
    # A NaN category draws nothing but its label (the zero line passes through).
    area = plain[TOP + 2:BOTTOM - 1, col_of(0.6, (-0.5, 1.5)):col_of(1.4, (-0.5, 1.5))]
    assert not np.any(is_color(area, color_of(1)))
    noted = difference_chart(values, title="t", ylabel="y", notes={"a": "n=4 (rough)"})
    changed = np.flatnonzero(np.any(plain != noted, axis=(1, 2)))
    assert changed.size > 0 and changed.min() > BOTTOM + 20
    assert np.flatnonzero(np.any(plain != noted, axis=(0, 2))).max() < col_of(0.5, (-0.5, 1.5))
    assert difference_chart({}, title="", ylabel="").shape == (500, 800, 3)
    with pytest.raises(ValueError):
        difference_chart({"a": (1.0, 2.0)}, title="t", ylabel="y")


def test_difference_chart_draws_the_pairs_pale_behind_the_summary():
    values = {"a": (1.0, 0.6, 1.4)}
    pairs = {"a": np.array([0.2, 1.0, 2.6, np.nan])}  # 2.6 lies beyond the interval
    img = difference_chart(values, title="t", ylabel="y", pairs=pairs, colors={"a": COLORS[0]})
    ylim, xlim = padded(0.0, 2.6), (-0.5, 0.5)  # the range holds the pairs too
    pale = plots.pale(COLORS[0])
    assert pale == tuple(round(255 * 0.6 + c * 0.4) for c in COLORS[0])
    # Each finite pair a pale dot at its row, jittered as the strip chart's dots are.
    for value, offset in zip([0.2, 1.0, 2.6], jitter_offsets(3)):
        assert is_color(img[row_of(value, ylim), col_of(offset, xlim)], pale), value
    # The estimate's dot on top: the pair at 1.0 sits under it (offset 0), in full colour.
    col = col_of(0, xlim)
    assert np.all(is_color(img[row_of(1.0, ylim), col - 3:col + 4], COLORS[0]))
    assert np.all(is_color(img[row_of(1.4, ylim):row_of(0.6, ylim) + 1, col], COLORS[0]))


def test_category_labels_share_one_size():
    # One long name needs a smaller size to fit its column; the short ones take it too.
    names = ["a", "c", "a_condition_with_a_long_name"]
    img = difference_chart({n: (0.5, 0.4, 0.6) for n in names}, title="", ylabel="",
                           size=(400, 300))
    left, _, right, bottom = plot_area((400, 300))
    labels = img[bottom + 8:bottom + 30]

    def glyph_height(column_range):
        rows = np.flatnonzero(np.any(np.any(labels[:, column_range] != BACKGROUND, axis=2),
                                     axis=1))
        return rows.max() - rows.min() + 1

    spacing = (right - left) / 3
    a = slice(int(left + 0.25 * spacing), int(left + 0.75 * spacing))
    b = slice(int(left + 1.25 * spacing), int(left + 1.75 * spacing))
    # "a" and "c" have no ascenders or descenders: one size, one height.
    assert glyph_height(a) == glyph_height(b)
    alone = difference_chart({"a": (0.5, 0.4, 0.6), "c": (0.5, 0.4, 0.6)}, title="",
                             ylabel="", size=(400, 300))
    spacing2 = (right - left) / 2
    a2 = slice(int(left + 0.25 * spacing2), int(left + 0.75 * spacing2))
    rows = np.flatnonzero(np.any(np.any(alone[bottom + 8:bottom + 30, a2] != BACKGROUND,
                                        axis=2), axis=1))
    assert glyph_height(a) < rows.max() - rows.min() + 1  # smaller than at the full size


def test_long_titles_and_y_labels_shrink_to_fit_the_image():
    ylabel = "condition - shared: stabilisation fraction (below 0: earlier), and then some"
    img = difference_chart({"a": (1.0, 0.5, 1.5)}, title="a title " * 12, ylabel=ylabel,
                           size=(800, 400))
    label_rows = np.flatnonzero(np.any(img[:, :30] != BACKGROUND, axis=(1, 2)))
    assert label_rows.min() > 0 and label_rows.max() < 399
    title_cols = np.flatnonzero(np.any(img[:TOP - 4] != BACKGROUND, axis=(0, 2)))
    assert title_cols.min() > 0 and title_cols.max() < 799


def test_written_files_round_trip(tmp_path):
    x = np.linspace(0.0, 1.0, 11)
    charts = {
        "band.png": lambda p: band_chart(x, {"a": np.vstack([x, x ** 2, np.sqrt(x)])},
                                         title="t", xlabel="x", ylabel="y", path=p),
        "strip.png": lambda p: strip_chart({"a": x, "b": x ** 2}, title="t", ylabel="y",
                                           notes={"a": "3/4"}, path=p),
        "errorbar.png": lambda p: errorbar_chart(x, {"a": (x, x - 0.1, x + 0.2)}, title="t",
                                                 xlabel="x", ylabel="y", path=p),
        "difference.png": lambda p: difference_chart({"a": (0.1, -0.1, 0.3)}, title="t",
                                                     ylabel="y", notes={"a": "n=3"}, path=p),
    }
    for name, draw in charts.items():
        path = tmp_path / name
        img = draw(path)
        np.testing.assert_array_equal(cv2.imread(str(path)), img)


def test_unwritable_path_raises_oserror_naming_it(tmp_path):
    path = tmp_path / "missing" / "chart.png"
    with pytest.raises(OSError, match=re.escape(str(path))):
        band_chart(np.arange(3.0), {"a": np.zeros((1, 3))}, title="t", xlabel="x",
                   ylabel="y", path=path)
    with pytest.raises(OSError, match=re.escape(str(path))):
        strip_chart({"a": np.zeros(3)}, title="t", ylabel="y", path=path)
    with pytest.raises(OSError, match=re.escape(str(path))):
        errorbar_chart(np.arange(3.0), {"a": (np.zeros(3),) * 3}, title="t", xlabel="x",
                       ylabel="y", path=path)
    with pytest.raises(OSError, match=re.escape(str(path))):
        difference_chart({"a": (0.0, 0.0, 0.0)}, title="t", ylabel="y", path=path)
    assert not path.parent.exists()
