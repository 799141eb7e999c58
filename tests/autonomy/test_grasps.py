"""Tests of the grasp generator and the layout sampler (drake_sa.autonomy.grasps; pure numpy)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drake_sa.autonomy.grasps import (
    FINGER_BOXES_E,
    PALM_CLEARANCE,
    PALM_TO_EE,
    TOP_CLEARANCE,
    WRIST_BOX_E,
    CrowdedLayout,
    ObjectGeometry,
    grasp_kind,
    grasp_targets,
    hand_way_in_clearances,
    sample_layout,
    side_grasps,
    top_grasps,
    way_in_clearances,
)


def rot_z(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def cylinder(radius: float, length: float, p=(0.5, 0.1, None), yaw: float = 0.0):
    z = 0.5 * length if p[2] is None else p[2]
    return ObjectGeometry("cylinder", np.array([radius, length]), np.array([p[0], p[1], z]),
                          rot_z(yaw))


def box(size, p=(0.68, 0.10), yaw: float = 0.0):
    size = np.asarray(size, dtype=float)
    return ObjectGeometry("box", size, np.array([p[0], p[1], 0.5 * size[2]]), rot_z(yaw))


def assert_proper_rotations(R: np.ndarray):
    assert np.allclose(np.swapaxes(R, -1, -2) @ R, np.eye(3), atol=1e-12)
    assert np.allclose(np.linalg.det(R), 1.0, atol=1e-12)


def test_constants():
    # The side-grasp standoff of the 4 cm jar: 0.04 + 0.01 - 0.045 = 0.005 m.
    assert (PALM_TO_EE, PALM_CLEARANCE, TOP_CLEARANCE) == (0.045, 0.01, 0.02)


def test_side_grasps_of_a_cylinder_hand_values():
    # Jar-like cylinder r 0.04, h 0.13, centre (0.5, 0.1, 0.065), 4 yaws 0, 90, 180, 270 deg.
    geometry = cylinder(0.04, 0.13, (0.5, 0.1, 0.065))
    p_WT, R_WT = side_grasps(geometry, 4)
    standoff = 0.04 + PALM_CLEARANCE - PALM_TO_EE
    assert standoff == pytest.approx(0.005)
    # The target sits `standoff` back from the centre along the approach, at half height.
    np.testing.assert_allclose(p_WT, [
        [0.495, 0.100, 0.065],   # approach +x
        [0.500, 0.095, 0.065],   # approach +y
        [0.505, 0.100, 0.065],   # approach -x
        [0.500, 0.105, 0.065],   # approach -y
    ], atol=1e-12)
    # Columns x_E (closing), y_E, z_E (approach); y_E = z_E × x_E is up for every yaw.
    expected = np.array([
        [[0, 1, 0], [0, 0, 1], [1, 0, 0]],
        [[-1, 0, 0], [0, 0, 1], [0, 1, 0]],
        [[0, -1, 0], [0, 0, 1], [-1, 0, 0]],
        [[1, 0, 0], [0, 0, 1], [0, -1, 0]],
    ], dtype=float)  # rows: x_E, y_E, z_E
    np.testing.assert_allclose(np.swapaxes(R_WT, 1, 2), expected, atol=1e-12)
    assert_proper_rotations(R_WT)


def test_side_grasps_general_count_are_consistent():
    geometry = cylinder(0.06, 0.2, (0.66, -0.22, 0.1))
    p_WT, R_WT = side_grasps(geometry, 8)
    assert p_WT.shape == (8, 3) and R_WT.shape == (8, 3, 3)
    assert_proper_rotations(R_WT)
    z_E, x_E, y_E = R_WT[:, :, 2], R_WT[:, :, 0], R_WT[:, :, 1]
    np.testing.assert_allclose(y_E, np.tile([0, 0, 1], (8, 1)), atol=1e-12)
    # The palm (PALM_TO_EE behind the target along z_E) is PALM_CLEARANCE from the surface.
    palm = p_WT - PALM_TO_EE * z_E
    np.testing.assert_allclose(np.linalg.norm(palm[:, :2] - [0.66, -0.22], axis=1),
                               0.06 + PALM_CLEARANCE, atol=1e-12)
    # Approaches point at the axis; yaws are 45 degrees apart.
    np.testing.assert_allclose(np.degrees(np.arctan2(z_E[:, 1], z_E[:, 0])) % 360,
                               np.arange(8) * 45.0, atol=1e-9)
    np.testing.assert_allclose(p_WT[:, 2], 0.1)
    np.testing.assert_allclose(np.einsum("ij,ij->i", x_E, z_E), 0.0, atol=1e-12)


def test_top_grasps_of_a_box_across_its_short_side():
    # Phone-like box 0.075 x 0.15 x 0.012 at (0.68, 0.10), yawed 20 degrees.
    psi = math.radians(20.0)
    geometry = box([0.075, 0.15, 0.012], yaw=psi)
    p_WT, R_WT = top_grasps(geometry, 8)  # count is irrelevant for boxes: always 2 targets
    assert p_WT.shape == (2, 3)
    # Both at the top centre, TOP_CLEARANCE above the top face: z = 0.012 + 0.02 = 0.032.
    np.testing.assert_allclose(p_WT, [[0.68, 0.10, 0.032]] * 2, atol=1e-12)
    c, s = math.cos(psi), math.sin(psi)
    # x_E = ±(box x axis) = ±(c, s, 0); z_E = down; y_E = z_E × x_E = ±(s, -c, 0).
    np.testing.assert_allclose(R_WT[0], [[c, s, 0], [s, -c, 0], [0, 0, -1]], atol=1e-12)
    np.testing.assert_allclose(R_WT[1], [[-c, -s, 0], [-s, c, 0], [0, 0, -1]], atol=1e-12)
    assert_proper_rotations(R_WT)


def test_top_grasps_of_a_box_long_in_x_close_along_y():
    geometry = box([0.20, 0.06, 0.05], p=(0.6, 0.0))
    p_WT, R_WT = top_grasps(geometry, 4)
    np.testing.assert_allclose(p_WT, [[0.6, 0.0, 0.07]] * 2, atol=1e-12)  # 0.05 + 0.02
    np.testing.assert_allclose(R_WT[:, :, 0], [[0, 1, 0], [0, -1, 0]], atol=1e-12)
    np.testing.assert_allclose(R_WT[:, :, 2], [[0, 0, -1]] * 2, atol=1e-12)
    assert_proper_rotations(R_WT)


def test_top_grasps_of_a_bowl_at_its_rim():
    # Bowl-like cylinder r 0.08, h 0.06 at (0.6, 0.0): rim points at radius 0.08, z 0.06 + 0.02.
    geometry = cylinder(0.08, 0.06, (0.6, 0.0, 0.03))
    p_WT, R_WT = top_grasps(geometry, 4)
    np.testing.assert_allclose(p_WT, [
        [0.68, 0.00, 0.08],
        [0.60, 0.08, 0.08],
        [0.52, 0.00, 0.08],
        [0.60, -0.08, 0.08],
    ], atol=1e-12)
    # Fingers close radially across the rim; the palm faces down.
    np.testing.assert_allclose(R_WT[:, :, 0], [[1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0]],
                               atol=1e-12)
    np.testing.assert_allclose(R_WT[:, :, 2], [[0, 0, -1]] * 4, atol=1e-12)
    # y_E = z_E × x_E: for x_E = +x, (0,0,-1) × (1,0,0) = (0,-1,0).
    np.testing.assert_allclose(R_WT[0, :, 1], [0, -1, 0], atol=1e-12)
    assert_proper_rotations(R_WT)


def test_grasp_kind_rules():
    # Side for a cylinder at least 1.5 radii tall, top otherwise and for every box.
    assert grasp_kind(cylinder(0.04, 0.13)) == "side"    # jar
    assert grasp_kind(cylinder(0.04, 0.10)) == "side"    # cup
    assert grasp_kind(cylinder(0.06, 0.20)) == "side"    # pitcher
    assert grasp_kind(cylinder(0.04, 0.06)) == "side"    # exactly 1.5 r
    assert grasp_kind(cylinder(0.04, 0.0599)) == "top"
    assert grasp_kind(cylinder(0.08, 0.06)) == "top"     # bowl
    assert grasp_kind(box([0.075, 0.15, 0.012])) == "top"  # phone
    assert grasp_kind(box([0.05, 0.05, 0.30])) == "top"    # even a tall box


def test_grasp_targets_dispatch():
    jar, bowl = cylinder(0.04, 0.13), cylinder(0.08, 0.06)
    for geometry, kind, function in [(jar, "auto", side_grasps), (jar, "side", side_grasps),
                                     (jar, "top", top_grasps), (bowl, "auto", top_grasps),
                                     (bowl, "side", side_grasps)]:
        p, R = grasp_targets(geometry, kind, 6)
        p_expected, R_expected = function(geometry, 6)
        np.testing.assert_array_equal(p, p_expected)
        np.testing.assert_array_equal(R, R_expected)


def test_side_grasps_of_a_box_use_half_its_short_side():
    geometry = box([0.06, 0.10, 0.20], p=(0.6, 0.0))
    p_WT, _ = side_grasps(geometry, 2)
    standoff = 0.03 + PALM_CLEARANCE - PALM_TO_EE  # = -0.005: the target is past the centre
    np.testing.assert_allclose(p_WT, [[0.6 - standoff, 0, 0.1], [0.6 + standoff, 0, 0.1]],
                               atol=1e-12)


def test_footprint_radius_and_top():
    assert cylinder(0.04, 0.13).footprint_radius == 0.04
    assert box([0.06, 0.08, 0.01]).footprint_radius == pytest.approx(0.05)  # half of 0.1
    assert cylinder(0.04, 0.13, (0, 0, 0.065)).top_z == pytest.approx(0.13)
    assert box([0.06, 0.08, 0.012]).top_z == pytest.approx(0.012)


# --- sample_layout ---------------------------------------------------------------------------

RADII = np.array([0.04, 0.0839, 0.06, 0.04])  # jar, phone, pitcher, cup
REGION_MIN, REGION_MAX = np.array([0.48, -0.32]), np.array([0.76, 0.32])


@pytest.mark.parametrize("seed", range(20))
def test_layout_has_no_overlaps_and_stays_in_region(seed):
    rng = np.random.default_rng(seed)
    xy, yaw = sample_layout(rng, RADII, REGION_MIN, REGION_MAX, 0.05)
    assert xy.shape == (4, 2) and yaw.shape == (4,)
    assert np.all(np.isfinite(xy))
    assert np.all(xy - RADII[:, None] >= REGION_MIN - 1e-12)
    assert np.all(xy + RADII[:, None] <= REGION_MAX + 1e-12)
    for i in range(4):
        for j in range(i + 1, 4):
            gap = np.linalg.norm(xy[i] - xy[j]) - RADII[i] - RADII[j]
            assert gap >= 0.05
    assert np.all((-np.pi <= yaw) & (yaw <= np.pi))


def test_layout_is_deterministic_for_a_seed():
    a = sample_layout(np.random.default_rng(7), RADII, REGION_MIN, REGION_MAX, 0.05)
    b = sample_layout(np.random.default_rng(7), RADII, REGION_MIN, REGION_MAX, 0.05)
    c = sample_layout(np.random.default_rng(8), RADII, REGION_MIN, REGION_MAX, 0.05)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    assert not np.allclose(a[0], c[0])


def test_layout_exact_fit_of_one_object():
    # A circle of radius 0.1 in a 0.2 x 0.2 region has exactly one place: the centre.
    xy, _ = sample_layout(np.random.default_rng(0), [0.1], [0.0, 0.0], [0.2, 0.2], 0.05)
    np.testing.assert_allclose(xy, [[0.1, 0.1]])


def test_layout_object_larger_than_region():
    with pytest.raises(ValueError, match=r"an object of footprint radius 0\.200 m does not fit "
                                         r"in the layout region \[0\.0, 0\.0\]\.\.\[0\.3, 0\.3\]"):
        sample_layout(np.random.default_rng(0), [0.05, 0.2], [0.0, 0.0], [0.3, 0.3], 0.01)


def test_layout_too_many_objects():
    # 5 cm objects in a 0.2 x 0.2 region: centres lie in a 0.1 m square (diagonal 0.141 m) but
    # must be 0.05 + 0.05 + 0.05 = 0.15 m apart, so not even a second one fits.
    with pytest.raises(CrowdedLayout, match=r"could not place 5 objects 0\.05 m apart in the "
                                            r"layout region after 50 tries each"):
        sample_layout(np.random.default_rng(0), [0.05] * 5, [0.0, 0.0], [0.2, 0.2], 0.05,
                      max_tries=50)


# The wrist's way in. A side grasp from +x at (0.75, 0, 0.05): x_E = +y, y_E = up, z_E = +x. The
# wrist box, x_E, y_E in ±0.041 and z_E in [-0.161, -0.044], swept back 0.08 to the pre-grasp,
# covers x in [0.509, 0.706] (centre 0.6075, half 0.0985), y in ±0.041, z in [0.009, 0.091].
SIDE_FROM_X = (np.array([[0.75, 0.0, 0.05]]),
               np.array([[[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]]))


def test_the_wrist_box_constant():
    np.testing.assert_array_equal(WRIST_BOX_E, [[-0.041, -0.041, -0.161], [0.041, 0.041, -0.044]])


@pytest.mark.parametrize(("xy", "expected"), [
    ((0.60, 0.10), 0.059 - 0.04),          # beside the wrist: 0.10 - 0.041 out along y
    ((0.60, 0.00), -0.041 - 0.04),         # in the way: its centre 0.041 inside the box
    ((0.80, 0.00), 0.80 - 0.706 - 0.04),   # beyond the grasp
    ((0.45, 0.08), math.hypot(0.059, 0.039) - 0.04),  # off the box's back corner
])
def test_way_in_clearance_of_a_jar_by_hand(xy, expected):
    jar = cylinder(0.04, 0.13, (*xy, 0.065))
    assert way_in_clearances(*SIDE_FROM_X, [jar])[0, 0] == pytest.approx(expected, abs=1e-12)


def test_the_way_in_reaches_back_to_the_pre_grasp():
    # A jar 0.209 behind the grasp: clear of the wrist at the grasp (its back end at 0.589), in
    # the way at the pre-grasp (at 0.509).
    jar = cylinder(0.04, 0.13, (0.50, 0.0, 0.065))
    assert way_in_clearances(*SIDE_FROM_X, [jar], standoff=0.0)[0, 0] == pytest.approx(0.049)
    assert way_in_clearances(*SIDE_FROM_X, [jar])[0, 0] == pytest.approx(-0.031)


def test_a_flat_box_under_the_wrist_counts_by_its_height():
    # A phone 7.5 x 15 cm under the wrist: footprints overlapping, so the heights decide; the
    # wrist's bottom is at 0.05 - 0.041 = 0.009.
    phone = box([0.075, 0.15, 0.012], (0.62, 0.0))
    thinner = box([0.075, 0.15, 0.008], (0.62, 0.0))
    np.testing.assert_allclose(way_in_clearances(*SIDE_FROM_X, [phone, thinner]),
                               [[0.009 - 0.012, 0.009 - 0.008]], atol=1e-12)


def test_a_box_counts_by_its_rectangle_not_its_covering_circle():
    # Turned 90 degrees at y = 0.12, the phone's half extents along x, y are 0.075, 0.0375: the
    # gap along y is 0.12 - 0.041 - 0.0375 = 0.0415, although its covering circle (radius
    # 0.084) reaches into the wrist's way.
    phone = box([0.075, 0.15, 0.012], (0.62, 0.12), yaw=math.pi / 2)
    assert phone.footprint_radius > 0.12 - 0.041
    assert way_in_clearances(*SIDE_FROM_X, [phone])[0, 0] == pytest.approx(0.0415, abs=1e-12)


def test_way_in_clearance_is_the_same_in_any_direction():
    # Approach at 45 degrees; the jar (r 0.02) 0.15 back along the approach and 0.07 along the
    # closing axis: 0.07 - 0.041 = 0.029 outside the box sideways, inside it along the approach
    # (0.15 vs the centre 0.1425 ± 0.0985): 0.029 - 0.02.
    R_T = rot_z(math.pi / 4) @ SIDE_FROM_X[1][0]
    p_T = np.array([0.75, 0.0, 0.05])
    p_O = p_T - 0.15 * R_T[:, 2] + 0.07 * R_T[:, 0]
    jar = cylinder(0.02, 0.13, (p_O[0], p_O[1], 0.065))
    assert way_in_clearances(p_T, R_T, [jar])[0, 0] == pytest.approx(0.009, abs=1e-12)


def test_a_top_grasp_clears_what_is_lower_than_its_wrist():
    # From above at (0.70, 0.05, 0.032): z_E down, so the swept wrist spans z 0.032 + 0.044 =
    # 0.076 to 0.032 + 0.241 = 0.273 over x 0.70 ± 0.041, y 0.05 ± 0.041.
    R_T = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])
    p_T = np.array([0.70, 0.05, 0.032])
    jar = cylinder(0.04, 0.13, (0.70, 0.05, 0.065))   # top 0.13: under the wrist
    cup = cylinder(0.04, 0.06, (0.70, 0.05, 0.03))    # top 0.06: below it
    np.testing.assert_allclose(way_in_clearances(p_T, R_T, [jar, cup]),
                               [[0.076 - 0.13, 0.076 - 0.06]], atol=1e-12)


def test_way_in_needs_a_vertical_axis():
    tilted = rot_z(0.3) @ np.array([[1.0, 0.0, 0.0], [0.0, 0.8, -0.6], [0.0, 0.6, 0.8]])
    with pytest.raises(ValueError, match="vertical"):
        way_in_clearances(np.zeros(3), tilted, [cylinder(0.04, 0.13)])


def test_a_finger_coming_down_onto_a_taller_neighbour_blocks_a_top_grasp():
    # A cup's rim (r 4 cm, 10 cm tall) 4 cm from a 13 cm jar, as a randomised table once had:
    # its rim grasp facing the jar (yaw π, at x = 0.681) keeps the wrist 2 cm above the jar's
    # top, but finger 1, 2.3-7.9 cm out along x_E = −x, spans x 0.602-0.658 and comes down to
    # z = 0.12 − 0.033 = 0.087, onto the jar (to x 0.641, top 0.13): its footprint reaches the
    # jar's centre line (gap 0.001 − 0.04). The hand then hung on the jar 2-3 cm above the grasp.
    cup = cylinder(0.04, 0.10, (0.721, 0.137, 0.05))
    jar = cylinder(0.04, 0.13, (0.601, 0.144, 0.065))
    p_WT, R_WT = top_grasps(cup, 8)
    facing = 4
    assert p_WT[facing] == pytest.approx([0.681, 0.137, 0.12], abs=1e-9)
    assert way_in_clearances(p_WT[facing], R_WT[facing], [jar])[0, 0] > 0.0
    hand = hand_way_in_clearances(p_WT, R_WT, [jar])[:, 0]
    assert hand[facing] == pytest.approx(0.00108 - 0.04, abs=1e-3)
    # The grasps on the far side of the cup stay, the fingers well clear of the jar.
    assert np.all(hand[[0, 1, 7]] > 0.0)
    # From the side a finger brushing a neighbour shoves it aside: only the wrist counts. A 2 cm
    # block at (0.75, 0.05), 6 cm tall, stands in finger 1's way into SIDE_FROM_X (x_E = +y:
    # y 0.022-0.079; y_E = up: z 0.043-0.065; swept along x 0.615-0.783) but 3.4 cm beyond the
    # wrist's (x to 0.706).
    p_side, R_side = SIDE_FROM_X
    block = box([0.02, 0.02, 0.06], (0.75, 0.05))
    assert way_in_clearances(p_side, R_side, [block], box_E=FINGER_BOXES_E[0])[0, 0] < 0.0
    wrist = way_in_clearances(p_side, R_side, [block])[0, 0]
    assert wrist == pytest.approx(0.74 - 0.706, abs=1e-9)
    assert hand_way_in_clearances(p_side, R_side, [block])[0, 0] == wrist
