"""The protection zone over the table: the hand's support functions, the grasps it lifts, and
the hand driven straight down into the table."""

import dataclasses
import logging

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.systems.analysis import Simulator

from drake_sa.robot.hull import (
    Hull,
    box_shape,
    capsule_shape,
    cylinder_shape,
    lift_above,
    limit_descent,
    lowest_point_height,
    sphere_shape,
    support,
    support_point,
)
from drake_sa.robot.protection_zone import protection_zone, table_top
from drake_sa.robot.reachability import solve_target_ik
from drake_sa.sim.scenario import load_scenario
from drake_sa.sim.station import build_station

DOWN = np.array([0.0, 0.0, -1.0])


def _rx(angle: float) -> np.ndarray:
    return RollPitchYaw(angle, 0.0, 0.0).ToRotationMatrix().matrix()


def test_support_of_each_shape_by_hand():
    # A sphere 10 cm below E, radius 2 cm: it reaches 12 cm down.
    assert support(sphere_shape(np.array([0, 0, -0.1]), 0.02), DOWN) == pytest.approx([0.12])
    # A cylinder 10 cm long, radius 4 cm: axis vertical, half its length; axis horizontal, its
    # radius; tilted 45°, (0.05 + 0.04)·cos 45°.
    for angle, reach in [(0.0, 0.05), (np.pi / 2, 0.04), (np.pi / 4, 0.09 / np.sqrt(2))]:
        shape = cylinder_shape(_rx(angle), np.zeros(3), 0.04, 0.1)
        assert support(shape, DOWN) == pytest.approx([reach])
    # A capsule is a swept sphere: half its length plus the radius when vertical.
    assert support(capsule_shape(np.eye(3), np.zeros(3), 0.01, 0.1), DOWN) == pytest.approx([0.06])
    # A box 20 × 10 × 6 cm turned 90° about x stands on its 10 cm side.
    assert support(box_shape(_rx(np.pi / 2), np.zeros(3), np.array([0.2, 0.1, 0.06])),
                   DOWN) == pytest.approx([0.05])


def test_lift_raises_only_what_reaches_below_the_floor():
    hull = Hull.concatenate([sphere_shape(np.array([0, 0, 0.1]), 0.01),
                                 sphere_shape(np.zeros(3), 0.02)])
    R = np.stack([np.eye(3), _rx(np.pi)])  # E upright, and upside down (the 0.1 m sphere below)
    p = np.array([[0.3, 0.0, 0.05], [0.3, 0.0, 0.30]])
    assert lowest_point_height(hull, R, p) == pytest.approx([0.03, 0.19])
    lifted = lift_above(hull, R, p, 0.2)
    assert lifted == pytest.approx(np.array([[0.3, 0.0, 0.22], [0.3, 0.0, 0.31]]))
    assert lift_above(hull, R, p, 0.0) == pytest.approx(p)  # nothing below 0: unchanged


def test_the_support_point_is_where_the_support_is_reached():
    # The 45° cylinder above: its lowest point is on the lower end face's rim, 0.05·cos 45°
    # behind the centre along the axis and 0.04 out from it in the vertical plane.
    shape = cylinder_shape(_rx(np.pi / 4), np.zeros(3), 0.04, 0.1)
    c, s = np.cos(np.pi / 4), np.sin(np.pi / 4)
    expected = np.array([0.0, 0.05 * s - 0.04 * s, -0.05 * c - 0.04 * c])
    np.testing.assert_allclose(support_point(shape, DOWN), expected, atol=1e-12)
    assert support_point(shape, DOWN) @ DOWN == pytest.approx(support(shape, DOWN)[0])


def test_limit_descent_by_hand():
    hand_down = np.array([0.0, 0.0, 0.0, 0.0, 0.0, -0.2])
    # A point that moves with the hand's vertical velocity, 1 cm above its floor: with a 0.1 s
    # approach it may come down at 0.1 m/s.
    G = np.array([[0.0, 0.0, 0.0, 0.0, 0.0, 1.0]])
    np.testing.assert_allclose(limit_descent(hand_down, G, [-0.1]), [0, 0, 0, 0, 0, -0.1],
                               atol=1e-12)
    # A second point, rising with the hand's x and 1 cm below its floor, must rise at 0.1 m/s.
    G2 = np.vstack([G, [0.0, 0.0, 0.0, 1.0, 0.0, 0.0]])
    np.testing.assert_allclose(limit_descent(hand_down, G2, [-0.1, 0.1]),
                               [0, 0, 0, 0.1, 0, -0.1], atol=1e-12)
    # Far above, or moving up: the twist is kept.
    np.testing.assert_allclose(limit_descent(hand_down, G, [-10.0]), hand_down)
    np.testing.assert_allclose(limit_descent(-hand_down, G, [0.0]), -hand_down)


@pytest.fixture(scope="module")
def jaco():
    logging.disable(logging.WARNING)
    try:
        scenario = load_scenario()
        station = build_station(scenario)
        zone = protection_zone(station.plant, station.scene_graph, scenario.robot, station.robot)
        return scenario, station, zone.hand
    finally:
        logging.disable(logging.NOTSET)


def test_the_hand_hull_is_the_last_link_and_the_six_finger_links(jaco):
    _, _, hull = jaco
    assert len(hull.r) == 7
    # Behind E, the last link's cylinder: 11.5 cm long, centred 10.3 cm back, so it ends
    # 10.3 + 5.75 = 16.05 cm behind E's origin. Ahead, the open finger tips: each tip's capsule
    # (2 cm half length, 8 mm radius) is centred 5 mm ahead and points 10° off the approach,
    # 0.5 + 2·cos 10° + 0.8 = 3.27 cm.
    assert support(hull, np.array([0.0, 0.0, -1.0])).max() == pytest.approx(0.1605, abs=1e-3)
    assert support(hull, np.array([0.0, 0.0, 1.0])).max() == pytest.approx(0.0327, abs=2e-4)


def test_every_grasp_leaves_the_open_hand_above_the_table(jaco):
    scenario, station, hull = jaco
    floor = table_top(station.plant, station.scene_graph)[0][2] + scenario.robot.table_clearance
    for goal in station.goals:
        low = lowest_point_height(hull, goal.R_WT, goal.p_WT)
        assert np.all(low >= floor - 1e-9), goal.name
    # The cup's side grasps were the lowest: they put the fingers 5.4 mm into the top and are
    # now exactly at the floor.
    cup = next(g for g in station.goals if g.name == "cup")
    assert lowest_point_height(hull, cup.R_WT, cup.p_WT).min() == pytest.approx(floor, abs=1e-9)


#: A posture from random use: the hand out front and low, the elbow swung out to the side and
#: down, links 3 and 4 5.3 cm above the protection zone.
ELBOW_LOW = [2.211, 5.159, 1.508, 0.86, 2.891, 4.446, 4.399]


def _drive(table_clearance, q_arm, V, duration):
    """The station alone from ``q_arm`` (None: the hand pointing down 4.7 cm above the table),
    the twist ``V`` held for ``duration``. Returns the lowest the hand got above the table top
    [m], the lowest the other links got, the largest contact force on the arm [N] and the
    following-error restarts."""
    scenario = load_scenario()
    scenario.robot.table_clearance = table_clearance
    station = build_station(scenario)
    zone = protection_zone(station.plant, station.scene_graph,
                           dataclasses.replace(scenario.robot, table_clearance=0.0), station.robot)
    top = zone.z_min
    if q_arm is None:
        # E's approach axis down, its origin 8 cm above the top: the finger tips 3.27 cm below.
        station.q0 = solve_target_ik(station.control_plant, scenario.robot.ee_frame, station.q0,
                                     np.array([0.35, 0.0, top + 0.08]),
                                     np.diag([1.0, -1.0, -1.0]))
    else:
        station.q0 = np.concatenate([q_arm, station.q0[7:]])
    simulator = Simulator(station.diagram)
    root = simulator.get_mutable_context()
    plant = station.plant
    plant_context = plant.GetMyContextFromRoot(root)
    plant.SetPositions(plant_context, station.robot, station.q0)
    # The objects out of the way, on the table's far end, so the arm meets only the table.
    for k, goal in enumerate(station.goals):
        body = plant.GetBodyByName("body", plant.GetModelInstanceByName(goal.name))
        X_WO = plant.GetFreeBodyPose(plant_context, body)
        plant.SetFreeBodyPose(plant_context, body, RigidTransform(
            X_WO.rotation(), [0.9, -0.45 + 0.3 * k, X_WO.translation()[2]]))
    station.initialize(root)
    station.diagram.GetInputPort("V_WE_command").FixValue(root, V)
    X_WE_port = station.diagram.GetOutputPort("X_WE")
    arm = {int(b) for b in plant.GetBodyIndices(station.robot)}
    links = [(plant.GetBodyByName(name), hull) for name, hull in zone.links.items()]
    hand, others, force = np.inf, np.inf, 0.0
    for k in range(1, int(round(duration / 0.02)) + 1):
        simulator.AdvanceTo(k * 0.02)
        X_WE = X_WE_port.Eval(root)
        hand = min(hand, float(lowest_point_height(
            zone.hand, X_WE.rotation().matrix(), X_WE.translation())) - top)
        for body, hull in links:
            X_WL = plant.EvalBodyPoseInWorld(plant_context, body)
            others = min(others, float(lowest_point_height(
                hull, X_WL.rotation().matrix(), X_WL.translation())) - top)
        contacts = plant.get_contact_results_output_port().Eval(plant_context)
        for i in range(contacts.num_point_pair_contacts()):
            info = contacts.point_pair_contact_info(i)
            if {int(info.bodyA_index()), int(info.bodyB_index())} & arm:
                force = max(force, float(np.linalg.norm(info.contact_force())))
    resets = station.diagram.GetOutputPort("following_error_resets").Eval(root)
    return hand, others, force, int(np.asarray(resets).ravel()[0])


def test_a_hand_driven_into_the_table_stops_above_it():
    logging.disable(logging.WARNING)
    try:
        hand, _, force, resets = _drive(0.005, None, [0, 0, 0, 0, 0, -0.1], 1.5)
        unprotected = _drive(None, None, [0, 0, 0, 0, 0, -0.1], 1.5)
    finally:
        logging.disable(logging.NOTSET)
    # With the zone the hand comes to rest at its 5 mm floor, dipping to 3.3 mm as the servo
    # lags the stop; it touches nothing and never lags far enough to restart.
    assert 0.002 <= hand <= 0.0055 and force == 0.0 and resets == 0, (hand, force, resets)
    # Without it the same command presses the hand 1.7 cm into the compliant top at 180 N
    # (slowed down by the contact), with 3 restarts of the following-error guard.
    assert unprotected[0] < -0.01 and unprotected[2] > 100.0 and unprotected[3] > 0, unprotected


@pytest.mark.parametrize("V", [[0, 0, 0, 0, 0, -0.15], [0, 0, 0, 0, 0.15, -0.1]],
                         ids=["down", "down-and-left"])
def test_an_elbow_driven_into_the_table_stops_above_it(V):
    logging.disable(logging.WARNING)
    try:
        hand, links, force, resets = _drive(0.005, ELBOW_LOW, V, 1.5)
        unprotected = _drive(None, ELBOW_LOW, V, 1.5)
    finally:
        logging.disable(logging.NOTSET)
    # With the zone the elbow (links 3 and 4) comes down to its 5 mm floor and stops there,
    # within 0.5 mm, the hand above its own: no contact, no restart.
    assert links >= 0.0045 and hand >= 0.0045 and force == 0.0 and resets == 0, (
        hand, links, force, resets)
    # Without it the elbow is pressed onto the table at 280-440 N, with restarts.
    assert unprotected[1] < 0.0 and unprotected[2] > 100.0 and unprotected[3] > 0, unprotected
