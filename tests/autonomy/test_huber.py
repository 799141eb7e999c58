"""Hand-computed checks of drake_sa.autonomy.huber (reference constants unless stated).

Reference constants: c = 2.25, δ = 0.07, k = 0.2, c_r = 0.2, δ_r = π/32, k_r = 0.01, w_r = 0.07,
R_t = 40, R_r = 0.05, dt_la = 0.1. Derived numbers used below:
  c + k = 2.45, c/δ = 32.142857..., c·δ/2 = 0.07875,
  c_r + k_r = 0.21, c_r/δ_r = 0.2·32/π = 2.0371833, c_r·δ_r/2 = 0.1·π/32 = 0.0098175.
"""

import dataclasses
import math

import numpy as np
import pytest

from drake_sa.autonomy.huber import (
    FIX_MAGNITUDE_PARAMS,
    REFERENCE_PARAMS,
    HuberParams,
    assistance_actions,
    evaluate_targets,
    goal_argmin,
    goal_min,
    goal_softmin,
    huber_slope,
    huber_step_cost,
    huber_value,
    huber_value_to_targets,
    q_values,
    softmin_target_weights,
    target_distances,
)
from drake_sa.common.rotations import apply_twist, rotation_angle, rotation_from_rotvec

P = REFERENCE_PARAMS
I3 = np.eye(3)


def rot_z(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rot_x(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def random_rotations(rng: np.random.Generator, n: int) -> np.ndarray:
    return np.stack([rotation_from_rotvec(v) for v in rng.normal(size=(n, 3))])


# ---------------------------------------------------------------------------------------------
# Parameters
# ---------------------------------------------------------------------------------------------

def test_reference_and_fix_magnitude_constants():
    assert (P.c, P.delta, P.k) == (2.25, 0.07, 0.2)
    assert (P.c_r, P.delta_r, P.k_r, P.w_r) == (0.20, math.pi / 32, 0.01, 0.07)
    assert (P.R_t, P.R_r, P.dt_la) == (40.0, 0.05, 0.1)
    assert (P.ramp_dist, P.ramp_angle) == (0.02, math.pi / 12)
    F = FIX_MAGNITUDE_PARAMS
    assert (F.c, F.delta, F.k) == (1.55, 0.11, 0.2)
    assert (F.c_r, F.delta_r, F.k_r, F.w_r) == (0.20, math.pi / 72, 0.3, 0.20)
    assert (F.R_t, F.R_r, F.dt_la) == (14.0, 0.05, 0.1)
    assert (F.ramp_dist, F.ramp_angle) == (0.02, math.pi / 12)
    with pytest.raises(dataclasses.FrozenInstanceError):
        P.c = 1.0
    with pytest.raises(ValueError):
        HuberParams(delta=0.0)


# ---------------------------------------------------------------------------------------------
# Scalar Huber shape
# ---------------------------------------------------------------------------------------------

def test_huber_value_hand_values():
    d = np.array([0.0, 0.035, 0.07, 0.5])
    expected = [
        0.0,
        # 2.25/(2·0.07)·0.035² + 0.2·0.035 = 16.0714·0.001225 + 0.007 = 0.0196875 + 0.007
        0.0266875,
        # c·δ/2 + k·δ = 0.07875 + 0.014
        0.09275,
        # 2.45·0.5 − 0.07875
        1.14625,
    ]
    np.testing.assert_allclose(huber_value(d, 2.25, 0.07, 0.2), expected, rtol=1e-12)


def test_huber_value_and_slope_continuous_at_switch():
    c, delta, k = 2.25, 0.07, 0.2
    eps = 1e-7
    below, at, above = huber_value(np.array([delta - eps, delta, delta + eps]), c, delta, k)
    # Value: both branches give 0.09275 at δ.
    assert at == pytest.approx(0.09275, rel=1e-12)
    assert below == pytest.approx(at, abs=3e-7) and above == pytest.approx(at, abs=3e-7)
    # Slope: one-sided finite differences both ≈ c + k = 2.45 (quadratic side: c/δ·δ + k).
    h = 1e-6
    left = (huber_value(delta, c, delta, k) - huber_value(delta - h, c, delta, k)) / h
    right = (huber_value(delta + h, c, delta, k) - huber_value(delta, c, delta, k)) / h
    assert left == pytest.approx(2.45, abs=1e-4)
    assert right == pytest.approx(2.45, abs=1e-6)
    slopes = huber_slope(np.array([delta - eps, delta, delta + eps]), c, delta, k)
    np.testing.assert_allclose(slopes, 2.45, atol=1e-5)
    # Slope at 0 is k, far it is c + k.
    np.testing.assert_allclose(huber_slope(np.array([0.0, 0.5]), c, delta, k), [0.2, 2.45])


# ---------------------------------------------------------------------------------------------
# Rotations and twists
# ---------------------------------------------------------------------------------------------

def test_rotation_angle_range_and_accuracy():
    assert rotation_angle(I3, I3) == pytest.approx(0.0, abs=1e-15)
    assert rotation_angle(I3, rot_z(math.pi / 2)) == pytest.approx(math.pi / 2)
    assert rotation_angle(I3, rot_x(math.pi)) == pytest.approx(math.pi)
    # 2π − 0.3 the long way is 0.3 the short way.
    assert rotation_angle(I3, rot_z(2 * math.pi - 0.3)) == pytest.approx(0.3)
    # Tiny angles are not lost to arccos round-off.
    assert rotation_angle(I3, rot_x(1e-7)) == pytest.approx(1e-7, rel=1e-6)
    # Angle of R_aᵀR_b does not depend on the common world rotation, and is symmetric.
    rng = np.random.default_rng(0)
    Ra, Rb, Rw = random_rotations(rng, 3)
    theta = rotation_angle(Ra, Rb)
    assert rotation_angle(Rb, Ra) == pytest.approx(theta)
    assert rotation_angle(Rw @ Ra, Rw @ Rb) == pytest.approx(theta)


def test_apply_twist_is_world_frame_rodrigues():
    R0 = rot_x(0.3)
    twist = np.array([0.0, 0.0, 0.4, 0.2, -0.1, 0.05])  # [ω, v]
    p1, R1 = apply_twist(np.array([1.0, 2.0, 3.0]), R0, twist, 0.1)
    np.testing.assert_allclose(p1, [1.02, 1.99, 3.005])
    np.testing.assert_allclose(R1, rot_z(0.04) @ R0, atol=1e-15)  # pre-multiplied: world frame
    np.testing.assert_allclose(R1 @ R1.T, I3, atol=1e-15)
    # Zero angular velocity leaves R untouched exactly.
    _, R2 = apply_twist(np.zeros(3), R0, np.array([0, 0, 0, 1.0, 0, 0]), 0.1)
    np.testing.assert_array_equal(R2, R0)


# ---------------------------------------------------------------------------------------------
# Value, step cost, Q
# ---------------------------------------------------------------------------------------------

def test_target_distances_vectorised():
    p_WT = np.array([[0.0, 0.0, 0.0], [0.3, 0.4, 0.0], [0.0, 0.0, 0.0]])
    R_WT = np.stack([I3, I3, rot_z(math.pi / 2)])
    d, theta = target_distances(np.zeros(3), I3, p_WT, R_WT)
    np.testing.assert_allclose(d, [0.0, 0.5, 0.0])  # 3-4-5 triangle
    np.testing.assert_allclose(theta, [0.0, 0.0, math.pi / 2], atol=1e-15)


def test_value_to_targets_hand_values():
    p_WT = np.array([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0], [0.0, 0.0, 0.0], [0.5, 0.0, 0.0]])
    R_WT = np.stack([I3, I3, rot_z(math.pi / 2), rot_z(math.pi / 2)])
    V = huber_value_to_targets(np.zeros(3), I3, p_WT, R_WT, P)
    # Rotation far (π/2 > δ_r): V_r = 0.21·π/2 − 0.0098175 = 0.3298672 − 0.0098175 = 0.3200498,
    # weighted by w_r: 0.07·0.3200498 = 0.0224035.
    v_rot = 0.07 * (0.21 * math.pi / 2 - 0.1 * math.pi / 32)
    assert v_rot == pytest.approx(0.0224035, abs=1e-7)
    np.testing.assert_allclose(V, [0.0, 1.14625, v_rot, 1.14625 + v_rot], rtol=1e-12, atol=1e-15)


def test_rotation_value_continuous_at_rotation_switch():
    # At θ = δ_r both branches give w_r·(c_r·δ_r/2 + k_r·δ_r) = 0.07·(0.0098175 + 0.0009817).
    expected = 0.07 * (0.1 * math.pi / 32 + 0.01 * math.pi / 32)
    thetas = np.array([P.delta_r - 1e-9, P.delta_r, P.delta_r + 1e-9])
    R_WT = np.stack([rot_z(t) for t in thetas])
    V = huber_value_to_targets(np.zeros(3), I3, np.zeros((3, 3)), R_WT, P)
    np.testing.assert_allclose(V, expected, atol=1e-9)


def test_step_cost_hand_values():
    p_WT = np.array([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0], [0.035, 0.0, 0.0]])
    R_WT = np.stack([I3, rot_z(math.pi / 2), rot_z(0.04)])
    C = huber_step_cost(np.zeros(3), I3, p_WT, R_WT, P)
    expected = [
        # d = 0, θ = 0: 0.1·k + 0.1·w_r·k_r = 0.02 + 0.00007
        0.02007,
        # d, θ far: 0.1·2.45 + 0.1·0.07·0.21 = 0.245 + 0.00147
        0.24647,
        # d = 0.035: 0.1·(32.142857·0.035 + 0.2) = 0.1·1.325 = 0.1325;
        # θ = 0.04: 0.1·0.07·(2.0371833·0.04 + 0.01) = 0.007·0.0914873 = 0.00064041
        0.1325 + 0.007 * (0.2 / (math.pi / 32) * 0.04 + 0.01),
    ]
    np.testing.assert_allclose(C, expected, rtol=1e-10)
    assert expected[2] == pytest.approx(0.13314041, abs=1e-8)


def test_q_value_for_known_twist():
    p_WT = np.array([[0.5, 0.0, 0.0]])
    R_WT = I3[None]
    twist = np.array([0.0, 0.0, 0.4, 0.2, 0.0, 0.0])  # 0.4 rad/s about z, 0.2 m/s along x
    Q = q_values(np.zeros(3), I3, twist, p_WT, R_WT, P)
    # C(x) at d = 0.5, θ = 0: 0.245 + 0.00007 = 0.24507.
    # x′: p′ = (0.02, 0, 0) → d′ = 0.48, far: V_t = 2.45·0.48 − 0.07875 = 1.09725.
    #     θ′ = 0.4·0.1 = 0.04 < δ_r: V_r = 1.0185916·0.0016 + 0.01·0.04 = 0.00202975,
    #     weighted 0.07·0.00202975 = 0.00014208.
    # Q = 0.24507 + 1.09725 + 0.00014208 = 1.34246208.
    v_rot = 0.07 * (0.5 * (0.2 / (math.pi / 32)) * 0.04**2 + 0.01 * 0.04)
    assert v_rot == pytest.approx(0.00014208, abs=1e-8)
    np.testing.assert_allclose(Q, [0.24507 + 1.09725 + v_rot], rtol=1e-12)
    # Doing nothing: Q(x, 0) = C + V(x) = 0.24507 + 1.14625.
    np.testing.assert_allclose(q_values(np.zeros(3), I3, np.zeros(6), p_WT, R_WT, P),
                               [1.39132], rtol=1e-12)


# ---------------------------------------------------------------------------------------------
# Assistance actions
# ---------------------------------------------------------------------------------------------

def test_translation_action_far_near_and_in_ramp():
    # Targets along +x at 0.5 m (far), 0.05 m (quadratic zone), 0.01 m (inside the 2 cm ramp).
    p_WT = np.array([[0.5, 0.0, 0.0], [0.0, 0.05, 0.0], [0.0, 0.0, -0.01]])
    a = assistance_actions(np.zeros(3), I3, p_WT, np.stack([I3] * 3), P)
    assert a.shape == (3, 6)
    np.testing.assert_allclose(a[:, :3], 0.0, atol=1e-15)  # aligned: no rotation
    # Far: (c + k)/R_t = 2.45/40 = 0.06125 toward the target.
    np.testing.assert_allclose(a[0, 3:], [0.06125, 0.0, 0.0], rtol=1e-12)
    # Near, d = 0.05: (k + (c/δ)·d)/R_t = (0.2 + 1.6071429)/40 = 0.0451786 (no ramp: d > 2 cm).
    np.testing.assert_allclose(a[1, 3:], [0.0, (0.2 + 2.25 / 0.07 * 0.05) / 40, 0.0], rtol=1e-12)
    assert a[1, 4] == pytest.approx(0.0451786, abs=1e-7)
    # Ramp, d = 0.01: (0.2 + 0.3214286)/40 · (0.01/0.02) = 0.5214286/80 = 0.0065179.
    np.testing.assert_allclose(a[2, 3:], [0.0, 0.0, -(0.2 + 2.25 / 0.07 * 0.01) / 80],
                               rtol=1e-12)
    assert a[2, 5] == pytest.approx(-0.0065179, abs=1e-7)


def test_translation_ramp_is_continuous_at_2cm():
    speeds = np.linalg.norm(assistance_actions(
        np.zeros(3), I3, np.array([[0.02 - 1e-9, 0, 0], [0.02 + 1e-9, 0, 0]]),
        np.stack([I3, I3]), P)[:, 3:], axis=1)
    # At 2 cm: (0.2 + 32.142857·0.02)/40 = 0.8428571/40 = 0.0210714 from both sides.
    np.testing.assert_allclose(speeds, 0.0210714, atol=1e-7)


def test_rotation_action_magnitude_and_sign():
    R_WT = np.stack([rot_z(math.pi / 2), rot_z(-math.pi / 2), rot_z(math.pi / 24), rot_z(0.05),
                     rot_z(3.0), rot_z(-3.0)])
    a = assistance_actions(np.zeros(3), I3, np.zeros((6, 3)), R_WT, P)
    np.testing.assert_allclose(a[:, 3:], 0.0, atol=1e-15)  # at the position: no translation
    # Far (π/2): w_r·(c_r + k_r)/R_r = 0.07·0.21/0.05 = 0.294 rad/s about +z, toward R_T.
    np.testing.assert_allclose(a[0, :3], [0, 0, 0.294], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(a[1, :3], [0, 0, -0.294], rtol=1e-12, atol=1e-15)
    # π/24 is beyond δ_r (π/32) but inside the π/12 ramp: 0.294·(π/24)/(π/12) = 0.147.
    np.testing.assert_allclose(a[2, :3], [0, 0, 0.147], rtol=1e-12, atol=1e-15)
    # 0.05 rad is inside δ_r: 0.07·(0.01 + 2.0371833·0.05)/0.05 = 0.1566028, ramp 0.05/(π/12) =
    # 0.1909859, product 0.0299089.
    np.testing.assert_allclose(a[3, :3], [0, 0, 0.0299089], atol=1e-7)
    # Close to π it still turns the short way: +3 rad → +z, −3 rad → −z.
    assert a[4, 2] == pytest.approx(0.294) and a[5, 2] == pytest.approx(-0.294)


def test_rotation_axis_is_world_frame():
    # EE rotated about x; target a further rotation about WORLD z: the action is about world z.
    R = rot_x(0.7)
    a = assistance_actions(np.zeros(3), R, np.zeros((1, 3)), (rot_z(0.5) @ R)[None], P)
    np.testing.assert_allclose(a[0, :3], [0.0, 0.0, 0.294], atol=1e-12)


def test_small_step_of_action_reduces_distance_and_angle():
    rng = np.random.default_rng(7)
    num_targets = 50
    p = rng.normal(scale=0.2, size=3)
    R = random_rotations(rng, 1)[0]
    p_WT = p + rng.normal(scale=0.2, size=(num_targets, 3))
    R_WT = random_rotations(rng, num_targets)
    d0, theta0 = target_distances(p, R, p_WT, R_WT)
    actions = assistance_actions(p, R, p_WT, R_WT, P)
    for t in range(num_targets):  # one pose per target: each step targets a different goal pose
        p1, R1 = apply_twist(p, R, actions[t], 1e-3)
        d1, theta1 = target_distances(p1, R1, p_WT[t:t + 1], R_WT[t:t + 1])
        assert d1[0] < d0[t]
        if theta0[t] < math.pi - 1e-3:  # at exactly π both ways are equally short
            assert theta1[0] < theta0[t]


def test_action_at_target_is_zero_and_finite():
    a = assistance_actions(np.ones(3), rot_x(0.2), np.ones((2, 3)), np.stack([rot_x(0.2)] * 2), P)
    assert np.all(np.isfinite(a))
    np.testing.assert_array_equal(a, 0.0)


def test_action_with_user_twist_is_evaluated_at_lookahead_pose():
    p_WT = np.array([[0.5, 0.1, 0.0], [0.0, 0.3, 0.2]])
    R_WT = np.stack([rot_z(0.5), rot_x(-0.4)])
    twist = np.array([0.1, 0.0, -0.2, 0.2, 0.0, 0.1])
    p1, R1 = apply_twist(np.zeros(3), I3, twist, 0.1)
    with_twist = assistance_actions(np.zeros(3), I3, p_WT, R_WT, P, user_twist=twist)
    np.testing.assert_allclose(with_twist, assistance_actions(p1, R1, p_WT, R_WT, P))


def test_fix_magnitude_far_action():
    a = assistance_actions(np.zeros(3), I3, np.array([[1.0, 0, 0]]), rot_z(1.0)[None],
                           FIX_MAGNITUDE_PARAMS)
    # Translation (1.55 + 0.2)/14 = 0.125; rotation 0.2·(0.2 + 0.3)/0.05 = 2.0 rad/s.
    np.testing.assert_allclose(a[0], [0, 0, 2.0, 0.125, 0, 0], atol=1e-12)


# ---------------------------------------------------------------------------------------------
# Aggregation over goals
# ---------------------------------------------------------------------------------------------

VALUES = np.array([3.0, 0.5, 1.0, 2.0, 0.7, 0.5])
GOALS = np.array([0, 1, 0, 0, 1, 1])


def test_goal_min_and_argmin():
    np.testing.assert_array_equal(goal_min(VALUES, GOALS, 3), [1.0, 0.5, np.inf])
    # Goal 1 ties at 0.5 (targets 1 and 5): the first index wins, like np.argmin.
    np.testing.assert_array_equal(goal_argmin(VALUES, GOALS, 3), [2, 1, -1])


def test_goal_softmin_hand_values_and_limits():
    soft = goal_softmin(VALUES, GOALS, 3, temperature=1.0)
    # Goal 0: −log(e^−1 + e^−2 + e^−3) = −log(0.3678794 + 0.1353353 + 0.0497871)
    #        = −log(0.5530018) = 0.5924
    # Goal 1: −log(2e^−0.5 + e^−0.7) = −log(1.2130613 + 0.4965853) = −log(1.7096466) = −0.5362
    assert soft[0] == pytest.approx(0.5923940, abs=1e-6)
    assert soft[1] == pytest.approx(-0.5362, abs=1e-4)
    assert soft[2] == np.inf
    hard = goal_min(VALUES, GOALS, 3)
    assert np.all(soft[:2] <= hard[:2])
    for temperature in (0.3, 0.1, 0.01):
        assert np.all(goal_softmin(VALUES, GOALS, 3, temperature)[:2] <= hard[:2])
    # τ → 0: the gap is at most τ·log(#targets) (goal 1 ties, so it is exactly τ·log 2 there).
    np.testing.assert_allclose(goal_softmin(VALUES, GOALS, 3, 1e-3)[:2],
                               [1.0, 0.5 - 1e-3 * math.log(2)], atol=1e-9)
    # Large values do not overflow (shifted by the hard min).
    assert goal_softmin(VALUES + 1e4, GOALS, 3, 0.01)[0] == pytest.approx(1e4 + 1.0)


def test_softmin_weights_sum_to_one_per_goal():
    w = softmin_target_weights(VALUES, GOALS, 2, temperature=0.5)
    per_goal = np.zeros(2)
    np.add.at(per_goal, GOALS, w)
    np.testing.assert_allclose(per_goal, 1.0)
    assert w[1] == pytest.approx(w[5])  # equal values, equal weights


def test_evaluate_targets_equals_the_separate_functions():
    rng = np.random.default_rng(3)
    p_WT = rng.normal(scale=0.3, size=(7, 3))
    R_WT = np.stack([rotation_from_rotvec(v) for v in rng.normal(size=(7, 3))])
    p, R = rng.normal(scale=0.3, size=3), rotation_from_rotvec(rng.normal(size=3))
    u = np.array([0.3, -0.1, 0.2, 0.15, -0.05, 0.1])
    V, Q, Q0, a = evaluate_targets(p, R, u, p_WT, R_WT)
    np.testing.assert_allclose(V, huber_value_to_targets(p, R, p_WT, R_WT), rtol=1e-12)
    np.testing.assert_allclose(Q, q_values(p, R, u, p_WT, R_WT), rtol=1e-12)
    np.testing.assert_allclose(Q0, q_values(p, R, np.zeros(6), p_WT, R_WT), rtol=1e-12)
    np.testing.assert_allclose(a, assistance_actions(p, R, p_WT, R_WT, user_twist=u), atol=1e-14)
