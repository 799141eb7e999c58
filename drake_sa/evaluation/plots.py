"""Study figures drawn with OpenCV alone (numpy + cv2, no matplotlib), written as PNG.

Three chart types share one private :class:`_Axes` helper:

* :func:`band_chart` -- median line and 25-75 % band per series over a common x,
* :func:`strip_chart` -- one column per category: jittered dots, IQR box, median bar,
* :func:`errorbar_chart` -- estimates with lower/upper error bars per series over x.

Conventions: images are BGR ``np.uint8`` arrays of shape (H, W, 3) on a white background;
``size`` is (width, height) in pixels. The data area of every chart is the fixed rectangle
:func:`plot_area` returns, (left, top, right, bottom) in pixels (OpenCV's x = column right,
y = row down). The axis limits map linearly onto it: ``x_min -> left``, ``x_max -> right``,
``y_min -> bottom`` and ``y_max -> top`` (y upward), rounded to the nearest pixel, so a data
point (x, y) lands on column ``left + (right - left) * (x - x_min) / (x_max - x_min)`` and
row ``top + (bottom - top) * (y_max - y) / (y_max - y_min)``. Anything drawn outside the
data area (data beyond a given ``ylim``) is clipped.

Axis limits span the finite data (bands and error bars included) plus 5 % padding on each
side, unless ``ylim`` is given; a degenerate range (one value) is widened to ±0.5 and a range
with no finite data at all is [0, 1]. Ticks are 4 to 8 "nice" values (:func:`nice_ticks`).
Output is deterministic: the strip chart's jitter is a fixed low-discrepancy sequence.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from pathlib import Path

import cv2
import numpy as np

#: The series colour cycle (BGR): distinct hues, none grey, so a series is identifiable by
#: colour and never confused with the axes, text or the zero line.
COLORS: tuple[tuple[int, int, int], ...] = (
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
#: Background, text/frame, and muted (notes, zero line, legend border) colours (BGR).
BACKGROUND = (255, 255, 255)
DARK = (30, 30, 30)
MUTED = (128, 128, 128)
#: Opacity of the 25-75 % bands of :func:`band_chart`.
BAND_ALPHA = 0.25
#: The default image size, (width, height) in pixels.
DEFAULT_SIZE = (800, 500)

FONT = cv2.FONT_HERSHEY_SIMPLEX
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
_GOLDEN = 0.6180339887498949


def color_of(index: int) -> tuple[int, int, int]:
    """The BGR colour of series ``index`` (the :data:`COLORS` cycle repeats)."""
    return COLORS[index % len(COLORS)]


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
              color: tuple[int, int, int] = DARK, thickness: int = 1) -> None:
    """Draw ``text`` with its baseline's left end at ``org``."""
    cv2.putText(img, text, org, FONT, scale, color, thickness, cv2.LINE_AA)


def _put_vertical_text(img: np.ndarray, text: str, center: tuple[int, int], scale: float,
                       color: tuple[int, int, int] = DARK) -> None:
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


def _blend(img: np.ndarray, mask: np.ndarray, color: tuple[int, int, int],
           alpha: float) -> None:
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
        """Category ticks at x = 0, 1, ...: the name under each and its note (muted) below."""
        spacing = (self.right - self.left) / max(len(names), 1)
        for index, name in enumerate(names):
            col = self.px(index)
            cv2.line(self.img, (col, self.bottom), (col, self.bottom + _TICK_LENGTH), DARK, 1,
                     _HAIRLINE)
            baseline = self.bottom + _TICK_LENGTH + 5
            for text, color in ((name, DARK), ((notes or {}).get(name), MUTED)):
                if not text:
                    continue
                scale = _LABEL_SCALE
                while scale > 0.3 and _text_size(text, scale)[0] > spacing - 4:
                    scale -= 0.05
                width, height = _text_size(text, scale)
                baseline += height + 4
                _put_text(self.img, text, (col - width // 2, baseline), scale, color)

    def labels(self, title: str, xlabel: str, ylabel: str) -> None:
        """The title centred above the data area, the x label below it, the y label left."""
        center = (self.left + self.right) // 2
        if title:
            width, height = _text_size(title, _TITLE_SCALE)
            _put_text(self.img, title, (center - width // 2, (self.top + height) // 2),
                      _TITLE_SCALE)
        if xlabel:
            width, height = _text_size(xlabel, _LABEL_SCALE)
            _put_text(self.img, xlabel, (center - width // 2, self.size[1] - 12), _LABEL_SCALE)
        if ylabel:
            _put_vertical_text(self.img, ylabel, (16, (self.top + self.bottom) // 2),
                               _LABEL_SCALE)

    def legend(self, entries: Sequence[tuple[str, tuple[int, int, int], str]]) -> None:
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
               size: tuple[int, int] = (800, 500)) -> np.ndarray:
    """Median line and 25-75 % band per series.

    series[name] is (n_curves, len(x)); NaNs are ignored per column (nanpercentile); a column
    that is all NaN is skipped (the line and band break there). The legend shows
    "name (n=...)".

    A 1-D array counts as one curve; n counts the curves with at least one finite value.
    Columns whose x is not finite are skipped too. Series i is drawn in :func:`color_of` (i):
    the band as that colour at :data:`BAND_ALPHA` opacity (all bands first), then the median
    line (2 px, exact colour). The y range covers the bands; the x range covers ``x``.
    Returns the BGR image; writes it to ``path`` if given (OSError on failure).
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
        _blend(ax.img, mask, color_of(index), BAND_ALPHA)
    for index, (_, q50, _, valid, _) in enumerate(stats.values()):
        for start, stop in _runs(valid):
            line = ax.points(x[start:stop], q50[start:stop])
            if stop - start == 1:
                cv2.circle(ax.img, tuple(line[0, 0]), 2, color_of(index), -1, cv2.LINE_AA)
            else:
                cv2.polylines(ax.img, [line], False, color_of(index), 2, cv2.LINE_AA)

    ax.clip()
    ax.legend([(f"{name} (n={s[4]})", color_of(i), "band")
               for i, (name, s) in enumerate(stats.items())])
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
                notes: dict[str, str] | None = None, path: Path | None = None,
                size: tuple[int, int] = (800, 500)) -> np.ndarray:
    """One column per key (category axis, labels under the axis).

    Each value is a small dot with deterministic horizontal jitter, plus an IQR box outline
    and a thick median bar. Empty arrays draw just the label. notes[name] is an extra text
    line under the category label (e.g. "9/12 succeeded").

    Category i sits at x = i (x range [-0.5, n - 0.5]) in :func:`color_of` (i): dots of
    radius 3 at x = i + :func:`jitter_offsets`, the box outline (1 px) from the 25th to the
    75th percentile over i ± 0.2, and the median bar (3 px, :data:`DARK`) over i ± 0.25.
    Non-finite values are dropped. Returns the BGR image; writes it to ``path`` if given.
    """
    names = list(values)
    data = {}
    for name in names:
        array = np.asarray(values[name], dtype=float).ravel()
        data[name] = array[np.isfinite(array)]
    ax = _Axes(size, (-0.5, max(len(names), 1) - 0.5),
               _data_range(_finite_values(data.values())))

    for index, name in enumerate(names):
        points = data[name]
        if points.size == 0:
            continue
        color = color_of(index)
        for offset, value in zip(jitter_offsets(points.size), points):
            cv2.circle(ax.img, (ax.px(index + offset), ax.py(value)), 3, color, -1, cv2.LINE_AA)
        q25, q50, q75 = np.percentile(points, [25, 50, 75])
        cv2.rectangle(ax.img, (ax.px(index - _BOX_HALF_WIDTH), ax.py(q75)),
                      (ax.px(index + _BOX_HALF_WIDTH), ax.py(q25)), color, 1, _HAIRLINE)
        row = ax.py(q50)
        cv2.line(ax.img, (ax.px(index - _MEDIAN_HALF_WIDTH), row),
                 (ax.px(index + _MEDIAN_HALF_WIDTH), row), DARK, 3, cv2.LINE_AA)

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


def _dashed_hline(img: np.ndarray, row: int, x0: int, x1: int, color: tuple[int, int, int],
                  dash: int = 8, space: int = 6) -> None:
    """A dashed horizontal line on ``row`` from column x0 to x1."""
    for start in range(x0, x1 + 1, dash + space):
        cv2.line(img, (start, row), (min(start + dash - 1, x1), row), color, 1, _HAIRLINE)


def errorbar_chart(x: np.ndarray, series: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]], *,
                   title: str, xlabel: str, ylabel: str, zero_line: bool = True,
                   path: Path | None = None, size: tuple[int, int] = (800, 500)) -> np.ndarray:
    """Per series: (estimate, lower, upper) arrays over x, as markers with error bars.

    Markers are joined by lines, with vertical error bars with caps; a dashed horizontal line
    marks y = 0 when zero_line and 0 is in range. Series are slightly offset horizontally so
    bars don't overlap. NaN points are skipped.

    Series i is drawn in :func:`color_of` (i), shifted by :func:`_series_offsets` pixels:
    error bars (2 px, caps ±4 px) where x, estimate, lower and upper are all finite, lines
    (2 px) joining consecutive finite estimates (broken at a NaN), and dots of radius 4 at the
    estimates. The y range covers estimates and bars. Returns the BGR image; writes it to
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
    ax = _Axes(size, _data_range(x), _data_range(y_data))
    y0, y1 = ax.ylim
    if zero_line and y0 <= 0 <= y1:
        _dashed_hline(ax.img, ax.py(0.0), ax.left, ax.right, MUTED)

    columns = [ax.px(v) for v in x[finite_x]]
    offsets = _series_offsets(len(arrays), columns)
    for index, (est, lower, upper) in enumerate(arrays.values()):
        color, shift = color_of(index), offsets[index]
        for xv, value, lo, hi in zip(x, est, lower, upper):
            if not np.all(np.isfinite([xv, value, lo, hi])):
                continue
            col = ax.px(xv) + shift
            top, bottom = ax.py(max(lo, hi)), ax.py(min(lo, hi))
            cv2.line(ax.img, (col, top), (col, bottom), color, 2, cv2.LINE_AA)
            for row in (top, bottom):
                cv2.line(ax.img, (col - 4, row), (col + 4, row), color, 2, cv2.LINE_AA)
        valid = finite_x & np.isfinite(est)
        for start, stop in _runs(valid):
            line = ax.points(x[start:stop], est[start:stop]) + np.array([shift, 0], np.int32)
            if stop - start > 1:
                cv2.polylines(ax.img, [line], False, color, 2, cv2.LINE_AA)
            for point in line[:, 0]:
                cv2.circle(ax.img, tuple(int(v) for v in point), 4, color, -1, cv2.LINE_AA)

    ax.clip()
    ax.legend([(name, color_of(i), "marker") for i, name in enumerate(arrays)])
    ax.frame()
    ax.xticks()
    ax.yticks()
    ax.labels(title, xlabel, ylabel)
    return write_png(path, ax.img)
