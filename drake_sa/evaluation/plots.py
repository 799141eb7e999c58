"""Study figures drawn with OpenCV alone (numpy + cv2, no matplotlib), written as PNG.

Four chart types share one private :class:`_Axes` helper:

* :func:`band_chart` -- median line and 25-75 % band per series over a common x,
* :func:`strip_chart` -- one column per category: jittered dots, IQR box, median bar,
* :func:`errorbar_chart` -- estimates with lower/upper error bars per series over x,
* :func:`difference_chart` -- one column per category: an estimate and its interval against
  a dashed zero line.

Conventions: images are BGR ``np.uint8`` arrays of shape (H, W, 3) on a white background;
``size`` is (width, height) in pixels. The data area of every chart is the fixed rectangle
:func:`plot_area` returns, (left, top, right, bottom) in pixels (OpenCV's x = column right,
y = row down). The axis limits map linearly onto it: ``x_min -> left``, ``x_max -> right``,
``y_min -> bottom`` and ``y_max -> top`` (y upward), rounded to the nearest pixel, so a data
point (x, y) lands on column ``left + (right - left) * (x - x_min) / (x_max - x_min)`` and
row ``top + (bottom - top) * (y_max - y) / (y_max - y_min)``. Anything drawn outside the
data area (data beyond a given ``ylim``) is clipped.

Axis limits span the finite data (bands and error bars included) plus 5 % padding on each
side, unless ``ylim`` is given (the difference chart's y range always includes 0, see
:func:`range_with_zero`); a degenerate range (one value) is widened to ±0.5 and a range with
no finite data at all is [0, 1]. Ticks are 4 to 8 "nice" values (:func:`nice_ticks`).

Series (or categories) take :func:`color_of` their index, unless the optional ``colors``
mapping (name -> BGR) names theirs: a caller that keeps one colour per name keeps it across
charts whatever subset of names each one shows. Text is drawn with OpenCV's Hershey font,
which has ASCII only (write "-" for a minus sign); a title or y label too long for the image
is drawn smaller. Output is deterministic: the strip chart's jitter is a fixed low-discrepancy
sequence.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path

import cv2
import numpy as np

from drake_sa.common.text import FONT  # the one font of figures, videos and the legend

#: A BGR colour.
Color = tuple[int, int, int]
#: The series colour cycle (BGR): distinct hues, none grey, so a series is identifiable by
#: colour and never confused with the axes, text or the zero line.
COLORS: tuple[Color, ...] = (
    (180, 119, 31),   # blue
    (14, 127, 255),   # orange
    (44, 160, 44),    # green
    (40, 39, 214),    # red
    (189, 103, 148),  # purple
    (75, 86, 140),    # brown
    (194, 119, 227),  # pink
    (34, 189, 188),   # olive
    (207, 190, 23),   # cyan
)
#: Series that are no study condition keep off the conditions' colours (the first
#: len(CONDITIONS) of :data:`COLORS`, :func:`drake_sa.study.report.condition_color`): a
#: baseline model takes one of these (teal, black), a reference (chance, perfect calibration)
#: :data:`REFERENCE_COLOR`, and an ordered series (leads) :func:`sequential_colors`.
BASELINE_COLORS: tuple[Color, ...] = ((128, 128, 0), (0, 0, 0))
REFERENCE_COLOR: Color = (100, 100, 100)
#: Background, text/frame, and muted (notes, zero line, legend border) colours (BGR).
BACKGROUND = (255, 255, 255)
DARK = (30, 30, 30)
MUTED = (128, 128, 128)
#: Opacity of the 25-75 % bands of :func:`band_chart`.
BAND_ALPHA = 0.25
#: The default image size, (width, height) in pixels.
DEFAULT_SIZE = (800, 500)

#: Data lines, markers and text are anti-aliased (cv2.LINE_AA); 1-px lines along a pixel row
#: or column (frame, ticks, zero line, boxes) are drawn crisp, where anti-aliasing would only
#: smear them over two rows at reduced contrast.
_HAIRLINE = cv2.LINE_8
_TICK_SCALE = 0.45
_LABEL_SCALE = 0.5
_TITLE_SCALE = 0.6
_TICK_LENGTH = 5
#: Fixed margins (pixels) around the data area: room for the title, tick labels, axis labels
#: and (strip chart) a category label plus one note line.
_MARGIN_LEFT = 80
_MARGIN_RIGHT = 24
_MARGIN_TOP = 48
_MARGIN_BOTTOM = 66
#: Pixels are clamped this many image sizes beyond the image, to keep cv2 coordinates sane.
_PIXEL_CLAMP = 4
#: The strip chart's layout in category widths: dot jitter, box and median-bar half-widths.
_JITTER_WIDTH = 0.3
_BOX_HALF_WIDTH = 0.2
_MEDIAN_HALF_WIDTH = 0.25
#: The difference chart's interval caps (half-width, pixels) and estimate dot radius.
_DIFFERENCE_CAP = 8
_DIFFERENCE_DOT = 5
#: The weight of a series' colour over white in the dots of the pairs behind a summary.
PAIR_WEIGHT = 0.4
_GOLDEN = 0.6180339887498949


def color_of(index: int) -> Color:
    """The BGR colour of series ``index`` (the :data:`COLORS` cycle repeats)."""
    return COLORS[index % len(COLORS)]


def sequential_colors(count: int) -> list[Color]:
    """``count`` colours of an ordered series, dark to light along viridis (its pale yellow end
    left out, which does not show on white)."""
    levels = np.linspace(0.0, 0.8, max(count, 1))[:count]
    ramp = cv2.applyColorMap(np.round(255 * levels).astype(np.uint8)[None, :],
                             cv2.COLORMAP_VIRIDIS)[0]
    return [tuple(int(c) for c in bgr) for bgr in ramp]


def _series_colors(names: Iterable[str], colors: Mapping[str, Color] | None) -> list[Color]:
    """Each name's colour: ``colors[name]`` if given, else :func:`color_of` its index."""
    return [tuple((colors or {}).get(name, color_of(index))) for index, name in enumerate(names)]


def plot_area(size: tuple[int, int] = DEFAULT_SIZE) -> tuple[int, int, int, int]:
    """The data area (left, top, right, bottom) in pixels of an image of ``size`` = (W, H).

    The margins are fixed, so the area depends on the size only; the axis limits map onto it
    linearly (see the module docstring). Raises ValueError if the image is too small.
    """
    width, height = size
    left, top = _MARGIN_LEFT, _MARGIN_TOP
    right, bottom = width - 1 - _MARGIN_RIGHT, height - 1 - _MARGIN_BOTTOM
    if right - left < 10 or bottom - top < 10:
        raise ValueError(f"image size {size} is too small for a chart")
    return left, top, right, bottom


def nice_ticks(lo: float, hi: float, max_ticks: int = 8) -> np.ndarray:
    """Tick values in [lo, hi]: the multiples of the finest step with at most ``max_ticks``.

    Steps are m × 10^k with m in (1, 2, 2.5, 5). Consecutive steps differ by at most a factor
    2, so the chosen one gives at least max_ticks / 2 ticks (4 to 8 by default). Example:
    0..1 gives 0, 0.2, ..., 1; 0..100 gives 0, 20, ..., 100. An empty or non-finite range
    gives no ticks (a single finite value gives just that value).
    """
    if not (np.isfinite(lo) and np.isfinite(hi)):
        return np.empty(0)
    if hi < lo:
        lo, hi = hi, lo
    span = hi - lo
    if span == 0:
        return np.array([float(lo)])
    exponent = int(np.floor(np.log10(span / max_ticks)))
    for k in range(exponent - 1, exponent + 3):
        for mantissa in (1.0, 2.0, 2.5, 5.0):
            step = mantissa * 10.0 ** k
            first = int(np.ceil(lo / step - 1e-9))
            last = int(np.floor(hi / step + 1e-9))
            if last - first + 1 <= max_ticks:
                return np.array([float(f"{i * step:.12g}") + 0.0
                                 for i in range(first, last + 1)])
    return np.array([float(lo), float(hi)])  # Not reached: the last step is coarse enough.


def tick_labels(ticks: Sequence[float] | np.ndarray) -> list[str]:
    """Compact labels for tick values: "0", "0.25", "10"; exponent form ("1e+05", "2e-04")
    only when the largest magnitude is at least 1e5 or below 1e-3.

    All labels of an axis use the fewest digits that represent every tick exactly (to 1e-9
    relative), trailing zeros dropped.
    """
    values = [float(t) for t in ticks]
    if not values:
        return []
    largest = max(abs(v) for v in values)
    tolerance = 1e-9 * max(largest, 1e-300)
    if largest >= 1e5 or 0 < largest < 1e-3:
        digits = next((d for d in range(1, 16)
                       if all(abs(float(f"{v:.{d}g}") - v) <= tolerance for v in values)), 15)
        return [f"{v:.{digits}g}" for v in values]
    decimals = next((d for d in range(0, 13)
                     if all(abs(round(v, d) - v) <= tolerance for v in values)), 12)
    labels = []
    for v in values:
        text = f"{round(v, decimals) + 0.0:.{decimals}f}"
        if "." in text:
            text = text.rstrip("0").rstrip(".")
        labels.append("0" if text in ("-0", "") else text)
    return labels


def _finite_values(arrays: Iterable[np.ndarray]) -> np.ndarray:
    """All finite entries of ``arrays``, flattened into one float array."""
    parts = [np.asarray(a, dtype=float).ravel() for a in arrays]
    values = np.concatenate(parts) if parts else np.empty(0)
    return values[np.isfinite(values)]


def _data_range(values: np.ndarray, pad: float = 0.05) -> tuple[float, float]:
    """[min, max] of finite ``values`` padded by ``pad`` of the span on each side.

    One distinct value is widened to ±0.5 around it; no finite values give [0, 1].
    """
    values = np.asarray(values, dtype=float)
    values = values[np.isfinite(values)]
    if values.size == 0:
        return 0.0, 1.0
    lo, hi = float(values.min()), float(values.max())
    if hi - lo <= 1e-12 * max(abs(lo), abs(hi), 1.0):
        return lo - 0.5, hi + 0.5
    margin = pad * (hi - lo)
    return lo - margin, hi + margin


def range_with_zero(arrays: Iterable[np.ndarray]) -> tuple[float, float]:
    """The padded range (as for automatic limits) of the finite values of ``arrays`` and 0.

    For differences: the zero line is always inside the data area, and with all values on
    one side of 0 the padding still leaves it clear of the frame.
    """
    return _data_range(np.append(_finite_values(arrays), 0.0))


def _checked_limits(limits: tuple[float, float]) -> tuple[float, float]:
    """User-given axis limits, sorted; equal limits are widened to ±0.5."""
    lo, hi = float(limits[0]), float(limits[1])
    if not (np.isfinite(lo) and np.isfinite(hi)):
        raise ValueError(f"axis limits must be finite, got {limits}")
    lo, hi = min(lo, hi), max(lo, hi)
    if hi == lo:
        return lo - 0.5, hi + 0.5
    return lo, hi


def _text_size(text: str, scale: float) -> tuple[int, int]:
    """(width, height above the baseline) of ``text`` in pixels."""
    (width, height), _ = cv2.getTextSize(text, FONT, scale, 1)
    return width, height


def _put_text(img: np.ndarray, text: str, org: tuple[int, int], scale: float,
              color: Color = DARK, thickness: int = 1) -> None:
    """Draw ``text`` with its baseline's left end at ``org``."""
    cv2.putText(img, text, org, FONT, scale, color, thickness, cv2.LINE_AA)


def _fit_scale(text: str, scale: float, room: float, smallest: float = 0.3) -> float:
    """``scale`` reduced in steps of 0.05 (down to ``smallest``) until ``text`` fits ``room``
    pixels."""
    while scale > smallest and _text_size(text, scale)[0] > room:
        scale -= 0.05
    return scale


def _put_vertical_text(img: np.ndarray, text: str, center: tuple[int, int], scale: float,
                       color: Color = DARK) -> None:
    """Draw ``text`` rotated 90° counter-clockwise (reading upward), centred at ``center``."""
    width, height = _text_size(text, scale)
    patch = np.full((height + 10, width + 4, 3), BACKGROUND, np.uint8)
    _put_text(patch, text, (2, height + 3), scale, color)
    patch = cv2.rotate(patch, cv2.ROTATE_90_COUNTERCLOCKWISE)
    rows, cols = patch.shape[:2]
    y0, x0 = center[1] - rows // 2, center[0] - cols // 2
    ys, xs = max(y0, 0), max(x0, 0)
    ye, xe = min(y0 + rows, img.shape[0]), min(x0 + cols, img.shape[1])
    if ye <= ys or xe <= xs:
        return
    region = img[ys:ye, xs:xe]
    np.minimum(region, patch[ys - y0:ye - y0, xs - x0:xe - x0], out=region)


def _blend(img: np.ndarray, mask: np.ndarray, color: Color, alpha: float) -> None:
    """Paint ``color`` over ``img`` in place with opacity ``alpha`` × mask / 255."""
    weight = (mask.astype(np.float32) * (alpha / 255.0))[..., None]
    blended = img * (1.0 - weight) + np.asarray(color, np.float32) * weight
    img[:] = np.round(blended).astype(np.uint8)


def _runs(valid: np.ndarray) -> list[tuple[int, int]]:
    """The [start, stop) index ranges of the consecutive True entries of ``valid``."""
    padded = np.concatenate([[False], np.asarray(valid, bool), [False]])
    edges = np.flatnonzero(np.diff(padded.astype(np.int8)))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2])]


def write_png(path: Path | str | None, img: np.ndarray) -> np.ndarray:
    """Write ``img`` to ``path`` (if given) and return it; OSError naming the path on failure."""
    if path is not None:
        try:
            ok = cv2.imwrite(str(path), img)
        except cv2.error as error:
            raise OSError(f"could not write image to {path}: {error}") from error
        if not ok:
            raise OSError(f"could not write image to {path}")
    return img


class _Axes:
    """One chart's coordinate frame: data -> pixel mapping, frame, ticks, labels and legend.

    The data area is :func:`plot_area` of ``size``; ``xlim`` and ``ylim`` map linearly onto
    it (y upward). Typical use: draw data on :attr:`img` with :meth:`px`/:meth:`py`, then
    :meth:`clip` it to the data area, then draw the decorations on top.
    """

    def __init__(self, size: tuple[int, int], xlim: tuple[float, float],
                 ylim: tuple[float, float]) -> None:
        self.size = (int(size[0]), int(size[1]))
        self.left, self.top, self.right, self.bottom = plot_area(self.size)
        self.xlim = _checked_limits(xlim)
        self.ylim = _checked_limits(ylim)
        self.img = np.full((self.size[1], self.size[0], 3), BACKGROUND, np.uint8)

    def _clamp(self, value: float) -> int:
        limit = _PIXEL_CLAMP * max(self.size)
        return int(round(min(max(value, -limit), limit)))

    def px(self, x: float) -> int:
        """The pixel column of data x."""
        x0, x1 = self.xlim
        return self._clamp(self.left + (self.right - self.left) * (x - x0) / (x1 - x0))

    def py(self, y: float) -> int:
        """The pixel row of data y (rows grow downward, y upward)."""
        y0, y1 = self.ylim
        return self._clamp(self.top + (self.bottom - self.top) * (y1 - y) / (y1 - y0))

    def points(self, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
        """Pixel points (k, 1, 2) int32 of data points, as cv2.polylines/fillPoly want."""
        return np.array([[self.px(x), self.py(y)] for x, y in zip(xs, ys)],
                        np.int32).reshape(-1, 1, 2)

    def clip(self) -> None:
        """Blank everything outside the data area (data drawn beyond the limits)."""
        inside = self.img[self.top:self.bottom + 1, self.left:self.right + 1].copy()
        self.img[:] = BACKGROUND
        self.img[self.top:self.bottom + 1, self.left:self.right + 1] = inside

    def frame(self) -> None:
        """The rectangle around the data area."""
        cv2.rectangle(self.img, (self.left, self.top), (self.right, self.bottom), DARK, 1,
                      _HAIRLINE)

    def yticks(self) -> None:
        """Nice ticks with labels on the left edge."""
        ticks = nice_ticks(*self.ylim)
        for value, label in zip(ticks, tick_labels(ticks)):
            row = self.py(value)
            cv2.line(self.img, (self.left - _TICK_LENGTH, row), (self.left, row), DARK, 1,
                     _HAIRLINE)
            width, height = _text_size(label, _TICK_SCALE)
            _put_text(self.img, label, (self.left - _TICK_LENGTH - 4 - width, row + height // 2),
                      _TICK_SCALE)

    def xticks(self) -> None:
        """Nice ticks with labels under the bottom edge."""
        ticks = nice_ticks(*self.xlim)
        for value, label in zip(ticks, tick_labels(ticks)):
            col = self.px(value)
            cv2.line(self.img, (col, self.bottom), (col, self.bottom + _TICK_LENGTH), DARK, 1,
                     _HAIRLINE)
            width, height = _text_size(label, _TICK_SCALE)
            _put_text(self.img, label, (col - width // 2, self.bottom + _TICK_LENGTH + 5 + height),
                      _TICK_SCALE)

    def categories(self, names: Sequence[str], notes: dict[str, str] | None = None) -> None:
        """Category ticks at x = 0, 1, ...: the name under each and its note (muted) below,
        all at one size (the largest at which every one fits its column)."""
        spacing = (self.right - self.left) / max(len(names), 1)
        texts = [t for name in names for t in (name, (notes or {}).get(name)) if t]
        scale = min((_fit_scale(t, _LABEL_SCALE, spacing - 4) for t in texts),
                    default=_LABEL_SCALE)
        for index, name in enumerate(names):
            col = self.px(index)
            cv2.line(self.img, (col, self.bottom), (col, self.bottom + _TICK_LENGTH), DARK, 1,
                     _HAIRLINE)
            baseline = self.bottom + _TICK_LENGTH + 5
            for text, color in ((name, DARK), ((notes or {}).get(name), MUTED)):
                if not text:
                    continue
                width, height = _text_size(text, scale)
                baseline += height + 4
                _put_text(self.img, text, (col - width // 2, baseline), scale, color)

    def labels(self, title: str, xlabel: str, ylabel: str) -> None:
        """The title centred above the data area, the x label below it, the y label left."""
        center = (self.left + self.right) // 2
        if title:
            scale = _fit_scale(title, _TITLE_SCALE, self.size[0] - 8)
            width, height = _text_size(title, scale)
            _put_text(self.img, title, (center - width // 2, (self.top + height) // 2), scale)
        if xlabel:
            width, height = _text_size(xlabel, _LABEL_SCALE)
            _put_text(self.img, xlabel, (center - width // 2, self.size[1] - 12), _LABEL_SCALE)
        if ylabel:
            middle = (self.top + self.bottom) // 2
            room = 2 * min(middle, self.size[1] - middle) - 8
            _put_vertical_text(self.img, ylabel, (16, middle),
                               _fit_scale(ylabel, _LABEL_SCALE, room))

    def legend(self, entries: Sequence[tuple[str, Color, str]]) -> None:
        """A boxed legend in the data area's emptiest corner (fewest non-white pixels; ties
        prefer upper right, upper left, lower right, lower left).

        Each entry is (text, colour, swatch) with swatch "band" (band patch and line),
        "marker" (line through a dot) or "line".
        """
        if not entries:
            return
        line_height, pad, swatch = 20, 8, 28
        width = pad * 3 + swatch + max(_text_size(t, _TICK_SCALE)[0] for t, _, _ in entries)
        height = pad + line_height * len(entries)
        inset = 8
        corners = [(self.right - inset - width, self.top + inset),
                   (self.left + inset, self.top + inset),
                   (self.right - inset - width, self.bottom - inset - height),
                   (self.left + inset, self.bottom - inset - height)]

        def clutter(corner: tuple[int, int]) -> int:
            x, y = corner
            box = self.img[max(y, 0):max(y + height, 0), max(x, 0):max(x + width, 0)]
            return int(np.count_nonzero(np.any(box != BACKGROUND, axis=2)))

        x, y = min(corners, key=clutter)
        cv2.rectangle(self.img, (x, y), (x + width, y + height), BACKGROUND, -1)
        cv2.rectangle(self.img, (x, y), (x + width, y + height), MUTED, 1, _HAIRLINE)
        for index, (text, color, kind) in enumerate(entries):
            mid = y + pad // 2 + line_height * index + line_height // 2
            x0, x1 = x + pad, x + pad + swatch
            if kind == "band":
                mask = np.zeros(self.img.shape[:2], np.uint8)
                cv2.rectangle(mask, (x0, mid - 5), (x1, mid + 5), 255, -1)
                _blend(self.img, mask, color, BAND_ALPHA)
            cv2.line(self.img, (x0, mid), (x1, mid), color, 2, cv2.LINE_AA)
            if kind == "marker":
                cv2.circle(self.img, ((x0 + x1) // 2, mid), 4, color, -1, cv2.LINE_AA)
            _, text_height = _text_size(text, _TICK_SCALE)
            _put_text(self.img, text, (x1 + pad, mid + text_height // 2), _TICK_SCALE)


def _band_statistics(curves: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-column 25th, 50th and 75th percentiles ignoring NaNs; NaN where a column has none."""
    quartiles = np.full((3, curves.shape[1]), np.nan)
    has_data = np.any(np.isfinite(curves), axis=0)
    if np.any(has_data):
        data = np.where(np.isfinite(curves[:, has_data]), curves[:, has_data], np.nan)
        quartiles[:, has_data] = np.nanpercentile(data, [25, 50, 75], axis=0)
    return quartiles[0], quartiles[1], quartiles[2]


def band_chart(x: np.ndarray, series: dict[str, np.ndarray], *, title: str, xlabel: str,
               ylabel: str, ylim: tuple[float, float] | None = None, path: Path | None = None,
               size: tuple[int, int] = DEFAULT_SIZE,
               colors: Mapping[str, Color] | None = None) -> np.ndarray:
    """Median line and 25-75 % band per series.

    series[name] is (n_curves, len(x)); NaNs are ignored per column (nanpercentile); a column
    that is all NaN is skipped (the line and band break there). The legend shows
    "name (n=...)".

    A 1-D array counts as one curve; n counts the curves with at least one finite value.
    Columns whose x is not finite are skipped too. Series i is drawn in :func:`color_of` (i)
    (or ``colors[name]``): the band as that colour at :data:`BAND_ALPHA` opacity (all bands
    first), then the median line (2 px, exact colour). The y range covers the bands unless
    ``ylim`` is given; the x range covers ``x``. Returns the BGR image; writes it to ``path``
    if given (OSError on failure).
    """
    x = np.asarray(x, dtype=float).ravel()
    stats = {}
    for name, curves in series.items():
        curves = np.atleast_2d(np.asarray(curves, dtype=float))
        if curves.ndim != 2 or curves.shape[1] != x.size:
            raise ValueError(f"series {name!r} has shape {curves.shape}, expected "
                             f"(n_curves, {x.size})")
        q25, q50, q75 = _band_statistics(curves)
        valid = np.isfinite(x) & np.isfinite(q50)
        count = int(np.count_nonzero(np.any(np.isfinite(curves), axis=1)))
        stats[name] = (q25, q50, q75, valid, count)

    y_range = ylim if ylim is not None else _data_range(
        _finite_values(s[i][s[3]] for s in stats.values() for i in range(3)))
    ax = _Axes(size, _data_range(x), y_range)
    palette = _series_colors(stats, colors)

    for index, (q25, _, q75, valid, _) in enumerate(stats.values()):
        mask = np.zeros(ax.img.shape[:2], np.uint8)
        for start, stop in _runs(valid):
            xs = x[start:stop]
            upper = ax.points(xs, q75[start:stop])
            lower = ax.points(xs[::-1], q25[start:stop][::-1])
            if stop - start == 1:
                cv2.line(mask, tuple(upper[0, 0]), tuple(lower[0, 0]), 255, 2, cv2.LINE_AA)
            else:
                cv2.fillPoly(mask, [np.concatenate([upper, lower])], 255, cv2.LINE_AA)
        _blend(ax.img, mask, palette[index], BAND_ALPHA)
    for index, (_, q50, _, valid, _) in enumerate(stats.values()):
        for start, stop in _runs(valid):
            line = ax.points(x[start:stop], q50[start:stop])
            if stop - start == 1:
                cv2.circle(ax.img, tuple(line[0, 0]), 2, palette[index], -1, cv2.LINE_AA)
            else:
                cv2.polylines(ax.img, [line], False, palette[index], 2, cv2.LINE_AA)

    ax.clip()
    ax.legend([(f"{name} (n={s[4]})", color, "band")
               for (name, s), color in zip(stats.items(), palette)])
    ax.frame()
    ax.xticks()
    ax.yticks()
    ax.labels(title, xlabel, ylabel)
    return write_png(path, ax.img)


def jitter_offsets(count: int, width: float = _JITTER_WIDTH) -> np.ndarray:
    """Deterministic horizontal offsets in [-width/2, width/2) for ``count`` strip-chart dots.

    Offset i is (frac(i · φ) − 0.5) · width with φ the golden ratio's fractional part: a
    low-discrepancy sequence, evenly spread whatever the count, and the same on every run.
    """
    return (np.mod(np.arange(count) * _GOLDEN, 1.0) - 0.5) * width


def strip_chart(values: dict[str, np.ndarray], *, title: str, ylabel: str,
                notes: dict[str, str] | None = None, ylim: tuple[float, float] | None = None,
                path: Path | None = None, size: tuple[int, int] = DEFAULT_SIZE,
                colors: Mapping[str, Color] | None = None) -> np.ndarray:
    """One column per key (category axis, labels under the axis).

    Each value is a small dot with deterministic horizontal jitter, plus an IQR box outline
    and a thick median bar. Empty arrays draw just the label. notes[name] is an extra text
    line under the category label (e.g. "9/12 succeeded").

    Category i sits at x = i (x range [-0.5, n - 0.5]) in :func:`color_of` (i) (or
    ``colors[name]``): dots of radius 3 at x = i + :func:`jitter_offsets`, the box outline
    (1 px) from the 25th to the 75th percentile over i ± 0.2, and the median bar (3 px,
    :data:`DARK`) over i ± 0.25.
    Non-finite values are dropped. The y range covers the values unless ``ylim`` is given
    (e.g. from 0, so that small differences do not look large). Returns the BGR image; writes
    it to ``path`` if given.
    """
    names = list(values)
    data = {}
    for name in names:
        array = np.asarray(values[name], dtype=float).ravel()
        data[name] = array[np.isfinite(array)]
    y_range = ylim if ylim is not None else _data_range(_finite_values(data.values()))
    ax = _Axes(size, (-0.5, max(len(names), 1) - 0.5), y_range)

    for index, (name, color) in enumerate(zip(names, _series_colors(names, colors))):
        points = data[name]
        if points.size == 0:
            continue
        for offset, value in zip(jitter_offsets(points.size), points):
            cv2.circle(ax.img, (ax.px(index + offset), ax.py(value)), 3, color, -1, cv2.LINE_AA)
        q25, q50, q75 = np.percentile(points, [25, 50, 75])
        cv2.rectangle(ax.img, (ax.px(index - _BOX_HALF_WIDTH), ax.py(q75)),
                      (ax.px(index + _BOX_HALF_WIDTH), ax.py(q25)), color, 1, _HAIRLINE)
        row = ax.py(q50)
        cv2.line(ax.img, (ax.px(index - _MEDIAN_HALF_WIDTH), row),
                 (ax.px(index + _MEDIAN_HALF_WIDTH), row), DARK, 3, cv2.LINE_AA)

    return _finish_category_chart(ax, names, notes, title, ylabel, path)



def _finish_category_chart(ax: _Axes, names: Sequence[str], notes: dict[str, str] | None,
                           title: str, ylabel: str, path: Path | str | None) -> np.ndarray:
    """The decorations of a chart with one column per category, then the PNG."""
    ax.clip()
    ax.frame()
    ax.categories(names, notes)
    ax.yticks()
    ax.labels(title, "", ylabel)
    return write_png(path, ax.img)


def _series_offsets(count: int, x_pixels: Sequence[int]) -> list[int]:
    """Horizontal pixel offsets of ``count`` series so their error bars don't overlap.

    Series k is shifted by (k − (count − 1)/2) · gap, gap = min(8, 0.6 × the smallest
    spacing between distinct x columns / count) pixels; one series is not shifted.
    """
    columns = np.unique(np.asarray(x_pixels, dtype=float))
    spacing = float(np.min(np.diff(columns))) if columns.size > 1 else 80.0
    gap = min(8.0, 0.6 * spacing / max(count, 1))
    return [int(round((k - (count - 1) / 2) * gap)) for k in range(count)]


def _dashed_hline(img: np.ndarray, row: int, x0: int, x1: int, color: Color,
                  dash: int = 8, space: int = 6) -> None:
    """A dashed horizontal line on ``row`` from column x0 to x1."""
    for start in range(x0, x1 + 1, dash + space):
        cv2.line(img, (start, row), (min(start + dash - 1, x1), row), color, 1, _HAIRLINE)


def _error_bar(img: np.ndarray, col: int, top: int, bottom: int, color: Color,
               cap: int) -> None:
    """A vertical bar (2 px) on column ``col`` from row ``top`` to ``bottom``, caps ± ``cap``."""
    cv2.line(img, (col, top), (col, bottom), color, 2, cv2.LINE_AA)
    for row in (top, bottom):
        cv2.line(img, (col - cap, row), (col + cap, row), color, 2, cv2.LINE_AA)


def errorbar_chart(x: np.ndarray,
                   series: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]], *,
                   title: str, xlabel: str, ylabel: str, zero_line: bool = True,
                   ylim: tuple[float, float] | None = None, path: Path | None = None,
                   size: tuple[int, int] = DEFAULT_SIZE,
                   colors: Mapping[str, Color] | None = None) -> np.ndarray:
    """Per series: (estimate, lower, upper) arrays over x, as markers with error bars.

    Markers are joined by lines, with vertical error bars with caps; a dashed horizontal line
    marks y = 0 when zero_line and 0 is in range. Series are slightly offset horizontally so
    bars don't overlap. NaN points are skipped.

    Series i is drawn in :func:`color_of` (i) (or ``colors[name]``), shifted by
    :func:`_series_offsets` pixels: error bars (2 px, caps ±4 px) where x, estimate, lower
    and upper are all finite, lines (2 px) joining consecutive finite estimates (broken at a
    NaN), and dots of radius 4 at the estimates. The y range covers estimates and bars unless
    ``ylim`` is given (e.g. :func:`range_with_zero`). Returns the BGR image; writes it to
    ``path`` if given.
    """
    x = np.asarray(x, dtype=float).ravel()
    arrays = {}
    for name, triple in series.items():
        if len(triple) != 3:
            raise ValueError(f"series {name!r} must be (estimate, lower, upper)")
        est, lower, upper = (np.asarray(a, dtype=float).ravel() for a in triple)
        if not est.size == lower.size == upper.size == x.size:
            raise ValueError(f"series {name!r} arrays must each have len(x) = {x.size} values")
        arrays[name] = (est, lower, upper)

    finite_x = np.isfinite(x)
    y_data = _finite_values(a[finite_x] for triple in arrays.values() for a in triple)
    ax = _Axes(size, _data_range(x), ylim if ylim is not None else _data_range(y_data))
    y0, y1 = ax.ylim
    if zero_line and y0 <= 0 <= y1:
        _dashed_hline(ax.img, ax.py(0.0), ax.left, ax.right, MUTED)

    columns = [ax.px(v) for v in x[finite_x]]
    offsets = _series_offsets(len(arrays), columns)
    palette = _series_colors(arrays, colors)
    for (est, lower, upper), color, shift in zip(arrays.values(), palette, offsets):
        for xv, value, lo, hi in zip(x, est, lower, upper):
            if not np.all(np.isfinite([xv, value, lo, hi])):
                continue
            _error_bar(ax.img, ax.px(xv) + shift, ax.py(max(lo, hi)), ax.py(min(lo, hi)),
                       color, 4)
        valid = finite_x & np.isfinite(est)
        for start, stop in _runs(valid):
            line = ax.points(x[start:stop], est[start:stop]) + np.array([shift, 0], np.int32)
            if stop - start > 1:
                cv2.polylines(ax.img, [line], False, color, 2, cv2.LINE_AA)
            for point in line[:, 0]:
                cv2.circle(ax.img, tuple(int(v) for v in point), 4, color, -1, cv2.LINE_AA)

    ax.clip()
    ax.legend([(name, color, "marker") for name, color in zip(arrays, palette)])
    ax.frame()
    ax.xticks()
    ax.yticks()
    ax.labels(title, xlabel, ylabel)
    return write_png(path, ax.img)


def pale(color: Color, weight: float = PAIR_WEIGHT) -> Color:
    """``color`` at ``weight`` over the white background: a lighter tint of the same hue."""
    return tuple(round(255 * (1.0 - weight) + c * weight) for c in color)


def difference_chart(values: dict[str, tuple[float, float, float]], *, title: str,
                     ylabel: str, notes: dict[str, str] | None = None,
                     pairs: Mapping[str, np.ndarray] | None = None,
                     path: Path | None = None, size: tuple[int, int] = DEFAULT_SIZE,
                     colors: Mapping[str, Color] | None = None) -> np.ndarray:
    """One column per key: values[name] = (estimate, low, high), e.g. a mean paired difference
    and its 95 % interval, against a dashed zero line; pairs[name], where given, the
    differences it summarises, one dot each behind it.

    Category i sits at x = i (x range [-0.5, n - 0.5], labels under the axis, notes[name] as
    an extra muted line under its label) in :func:`color_of` (i) (or ``colors[name]``): each
    finite pair a dot of radius 3 at x = i + :func:`jitter_offsets` in :func:`pale` of the
    colour (drawn first, so the summary stays on top), the interval as a vertical bar (2 px,
    caps ±8 px) from low to high where both are finite, and a dot of radius 5 at the estimate
    where it is finite. The y range is :func:`range_with_zero` of the estimates, intervals and
    pairs, so the zero line (dashed, :data:`MUTED`, drawn under the data) is always in the data
    area. Returns the BGR image; writes it to ``path`` if given.
    """
    names = list(values)
    triples = {}
    for name in names:
        if len(values[name]) != 3:
            raise ValueError(f"category {name!r} must be (estimate, low, high)")
        triples[name] = tuple(float(v) for v in values[name])
    points = {}
    for name in names:
        array = np.asarray((pairs or {}).get(name, []), dtype=float).ravel()
        points[name] = array[np.isfinite(array)]
    ax = _Axes(size, (-0.5, max(len(names), 1) - 0.5),
               range_with_zero([np.array(t) for t in triples.values()] + list(points.values())))
    _dashed_hline(ax.img, ax.py(0.0), ax.left, ax.right, MUTED)

    palette = _series_colors(names, colors)
    for index, (name, color) in enumerate(zip(names, palette)):
        for offset, value in zip(jitter_offsets(points[name].size), points[name]):
            cv2.circle(ax.img, (ax.px(index + offset), ax.py(value)), 3, pale(color), -1,
                       cv2.LINE_AA)
    for index, (name, color) in enumerate(zip(names, palette)):
        estimate, low, high = triples[name]
        col = ax.px(index)
        if np.isfinite(low) and np.isfinite(high):
            _error_bar(ax.img, col, ax.py(max(low, high)), ax.py(min(low, high)), color,
                       _DIFFERENCE_CAP)
        if np.isfinite(estimate):
            cv2.circle(ax.img, (col, ax.py(estimate)), _DIFFERENCE_DOT, color, -1, cv2.LINE_AA)

    return _finish_category_chart(ax, names, notes, title, ylabel, path)
