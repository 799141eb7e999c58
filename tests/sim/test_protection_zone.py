"""The protection zone over the table: the hand's support functions, the grasps it lifts, and
the hand driven straight down into the table."""

import logging

import numpy as np
import pytest
from pydrake.math import RollPitchYaw
from pydrake.systems.analysis import Simulator

from drake_sa.sim.hand_hull import (
    HandHull,
    box_shape,
    capsule_shape,
    cylinder_shape,
    lift_above,
    lowest_point_height,
    sphere_shape,
    support,
)
from drake_sa.sim.reachability import solve_target_ik
from drake_sa.sim.scenario import load_scenario
from drake_sa.sim.station import build_station, hand_hull, table_top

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
    hull = HandHull.concatenate([sphere_shape(np.array([0, 0, 0.1]), 0.01),
                                 sphere_shape(np.zeros(3), 0.02)])
    R = np.stack([np.eye(3), _rx(np.pi)])  # E upright, and upside down (the 0.1 m sphere below)
    p = np.array([[0.3, 0.0, 0.05], [0.3, 0.0, 0.30]])
    assert lowest_point_height(hull, R, p) == pytest.approx([0.03, 0.19])
    lifted = lift_above(hull, R, p, 0.2)
    assert lifted == pytest.approx(np.array([[0.3, 0.0, 0.22], [0.3, 0.0, 0.31]]))
    assert lift_above(hull, R, p, 0.0) == pytest.approx(p)  # nothing below 0: unchanged


@pytest.fixture(scope="module")
def jaco():
    logging.disable(logging.WARNING)
    try:
        scenario = load_scenario()
        station = build_station(scenario)
        return scenario, station, hand_hull(station.plant, station.scene_graph,
                                            scenario.robot.ee_frame, station.robot)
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


def _press_down(table_clearance):
    """The station alone, the hand pointing down 4.7 cm above the table and driven straight
    down at 0.1 m/s for 1.5 s. Returns the lowest the hand got above the table top [m], the
    largest contact force on the arm [N] and the following-error restarts."""
    scenario = load_scenario()
    scenario.robot.table_clearance = table_clearance
    station = build_station(scenario)
    hull = hand_hull(station.plant, station.scene_graph, scenario.robot.ee_frame, station.robot)
    top = table_top(station.plant, station.scene_graph)[0][2]
    # E's approach axis down, its origin 8 cm above the top: the finger tips 3.27 cm below it.
    station.q0 = solve_target_ik(station.control_plant, scenario.robot.ee_frame, station.q0,
                                 np.array([0.35, 0.0, top + 0.08]), np.diag([1.0, -1.0, -1.0]))
    simulator = Simulator(station.diagram)
    root = simulator.get_mutable_context()
    plant = station.plant
    plant_context = plant.GetMyContextFromRoot(root)
    plant.SetPositions(plant_context, station.robot, station.q0)
    station.initialize(root)
    station.diagram.GetInputPort("V_WE_command").FixValue(root, [0, 0, 0, 0, 0, -0.1])
    X_WE_port = station.diagram.GetOutputPort("X_WE")
    arm = {int(b) for b in plant.GetBodyIndices(station.robot)}
    lowest, force = np.inf, 0.0
    for k in range(1, 76):
        simulator.AdvanceTo(k * 0.02)
        X_WE = X_WE_port.Eval(root)
        lowest = min(lowest, float(lowest_point_height(
            hull, X_WE.rotation().matrix(), X_WE.translation())) - top)
        contacts = plant.get_contact_results_output_port().Eval(plant_context)
        for i in range(contacts.num_point_pair_contacts()):
            info = contacts.point_pair_contact_info(i)
            if {int(info.bodyA_index()), int(info.bodyB_index())} & arm:
                force = max(force, float(np.linalg.norm(info.contact_force())))
    resets = station.diagram.GetOutputPort("following_error_resets").Eval(root)
    return lowest, force, int(np.asarray(resets).ravel()[0])


def test_a_hand_driven_into_the_table_stops_above_it():
    logging.disable(logging.WARNING)
    try:
        lowest, force, resets = _press_down(0.005)
        unprotected = _press_down(None)
    finally:
        logging.disable(logging.NOTSET)
    # With the zone the hand comes to rest at its 5 mm floor, dipping to 3.3 mm as the servo
    # lags the stop; it touches nothing and never lags far enough to restart.
    assert 0.002 <= lowest <= 0.0055 and force == 0.0 and resets == 0, (lowest, force, resets)
    # Without it the same command presses the hand 3.5 cm into the compliant top at 290 N,
    # with 9 restarts of the following-error guard.
    assert unprotected[0] < -0.02 and unprotected[1] > 100.0 and unprotected[2] > 0, unprotected
