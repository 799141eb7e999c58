"""Text on images (OpenCV): the one font of every figure, video frame and legend board.

OpenCV's Hershey fonts advance each glyph by the stroke's thickness too, so a thicker copy of a
text is wider than a thin one: an outline drawn as the text at a larger thickness ends a letter
or more to the right of the text over it (an offset dark copy: "attentionn"). Outlined text is
therefore drawn once, thin, into a mask, and the outline is that mask grown by a pixel.
"""

from __future__ import annotations

import cv2
import numpy as np

#: The font of every figure, frame and board.
FONT = cv2.FONT_HERSHEY_SIMPLEX


def text_size(text: str, scale: float, thickness: int = 1) -> tuple[int, int, int]:
    """(width, height above the baseline, depth below it) of ``text`` in pixels."""
    (width, height), baseline = cv2.getTextSize(text, FONT, scale, thickness)
    return width, height, baseline


def outlined_text(image: np.ndarray, text: str, origin: tuple[int, int], scale: float,
                  fill: tuple[int, int, int], outline: tuple[int, int, int],
                  outline_px: int = 1) -> np.ndarray:
    """Draws ``text`` (baseline's left end at ``origin``) in ``fill`` with an ``outline_px``
    border in ``outline`` on ``image`` (H, W, 3) uint8 in place, and returns it.

    The text is drawn at thickness 1 into a mask over its own box; the outline is the mask
    dilated by ``outline_px``, so it surrounds the glyphs exactly. Text partly off the image is
    cut at the edge.
    """
    width, height, depth = text_size(text, scale)
    pad = outline_px + 2
    x0, y0 = origin[0] - pad, origin[1] - height - pad
    x1, y1 = origin[0] + width + pad, origin[1] + depth + pad
    h, w = image.shape[:2]
    cx0, cy0, cx1, cy1 = max(x0, 0), max(y0, 0), min(x1, w), min(y1, h)
    if cx1 <= cx0 or cy1 <= cy0:
        return image
    mask = np.zeros((y1 - y0, x1 - x0), np.uint8)
    cv2.putText(mask, text, (pad, pad + height), FONT, scale, 255, 1, cv2.LINE_AA)
    kernel = np.ones((2 * outline_px + 1,) * 2, np.uint8)
    ring = cv2.dilate(mask, kernel)
    region = image[cy0:cy1, cx0:cx1].astype(np.float32)
    crop = (slice(cy0 - y0, cy1 - y0), slice(cx0 - x0, cx1 - x0))
    for layer, colour in ((ring, outline), (mask, fill)):
        weight = (layer[crop].astype(np.float32) / 255.0)[..., None]
        region = region * (1.0 - weight) + np.asarray(colour, np.float32) * weight
    image[cy0:cy1, cx0:cx1] = np.round(region).astype(np.uint8)
    return image
