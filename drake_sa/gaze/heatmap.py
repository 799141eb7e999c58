"""The gaze heat map of the paper's Figure 2, drawn over the world-camera image (numpy + OpenCV).

The paper shows p(g | gaze) as a heat map over the first-person image, bright around the
objects the gaze makes likely. Here the field is built from the goal distribution the system
already computed (per frame or smoothed; the caller chooses): one Gaussian blob of radius σ
around each visible object's image centre, as tall as that object's probability.

Conventions: pixels are OpenCV's (x = column right, y = row down, the top-left pixel's centre
at (0, 0)), as in :mod:`drake_sa.gaze.systems.gaze_camera`. Images are RGB (the channel order of
Drake's ``ImageRgba8U``), never BGR; only :class:`~drake_sa.viz.systems.gaze_heatmap_recorder.
GazeHeatmapRecorder` converts to BGR, for ``cv2.VideoWriter``.
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

from drake_sa.common.confidence import DEFAULT_MIN_CONFIDENCE
from drake_sa.common.text import outlined_text, text_size

#: Below this field value the image is left exactly as it was; the colour fades in over
#: [OVERLAY_THRESHOLD, 2·OVERLAY_THRESHOLD] so blobs have no hard rim.
OVERLAY_THRESHOLD = 0.02
#: The gaze marker: a crosshair in a circle, in RGB. Green when the sample is trusted, a
#: hollow grey circle when its confidence is below the threshold.
GAZE_COLOR = (40, 255, 40)
LOW_CONFIDENCE_COLOR = (160, 160, 160)
OUTLINE_COLOR = (0, 0, 0)
LABEL_COLOR = (255, 255, 255)
#: The ring around the user's true goal.
GOAL_COLOR = (255, 220, 0)
#: The largest grid step (pixels) the field is computed on before it is resized.
_MAX_DOWNSAMPLE = 8


def auto_downsample(sigma_px: float) -> int:
    """The grid step for a blob of radius ``sigma_px``: about σ/4, in [1, 8].

    Four grid cells per σ keep the bilinear resize within 0.02 of the exact field (the worst
    is where two blobs' maximum switches; a lone blob's peak is 1.5% low): five colour-map
    levels out of 256, invisible in the overlay.
    """
    if not np.isfinite(sigma_px):
        return 1
    return int(min(max(sigma_px // 4, 1), _MAX_DOWNSAMPLE))


def goal_probability_heatmap(shape: tuple[int, int], centres: np.ndarray, visible: np.ndarray,
                             probabilities: np.ndarray, sigma_px: float,
                             downsample: int | None = None) -> np.ndarray:
    """The heat-map field (H, W) float32 in [0, 1] for a goal distribution over G objects.

    field(x) = max_i p_i · exp(−‖x − c_i‖² / (2σ²)) over the objects i that are visible (> 0.5)
    and have a finite centre c_i and a finite probability p_i (clipped to [0, 1]).

    Choices: the field is in absolute probability units, not rescaled per frame, so a colour
    means the same probability in every frame of a video (an object at p = 0.3 is never drawn
    as hot as one at p = 1, and a uniform belief over five objects shows five lukewarm blobs);
    it is 1 only where an object has p = 1. Blobs combine by their maximum rather than their
    sum, so each object's peak shows exactly its own probability (two nearby objects at 0.5 do
    not merge into a spot of 1 between them) and the field never exceeds 1, whatever the
    probabilities sum to. Probabilities are shown as given: the invisible objects' share is not
    redistributed to the visible ones. No visible object, or all probabilities 0, gives zeros.

    ``centres`` is (G, 2) or the flat 2G port vector. The Gaussian is separable, so each blob
    is the outer product of a row and a column profile (no 2D exp); it is computed on a grid
    ``downsample`` times coarser (default :func:`auto_downsample` of σ, within 0.02 of the
    exact field) and resized bilinearly, the grid's samples placed where ``cv2.resize`` expects them
    so no half-pixel shift creeps in. Under 1 ms for 640×480 and σ = 24 px here.
    """
    height, width = int(shape[0]), int(shape[1])
    if height <= 0 or width <= 0:
        raise ValueError(f"goal_probability_heatmap: shape must be positive, got {shape}")
    if not sigma_px > 0:
        raise ValueError(f"goal_probability_heatmap: sigma_px must be positive, got {sigma_px}")
    centres = np.asarray(centres, dtype=float).reshape(-1, 2)
    visible = np.asarray(visible, dtype=float).reshape(-1)
    p = np.asarray(probabilities, dtype=float).reshape(-1)
    if not len(centres) == len(visible) == len(p):
        raise ValueError(f"goal_probability_heatmap: {len(centres)} centres, {len(visible)} "
                         f"visibilities and {len(p)} probabilities")
    p = np.clip(np.nan_to_num(p, nan=0.0), 0.0, 1.0)
    # NaN > 0.5 is False, so a NaN visibility counts as not visible.
    shown = (visible > 0.5) & np.all(np.isfinite(centres), axis=1) & (p > 0.0)
    if not np.any(shown):
        return np.zeros((height, width), dtype=np.float32)

    step = auto_downsample(sigma_px) if downsample is None else int(downsample)
    if step < 1:
        raise ValueError(f"goal_probability_heatmap: downsample must be >= 1, got {downsample}")
    if step == 1:
        xs, ys = np.arange(width, dtype=float), np.arange(height, dtype=float)
    else:
        # A coarse grid one cell wider than the image on every side, so the bilinear resize
        # never clamps at the border: cv2.resize maps output pixel x' to input (x' + 0.5)/step
        # − 0.5, and image pixel x is output pixel x' = x + step of the padded resize.
        small_w, small_h = -(-width // step) + 2, -(-height // step) + 2
        xs = (np.arange(small_w) + 0.5) * step - 0.5 - step
        ys = (np.arange(small_h) + 0.5) * step - 0.5 - step
    c, q = centres[shown], p[shown]
    inv = -0.5 / float(sigma_px) ** 2
    # (n, W') and (n, H') 1D profiles; the row profile carries the blob's height.
    gx = np.exp(inv * (xs[None, :] - c[:, :1]) ** 2)
    gy = q[:, None] * np.exp(inv * (ys[None, :] - c[:, 1:]) ** 2)
    small = np.max(gy[:, :, None] * gx[:, None, :], axis=0).astype(np.float32)
    if step == 1:
        field = small
    else:
        big = cv2.resize(small, (small_w * step, small_h * step),
                         interpolation=cv2.INTER_LINEAR)
        field = np.ascontiguousarray(big[step:step + height, step:step + width])
    return np.clip(field, 0.0, 1.0, out=field)


def overlay_heatmap(rgb: np.ndarray, field: np.ndarray, alpha: float = 0.5,
                    colormap: int = cv2.COLORMAP_JET,
                    threshold: float = OVERLAY_THRESHOLD) -> np.ndarray:
    """The field's colour map blended over the image: a new (H, W, 3) uint8 image, **RGB**.

    ``rgb`` is (H, W, 3) RGB or (H, W, 4) RGBA (the alpha is dropped), uint8. The field
    (H, W), in [0, 1] (clipped), picks colours from the OpenCV ``colormap`` (0 → its first
    entry, 1 → its last; JET: blue to red). The blend weight is 0 where the field is below
    ``threshold`` (those pixels keep exactly the image's values), rises linearly to ``alpha``
    at 2·``threshold`` and stays there. About 3 ms for 640×480 here (``cv2.blendLinear``; a
    numpy blend was twice as slow).
    """
    rgb = np.asarray(rgb)
    if rgb.dtype != np.uint8 or rgb.ndim != 3 or rgb.shape[2] not in (3, 4):
        raise ValueError(f"overlay_heatmap: want an (H, W, 3|4) uint8 image, got "
                         f"{rgb.shape} {rgb.dtype}")
    field = np.asarray(field, dtype=np.float32)
    if field.shape != rgb.shape[:2]:
        raise ValueError(f"overlay_heatmap: field {field.shape} does not match image "
                         f"{rgb.shape[:2]}")
    if not 0.0 <= alpha <= 1.0 or not threshold > 0:
        raise ValueError("overlay_heatmap: alpha must be in [0, 1] and threshold positive")
    image = np.ascontiguousarray(rgb[:, :, :3])
    field = np.clip(np.nan_to_num(field, nan=0.0), 0.0, 1.0)
    weight = np.clip((field - threshold) * (alpha / threshold), 0.0, alpha).astype(np.float32)
    colours = cv2.applyColorMap(cv2.convertScaleAbs(field, alpha=255.0), colormap)
    cv2.cvtColor(colours, cv2.COLOR_BGR2RGB, dst=colours)
    # (w1·image + w2·colours) / (w1 + w2) per pixel, with w1 + w2 = 1: at weight 0 it gives the
    # image back exactly (OpenCV's 1e-5 guard in the divisor rounds away).
    return cv2.blendLinear(image, colours, 1.0 - weight, weight)


def _point(xy: np.ndarray) -> tuple[int, int]:
    return int(round(float(xy[0]))), int(round(float(xy[1])))


def _inside(xy: np.ndarray, frame: np.ndarray, margin: int) -> bool:
    """Whether a finite point is close enough to the image to draw (cv2 wants int32 coords)."""
    h, w = frame.shape[:2]
    return bool(np.all(np.isfinite(xy)) and -margin <= xy[0] <= w + margin
                and -margin <= xy[1] <= h + margin)


def draw_gaze(frame: np.ndarray, gaze_xy: np.ndarray, confidence: float,
              min_confidence: float = DEFAULT_MIN_CONFIDENCE, radius: int = 12) -> np.ndarray:
    """Draws the gaze marker on ``frame`` (H, W, 3) uint8 RGB in place, and returns it.

    A trusted sample (confidence >= ``min_confidence``) is a green circle of ``radius`` px with
    a crosshair, outlined in black so it shows on any background. A low-confidence sample
    (below it, or NaN) is a thin hollow grey circle only. A NaN (or far off-image) gaze point
    draws nothing.
    """
    xy = np.asarray(gaze_xy, dtype=float).reshape(-1)[:2]
    if not _inside(xy, frame, 4 * radius):
        return frame
    centre = _point(xy)
    if np.isfinite(confidence) and confidence >= min_confidence:
        arm = radius + radius // 2
        for colour, thickness in ((OUTLINE_COLOR, 4), (GAZE_COLOR, 2)):
            cv2.circle(frame, centre, radius, colour, thickness, cv2.LINE_AA)
            x, y = centre
            cv2.line(frame, (x - arm, y), (x + arm, y), colour, thickness, cv2.LINE_AA)
            cv2.line(frame, (x, y - arm), (x, y + arm), colour, thickness, cv2.LINE_AA)
    else:
        cv2.circle(frame, centre, radius, LOW_CONFIDENCE_COLOR, 2, cv2.LINE_AA)
    return frame


def label_positions(centres: np.ndarray, visible: np.ndarray, true_goal: int | None = None,
                    goal_xy: np.ndarray | None = None) -> np.ndarray:
    """Where each object's label goes (G, 2), NaN for none: the visible objects' centres, and
    the true goal at ``goal_xy`` (e.g. its projection through the camera's pose) when it is
    not visible itself: hidden behind the arm, it keeps its ring and label."""
    centres = np.asarray(centres, dtype=float).reshape(-1, 2)
    shown = np.asarray(visible, dtype=float).reshape(-1) > 0.5
    positions = np.where(shown[:, None], centres, np.nan)
    if true_goal is not None and goal_xy is not None and not shown[true_goal]:
        positions[true_goal] = np.asarray(goal_xy, dtype=float).reshape(-1)[:2]
    return positions


def draw_labels(frame: np.ndarray, centres: np.ndarray, visible: np.ndarray,
                probabilities: np.ndarray, names: Sequence[str] | None = None,
                font_scale: float = 0.45, true_goal: int | None = None,
                goal_xy: np.ndarray | None = None) -> np.ndarray:
    """Writes "name 0.62" beside each visible object's centre on ``frame`` (RGB) in place.

    A small dot marks the centre; the text (white on a black outline) sits above-right of it.
    The user's true goal (index ``true_goal``) gets a yellow ring and "(goal)" after its name;
    when it is not visible (the arm in front of its markers) it keeps both at ``goal_xy``
    where given (:func:`label_positions`). Other objects that are not visible or have no
    finite centre get nothing; a NaN probability is written as "nan". ``names`` default to
    the indices.
    """
    positions = label_positions(centres, visible, true_goal, goal_xy)
    p = np.asarray(probabilities, dtype=float).reshape(-1)
    names = [str(i) for i in range(len(positions))] if names is None else list(names)
    for i, c in enumerate(positions):
        if not _inside(c, frame, 0):
            continue
        x, y = _point(c)
        cv2.circle(frame, (x, y), 3, OUTLINE_COLOR, -1, cv2.LINE_AA)
        cv2.circle(frame, (x, y), 2, LABEL_COLOR, -1, cv2.LINE_AA)
        text = f"{names[i]} {p[i]:.2f}"
        if i == true_goal:
            for colour, thickness in ((OUTLINE_COLOR, 4), (GOAL_COLOR, 2)):
                cv2.circle(frame, (x, y), 18, colour, thickness, cv2.LINE_AA)
            text = f"{names[i]} (goal) {p[i]:.2f}"
        _outlined_text(frame, text, (x + 6, y - 6), font_scale)
    return frame


def draw_colour_scale(frame: np.ndarray, title: str, colormap: int = cv2.COLORMAP_JET,
                      alpha: float = 0.5) -> np.ndarray:
    """The heat map's key on ``frame`` (RGB) in place: a vertical bar at the right edge from 0
    (bottom) to 1 (top), in the colours the overlay blends at ``alpha`` over mid grey, with
    the ticks 0, 0.5, 1 and ``title`` (what the colours are a probability of) above it."""
    h, w = frame.shape[:2]
    scale = max(min(h, w) / 480.0, 0.5)
    bar_h, bar_w = int(0.45 * h), max(int(14 * scale), 6)
    x1, y0 = w - int(48 * scale), int(0.2 * h)
    x0, y1 = x1 - bar_w, y0 + bar_h
    levels = np.linspace(1.0, 0.0, bar_h, dtype=np.float32)[:, None]
    colours = cv2.applyColorMap(cv2.convertScaleAbs(np.repeat(levels, bar_w, axis=1),
                                                    alpha=255.0), colormap)[:, :, ::-1]
    grey = np.full_like(colours, 128)
    frame[y0:y1, x0:x1] = (alpha * colours + (1.0 - alpha) * grey).astype(np.uint8)
    cv2.rectangle(frame, (x0 - 1, y0 - 1), (x1, y1), OUTLINE_COLOR, 1)
    font = 0.4 * scale
    for value, y in ((1.0, y0), (0.5, (y0 + y1) // 2), (0.0, y1)):
        _outlined_text(frame, f"{value:g}", (x1 + 4, y + 4), font)
    # The title ends 4 px inside the right edge; one too long for the frame is drawn smaller.
    while font > 0.25 and text_size(title, font)[0] > w - 8:
        font -= 0.05
    _outlined_text(frame, title, (max(min(x0, w - text_size(title, font)[0] - 4), 4),
                                  y0 - int(10 * scale)), font)
    return frame


def draw_caption(frame: np.ndarray, text: str, font_scale: float | None = None) -> np.ndarray:
    """``text`` in the top-left corner of ``frame`` (RGB), white on a black outline, in place."""
    scale = font_scale or 0.55 * max(min(frame.shape[:2]) / 480.0, 0.5)
    _outlined_text(frame, text, (8, 8 + text_size(text, scale)[1]), scale)
    return frame


def _outlined_text(frame: np.ndarray, text: str, origin: tuple[int, int], scale: float) -> None:
    """White text with a black border exactly around its glyphs (one copy, not an offset
    thicker one: :mod:`drake_sa.common.text`)."""
    outlined_text(frame, text, origin, scale, LABEL_COLOR, OUTLINE_COLOR)


def render_gaze_overlay(rgb: np.ndarray, gaze_point: np.ndarray, centres: np.ndarray,
                        visible: np.ndarray, probabilities: np.ndarray, sigma_px: float,
                        names: Sequence[str] | None = None, alpha: float = 0.5,
                        min_confidence: float = DEFAULT_MIN_CONFIDENCE,
                        labels: bool = True, true_goal: int | None = None,
                        caption: str | None = None, scale_title: str | None = None,
                        goal_xy: np.ndarray | None = None) -> np.ndarray:
    """One annotated frame (H, W, 3) uint8 RGB: heat map, then the gaze marker, then labels.

    The labels go last, on top: the gaze usually rests on the object whose label it would
    otherwise cover, and the outlined text stays readable over the crosshair. ``caption``
    (e.g. the time and which belief is shown) goes top left, and ``scale_title`` names the
    colour scale drawn at the right edge (no scale when None).

    ``gaze_point`` is the port's [x_px, y_px, confidence, t]; the rest (``goal_xy``: where the
    true goal is when its markers are hidden) as in :func:`goal_probability_heatmap` and
    :func:`draw_labels`.
    """
    rgb = np.asarray(rgb)
    field = goal_probability_heatmap(rgb.shape[:2], centres, visible, probabilities, sigma_px)
    frame = overlay_heatmap(rgb, field, alpha=alpha)
    gaze = np.asarray(gaze_point, dtype=float).reshape(-1)
    draw_gaze(frame, gaze[:2], gaze[2], min_confidence)
    if labels:
        draw_labels(frame, centres, visible, probabilities, names, true_goal=true_goal,
                    goal_xy=goal_xy)
    if scale_title is not None:
        draw_colour_scale(frame, scale_title, alpha=alpha)
    if caption is not None:
        draw_caption(frame, caption)
    return frame
