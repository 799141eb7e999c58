"""Pure numpy geometry and colours for the belief display: bar sizes, colours and arrow poses.

Kept free of Drake so the numbers can be tested by hand; ``systems/belief_display.py`` turns
them into Meshcat calls.
"""

from __future__ import annotations

import numpy as np

#: Bar colour (sRGB) at probability 0: a muted grey-blue that recedes into the scene.
LOW_COLOR = np.array([0.45, 0.55, 0.80])
#: Bar colour (sRGB) at probability 1: a saturated red that draws the eye to the likely goal.
HIGH_COLOR = np.array([0.90, 0.10, 0.10])

# Below this a vector is treated as zero: its direction is meaningless (and noisy) there.
_ZERO_LENGTH = 1e-9


def bar_height(probability: float, max_height: float = 0.15) -> float:
    """The height [m] of a goal's bar: proportional to its probability, ``max_height`` at 1.

    The probability is clipped to [0, 1] and a NaN draws as 0, so a bad belief can never
    produce a negative or enormous bar.
    """
    p = float(probability)
    if not np.isfinite(p):
        return 0.0
    return max_height * min(max(p, 0.0), 1.0)


def belief_color(probability: float) -> np.ndarray:
    """The bar colour for a probability: RGBA in sRGB, linear from LOW_COLOR (0) to HIGH_COLOR (1).

    Clipped to [0, 1]; NaN is treated as 0. Alpha is always 1.
    """
    p = float(probability)
    p = min(max(p, 0.0), 1.0) if np.isfinite(p) else 0.0
    rgb = (1.0 - p) * LOW_COLOR + p * HIGH_COLOR
    return np.append(rgb, 1.0)


def srgb_to_linear(c: np.ndarray | float) -> np.ndarray:
    """The sRGB transfer function inverted: display values in [0, 1] to linear light.

    Meshcat's browser side (three.js) keeps material colours in linear space and converts the
    colours of SetObject from sRGB, but colour components written through SetProperty are taken
    as linear; converting here makes a bar look the colour that belief_color names.
    """
    c = np.clip(np.asarray(c, dtype=float), 0.0, 1.0)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def arrow_rotation(vector: np.ndarray) -> tuple[np.ndarray, float]:
    """A rotation taking +z onto ``vector``'s direction, and the vector's length.

    The rotation about the arrow's own axis is arbitrary (arrows are round), so it is built
    from an orthonormal frame rather than an axis-angle formula: this has no singularity at
    ±z. A zero (or non-finite) vector gives the identity and length 0.
    """
    v = np.asarray(vector, dtype=float).reshape(3)
    length = float(np.linalg.norm(v))
    if not np.isfinite(length) or length < _ZERO_LENGTH:
        return np.eye(3), 0.0
    z = v / length
    # A helper axis far from z keeps the Gram-Schmidt step well conditioned; using x first
    # makes +z give exactly the identity and -z exactly a half turn about x.
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = helper - helper.dot(z) * z
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return np.column_stack([x, y, z]), length


def arrow_parts(length: float, head_length: float) -> tuple[float, float]:
    """Splits an arrow of total ``length`` into (shaft length, head scale factor).

    The head keeps its full size while the arrow is longer than the head; a shorter arrow is
    all head, scaled down uniformly, so the tip always lands exactly at ``length``.
    """
    length = max(float(length), 0.0)
    head_scale = min(1.0, length / head_length) if head_length > 0 else 0.0
    return length - head_scale * head_length, head_scale


def checked_goal_markers(goal_names, p_WO) -> tuple[list[str], np.ndarray]:
    """The goal names and their (G, 3) anchor points, checked for drawing in Meshcat."""
    names, p_WO = list(goal_names), np.asarray(p_WO, dtype=float)
    if p_WO.shape != (len(names), 3) or not names:
        raise ValueError(f"p_WO must be ({len(names)}, 3) for {len(names)} goal names (at "
                         f"least one), got {p_WO.shape}")
    # Names become Meshcat path segments: a '/' would nest one goal's marks inside another's.
    if len(set(names)) != len(names) or any(not n or "/" in n for n in names):
        raise ValueError(f"goal names must be unique, non-empty and free of '/': {names}")
    return names, p_WO


#: The characters a belief label's number is drawn from, and its three digit places: p shown
#: to two decimals is "d.dd", its first digit 0 or 1.
NUMBER_PLACES = ("01", "0123456789", "0123456789")


def belief_digits(probability: float) -> tuple[str, str, str] | None:
    """The three digits of ``probability`` written "d.dd" (clipped to [0, 1]); None for NaN."""
    p = float(probability)
    if not np.isfinite(p):
        return None
    text = f"{min(max(p, 0.0), 1.0):.2f}"
    return text[0], text[2], text[3]
