"""Per-frame fixation-to-goal likelihood from gaze: p(g_i | I_t) ∝ exp(−dist(o_i, z)/σ).

The paper's model (Admoni & Srinivasa 2016): in one world-camera frame I_t with gaze point z, the probability
that object o_i is the goal falls off exponentially with the Euclidean image distance from the
object's centre to the gaze point. The paper writes exp(−dist) without a scale; σ (pixels) makes it
unit-free. Everything here is pure numpy and vectorised over the G goals.

Conventions: image coordinates in pixels, x right, y down, origin at the top-left; intrinsics
K = [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]. A frame that carries no evidence (bad gaze, low tracker
confidence, no object in view) gives ``None`` rather than a uniform distribution, so that a filter
can tell "no observation" (predict only) from "an observation that says nothing".
"""

from __future__ import annotations

import math

import numpy as np

from drake_sa.autonomy.belief import normalize_log
from drake_sa.common.confidence import DEFAULT_MIN_CONFIDENCE
from drake_sa.common.modes import Mode

#: σ of the likelihood in degrees of visual angle. Our choice (the paper gives none): Pupil Core's
#: 3D-mode accuracy is ~1.5° (2D ~0.6°), and a fixation on a 7–8 cm object at ~60 cm can land
#: anywhere within its ~±3.5° extent, so a fixation on an object is typically 1–3° from its centre.
DEFAULT_SIGMA_DEG = 2.5




class OutOfView(Mode):
    """How an object outside the image is scored (see :func:`gaze_log_likelihood`)."""

    LEAST_VISIBLE = "least_visible"
    UNIFORM_SHARE = "uniform_share"


def sigma_pixels(sigma_deg: float, K: np.ndarray) -> float:
    """σ in degrees of visual angle → pixels at the image centre: σ_px = f·tan(σ_deg), f = (fx + fy)/2.

    A ray at angle σ from the optical axis meets the image f·tan σ pixels from the principal point
    (exact there; f·σ[rad] would be the small-angle version, 0.04% smaller at 2°). The small-angle
    approximation we do make is to use this one pixel scale everywhere in the image: off-centre the
    same visual angle spans more pixels (radially by 1/cos²θ, ~10% at 18° eccentricity), which we
    ignore, so the likelihood is a kernel in pixels, not in angle. fx and fy may differ (non-square
    pixels or an imperfect calibration, e.g. Pupil's default 1280×720 world camera has fx ≈ 829,
    fy ≈ 800); we use their mean, since the distance is isotropic in pixels.
    """
    K = np.asarray(K, dtype=float)
    if K.shape != (3, 3):
        raise ValueError(f"K must be 3x3, got shape {K.shape}")
    if not (np.isfinite(sigma_deg) and sigma_deg > 0.0 and sigma_deg < 90.0):
        raise ValueError(f"sigma_deg must be in (0, 90), got {sigma_deg}")
    focal = 0.5 * (K[0, 0] + K[1, 1])
    if not (np.isfinite(focal) and focal > 0.0):
        raise ValueError(f"fx and fy must be positive, got {K[0, 0]}, {K[1, 1]}")
    return float(focal * math.tan(math.radians(sigma_deg)))


def gaze_log_likelihood(z: np.ndarray, centres: np.ndarray, sigma_px: float,
                        visible: np.ndarray | None, confidence: float,
                        min_confidence: float = DEFAULT_MIN_CONFIDENCE,
                        robot_weight: float = 0.0,
                        out_of_view: str = "least_visible") -> np.ndarray | None:
    """Normalised log p(g_i | I_t) over the G goals, or ``None`` when the frame gives no evidence.

    For each usable object i (``visible[i]`` and a finite centre o_i):
        ℓ_i = −‖o_i − z‖₂ / σ_px.
    An object out of view or undetected cannot be measured, so it gets a stand-in:
      - ``out_of_view="least_visible"`` (default): ℓ_i = min over usable j of ℓ_j, the likelihood of
        the least likely visible object. The user is visibly not looking at it, so it can be no more
        likely than what the user visibly isn't looking at either; it is not ruled out.
      - ``out_of_view="uniform_share"``: ℓ_i = log mean_j exp(ℓ_j) over usable j, the mean visible
        likelihood (the frame says nothing about it either way).
    Then log p = normalise(ℓ) and, for gaze on the robot, log p ← normalise((1 − w)·log p) with
    w = ``robot_weight`` ∈ [0, 1], the probability that this fixation is on the robot or gripper
    (which carries no evidence about the goal): w = 0 leaves the frame unchanged, w = 1 makes it
    uniform, w = ½ gives the renormalised square root of p.

    Returns ``None`` (no evidence, not "uniform evidence") when z is not finite, when the tracker
    confidence is NaN or below ``min_confidence``, or when no object is usable. A finite z outside
    the image is kept: people look past the edge, and the distances are still meaningful. Work is in
    log space, so a gaze point 10⁴ px (or 10⁹ px) away cannot underflow.

    Shapes: z (2,), centres (G, 2) pixels, visible (G,) bool or None (all visible); result (G,).
    """
    out_of_view = OutOfView.parse(out_of_view, "out_of_view")
    if not (np.isfinite(sigma_px) and sigma_px > 0.0):
        raise ValueError(f"sigma_px must be positive and finite, got {sigma_px}")
    if not 0.0 <= robot_weight <= 1.0:  # also rejects NaN
        raise ValueError(f"robot_weight must be in [0, 1], got {robot_weight}")
    z = np.asarray(z, dtype=float).reshape(2)
    centres = np.asarray(centres, dtype=float).reshape(-1, 2)
    num_goals = centres.shape[0]
    visible = (np.ones(num_goals, dtype=bool) if visible is None
               else np.asarray(visible, dtype=bool).reshape(num_goals))

    if not np.all(np.isfinite(z)):
        return None
    if confidence is None or not np.isfinite(confidence) or confidence < min_confidence:
        return None
    usable = visible & np.all(np.isfinite(centres), axis=1)
    if not np.any(usable):
        return None

    distance = np.full(num_goals, np.nan)
    distance[usable] = np.hypot(*(centres[usable] - z).T)
    log_p = frame_log_likelihood(distance, sigma_px, out_of_view=out_of_view)
    if robot_weight > 0.0:
        log_p = normalize_log((1.0 - robot_weight) * log_p)
    return log_p


def frame_log_likelihood(distance: np.ndarray, sigma: np.ndarray | float,
                         exists: np.ndarray | None = None,
                         out_of_view: str = "least_visible") -> np.ndarray:
    """Normalised log p(g_i | I_t) (..., G) from gaze-to-goal distances (..., G), for one frame or
    every sample of many episodes at once (any leading axes; ``sigma`` broadcasts against them).

    ℓ_i = −d_i/σ, normalised over the goals. A NaN distance (out of view, unknown position) gets
    the stand-in of :func:`gaze_log_likelihood` (``out_of_view``); a goal that does not exist
    (``exists`` (..., G) False: padding) gets −inf and no share. A row with no distance at all
    comes out uniform: the caller decides whether such a frame is evidence.
    """
    u = -np.asarray(distance, dtype=float) / sigma
    known = ~np.isnan(u)
    if OutOfView.parse(out_of_view, "out_of_view") == "least_visible":
        stand_in = np.min(np.where(known, u, np.inf), axis=-1, keepdims=True)
    else:  # uniform_share: log of the arithmetic mean of the known likelihoods
        top = np.max(np.where(known, u, -np.inf), axis=-1, keepdims=True)
        top = np.where(np.isfinite(top), top, 0.0)
        with np.errstate(divide="ignore"):
            stand_in = (top + np.log(np.sum(np.where(known, np.exp(u - top), 0.0), axis=-1,
                                            keepdims=True))
                        - np.log(np.maximum(np.sum(known, axis=-1, keepdims=True), 1)))
    u = np.where(known, u, np.where(np.abs(stand_in) < np.inf, stand_in, 0.0))
    if exists is not None:
        u = np.where(exists, u, -np.inf)
    peak = np.max(u, axis=-1, keepdims=True)
    return u - peak - np.log(np.sum(np.exp(u - peak), axis=-1, keepdims=True))


def frame_distribution(z: np.ndarray, centres: np.ndarray, sigma_px: float,
                       visible: np.ndarray | None, confidence: float,
                       min_confidence: float = DEFAULT_MIN_CONFIDENCE,
                       robot_weight: float = 0.0,
                       out_of_view: str = "least_visible") -> np.ndarray:
    """p(g | I_t) as probabilities: exp of :func:`gaze_log_likelihood`, or uniform 1/G when it is None.

    For display and simple consumers; a filter should use :func:`gaze_log_likelihood` directly so that
    a frame without evidence is skipped (prediction only) rather than counted as uniform evidence.
    """
    log_p = gaze_log_likelihood(z, centres, sigma_px, visible, confidence,
                                min_confidence=min_confidence, robot_weight=robot_weight,
                                out_of_view=out_of_view)
    num_goals = np.asarray(centres).reshape(-1, 2).shape[0]
    if log_p is None:
        return np.full(num_goals, 1.0 / num_goals)
    return np.exp(log_p)


def gripper_gaze_weight(z: np.ndarray, gripper_px: np.ndarray, radius_px: float) -> float:
    """Probability that a gaze point is on the gripper: exp(−½·(d/r)²), d its image distance.

    Most fixations in shared manipulation are on the end effector (Aronson et al., IROS 2021) and say nothing
    about the goal; this weight tempers such frames toward uniform (``robot_weight`` of
    :func:`gaze_log_likelihood`). A gaze or gripper position that is not finite gives 0.
    """
    d = np.asarray(z, dtype=float)[:2] - np.asarray(gripper_px, dtype=float)[:2]
    if not np.all(np.isfinite(d)):
        return 0.0
    return float(np.exp(-0.5 * (d @ d) / radius_px**2))
