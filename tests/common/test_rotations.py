"""Axis-angle of rotation matrices, including the hard cases near 0 and π."""

import numpy as np
import pytest

from drake_sa.common.rotations import axis_angle, rotation_from_rotvec


@pytest.mark.parametrize("angle", [0.0, 1e-9, 1e-4, 0.3, np.pi / 2, 3.0, np.pi - 1e-7, np.pi])
def test_axis_angle_inverts_rodrigues(angle):
    rng = np.random.default_rng(11)
    for n in rng.normal(size=(20, 3)):
        n /= np.linalg.norm(n)
        M = rotation_from_rotvec(angle * n)
        axis, theta = axis_angle(M)
        assert theta == pytest.approx(angle, abs=1e-9)
        if angle > 0:
            # Rebuilding from (axis, angle) gives the same rotation (at π, ±n both do).
            np.testing.assert_allclose(rotation_from_rotvec(theta * axis), M, atol=1e-7)
        else:
            np.testing.assert_array_equal(axis, np.zeros(3))


def test_axis_angle_is_vectorised_and_handles_a_mixed_batch():
    n = np.array([0.0, 0.6, 0.8])
    batch = np.stack([np.eye(3), rotation_from_rotvec(0.5 * n), rotation_from_rotvec(np.pi * n)])
    axis, theta = axis_angle(batch)
    np.testing.assert_allclose(theta, [0.0, 0.5, np.pi])
    np.testing.assert_allclose(axis[1], n)
    np.testing.assert_allclose(np.abs(axis[2]), n, atol=1e-9)
    np.testing.assert_array_equal(axis[0], np.zeros(3))
