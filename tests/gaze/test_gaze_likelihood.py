"""Checks of drake_sa.gaze.likelihood against hand-computed values."""

import math

import numpy as np
import pytest

from drake_sa.gaze.likelihood import frame_distribution, gaze_log_likelihood, sigma_pixels


def intrinsics(fx: float, fy: float | None = None, cx: float = 320.0, cy: float = 240.0):
    fy = fx if fy is None else fy
    return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])


def softmax(x):
    x = np.asarray(x, dtype=float)
    e = np.exp(x - x.max())
    return e / e.sum()


# Two objects at 3-4-5 distances from the gaze point, a third at 0: d = (0, 5, 10) px.
GAZE = np.array([100.0, 200.0])
CENTRES = np.array([[100.0, 200.0], [103.0, 204.0], [94.0, 208.0]])
DISTANCES = np.array([0.0, 5.0, 10.0])
ALL = np.ones(3, dtype=bool)


# ---------------------------------------------------------------------------------------------
# σ in degrees → pixels
# ---------------------------------------------------------------------------------------------

def test_sigma_pixels_hand_value():
    # 600·tan(2°) = 600 · 0.0349208 = 20.9525 px.
    assert sigma_pixels(2.0, intrinsics(600.0)) == pytest.approx(20.9525, abs=1e-4)
    assert sigma_pixels(2.0, intrinsics(600.0)) == pytest.approx(600.0 * math.tan(math.radians(2.0)))


def test_sigma_pixels_uses_mean_focal_length():
    # fx = 500, fy = 700 → f = 600, same as above.
    assert sigma_pixels(2.0, intrinsics(500.0, 700.0)) == pytest.approx(20.9525, abs=1e-4)


@pytest.mark.parametrize("sigma_deg", [0.0, -1.0, 90.0, float("nan")])
def test_sigma_pixels_rejects_bad_angles(sigma_deg):
    with pytest.raises(ValueError):
        sigma_pixels(sigma_deg, intrinsics(600.0))


# ---------------------------------------------------------------------------------------------
# The per-frame likelihood
# ---------------------------------------------------------------------------------------------

def test_likelihood_is_softmax_of_minus_distance_over_sigma():
    sigma = 5.0
    log_p = gaze_log_likelihood(GAZE, CENTRES, sigma, ALL, confidence=0.9)
    # exp(−(0, 1, 2)) normalised: (1, 0.367879, 0.135335)/1.503215 = (0.665241, 0.244728, 0.090031)
    np.testing.assert_allclose(np.exp(log_p), [0.665241, 0.244728, 0.090031], atol=1e-6)
    np.testing.assert_allclose(np.exp(log_p), softmax(-DISTANCES / sigma), rtol=1e-12)
    assert log_p.shape == (3,)
    assert np.exp(log_p).sum() == pytest.approx(1.0)


def test_two_objects_hand_value():
    # Gaze at the origin, objects 10 px and 30 px away, σ = 10: p ∝ (e^−1, e^−3) → 1/(1 + e^−2).
    log_p = gaze_log_likelihood(np.zeros(2), np.array([[6.0, 8.0], [0.0, 30.0]]), 10.0,
                                np.array([True, True]), 1.0)
    p0 = 1.0 / (1.0 + math.exp(-2.0))  # 0.880797
    np.testing.assert_allclose(np.exp(log_p), [p0, 1.0 - p0])


def test_visible_none_means_all_visible():
    a = gaze_log_likelihood(GAZE, CENTRES, 5.0, None, 1.0)
    b = gaze_log_likelihood(GAZE, CENTRES, 5.0, ALL, 1.0)
    np.testing.assert_array_equal(a, b)


def test_single_goal_is_certain():
    log_p = gaze_log_likelihood(GAZE, CENTRES[2:], 5.0, np.array([True]), 1.0)
    np.testing.assert_allclose(np.exp(log_p), [1.0])


# ---------------------------------------------------------------------------------------------
# Objects out of view or undetected
# ---------------------------------------------------------------------------------------------

def test_invisible_object_gets_least_visible_likelihood():
    sigma = 5.0
    visible = np.array([True, True, False])
    # Visible ℓ = (0, −1); the hidden one gets min = −1: p ∝ (1, e^−1, e^−1).
    log_p = gaze_log_likelihood(GAZE, CENTRES, sigma, visible, 1.0)
    np.testing.assert_allclose(np.exp(log_p), softmax([0.0, -1.0, -1.0]), rtol=1e-12)
    # Where its centre would be is irrelevant.
    moved = CENTRES.copy()
    moved[2] = [100.0, 200.0]
    np.testing.assert_array_equal(gaze_log_likelihood(GAZE, moved, sigma, visible, 1.0), log_p)


def test_nan_centre_counts_as_out_of_view():
    centres = CENTRES.copy()
    centres[0] = np.nan
    log_p = gaze_log_likelihood(GAZE, centres, 5.0, ALL, 1.0)
    # Visible ℓ = (−1, −2) for objects 1 and 2; object 0 gets −2.
    np.testing.assert_allclose(np.exp(log_p), softmax([-2.0, -1.0, -2.0]), rtol=1e-12)
    assert np.all(np.isfinite(log_p))


def test_invisible_object_uniform_share():
    visible = np.array([True, True, False])
    log_p = gaze_log_likelihood(GAZE, CENTRES, 5.0, visible, 1.0, out_of_view="uniform_share")
    # Hidden one gets the mean visible likelihood (1 + e^−1)/2 = 0.683940.
    lik = np.array([1.0, math.exp(-1.0), (1.0 + math.exp(-1.0)) / 2.0])
    np.testing.assert_allclose(np.exp(log_p), lik / lik.sum(), rtol=1e-12)


def test_unknown_out_of_view_mode_raises():
    with pytest.raises(ValueError):
        gaze_log_likelihood(GAZE, CENTRES, 5.0, ALL, 1.0, out_of_view="drop")


def test_no_visible_object_is_no_evidence():
    assert gaze_log_likelihood(GAZE, CENTRES, 5.0, np.zeros(3, dtype=bool), 1.0) is None
    assert gaze_log_likelihood(GAZE, np.full((3, 2), np.nan), 5.0, ALL, 1.0) is None
    np.testing.assert_allclose(
        frame_distribution(GAZE, CENTRES, 5.0, np.zeros(3, dtype=bool), 1.0), 1.0 / 3.0)


# ---------------------------------------------------------------------------------------------
# Frames without evidence
# ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("z", [[np.nan, 200.0], [100.0, np.inf], [-np.inf, np.nan]])
def test_non_finite_gaze_is_no_evidence(z):
    assert gaze_log_likelihood(np.array(z), CENTRES, 5.0, ALL, 1.0) is None


@pytest.mark.parametrize("confidence", [0.0, 0.59, float("nan"), None])
def test_low_or_missing_confidence_is_no_evidence(confidence):
    assert gaze_log_likelihood(GAZE, CENTRES, 5.0, ALL, confidence) is None


def test_confidence_threshold_is_inclusive_and_configurable():
    assert gaze_log_likelihood(GAZE, CENTRES, 5.0, ALL, 0.6) is not None
    assert gaze_log_likelihood(GAZE, CENTRES, 5.0, ALL, 0.3, min_confidence=0.2) is not None
    assert gaze_log_likelihood(GAZE, CENTRES, 5.0, ALL, 0.3, min_confidence=0.5) is None


def test_gaze_outside_image_is_kept():
    z = np.array([-50.0, 200.0])  # left of the image
    log_p = gaze_log_likelihood(z, CENTRES, 5.0, ALL, 1.0)
    d = np.hypot(*(CENTRES - z).T)
    np.testing.assert_allclose(np.exp(log_p), softmax(-d / 5.0), rtol=1e-12)


@pytest.mark.parametrize("offset", [1e4, 1e9])
def test_far_gaze_does_not_underflow(offset):
    z = GAZE + np.array([offset, 0.0])
    log_p = gaze_log_likelihood(z, CENTRES, 5.0, ALL, 1.0)
    p = np.exp(log_p)
    assert np.all(np.isfinite(log_p))
    assert p.sum() == pytest.approx(1.0)
    if offset == 1e4:
        # ℓ_i − ℓ_0 = −(d_i − d_0)/σ, still exact far away: d ≈ offset − Δx.
        d = np.hypot(*(CENTRES - z).T)
        np.testing.assert_allclose(p, softmax(-d / 5.0), rtol=1e-9)
        assert p[1] > p[0]  # object 1 is 3 px closer along x


# ---------------------------------------------------------------------------------------------
# Gaze on the robot
# ---------------------------------------------------------------------------------------------

def test_robot_weight_tempers_toward_uniform():
    base = gaze_log_likelihood(GAZE, CENTRES, 5.0, ALL, 1.0)
    np.testing.assert_array_equal(gaze_log_likelihood(GAZE, CENTRES, 5.0, ALL, 1.0, robot_weight=0.0),
                                  base)
    np.testing.assert_allclose(
        np.exp(gaze_log_likelihood(GAZE, CENTRES, 5.0, ALL, 1.0, robot_weight=1.0)), 1.0 / 3.0)
    half = np.exp(gaze_log_likelihood(GAZE, CENTRES, 5.0, ALL, 1.0, robot_weight=0.5))
    root = np.sqrt(np.exp(base))
    np.testing.assert_allclose(half, root / root.sum(), rtol=1e-12)
    # √ of (1, e^−1, e^−2) normalised = softmax(0, −½, −1).
    np.testing.assert_allclose(half, softmax([0.0, -0.5, -1.0]), rtol=1e-12)


@pytest.mark.parametrize("weight", [-0.1, 1.1, float("nan")])
def test_robot_weight_out_of_range_raises(weight):
    with pytest.raises(ValueError):
        gaze_log_likelihood(GAZE, CENTRES, 5.0, ALL, 1.0, robot_weight=weight)


@pytest.mark.parametrize("sigma", [0.0, -1.0, float("nan"), float("inf")])
def test_bad_sigma_raises(sigma):
    with pytest.raises(ValueError):
        gaze_log_likelihood(GAZE, CENTRES, sigma, ALL, 1.0)


def test_frame_distribution_is_exp_of_log():
    np.testing.assert_allclose(frame_distribution(GAZE, CENTRES, 5.0, ALL, 1.0, robot_weight=0.5),
                               np.exp(gaze_log_likelihood(GAZE, CENTRES, 5.0, ALL, 1.0,
                                                          robot_weight=0.5)))
    np.testing.assert_allclose(frame_distribution(np.array([np.nan, 0.0]), CENTRES, 5.0, ALL, 1.0),
                               1.0 / 3.0)


def test_inputs_are_not_modified():
    centres = CENTRES.copy()
    visible = np.array([True, False, True])
    gaze_log_likelihood(GAZE, centres, 5.0, visible, 1.0)
    np.testing.assert_array_equal(centres, CENTRES)
    np.testing.assert_array_equal(visible, [True, False, True])
