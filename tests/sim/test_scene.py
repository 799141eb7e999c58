"""Tests of the station's scene: what build_station puts on the table and whether the arm can
reach it, for the default scenario and for randomised layouts."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest
from pydrake.geometry import Box, Capsule, Cylinder
from pydrake.multibody.math import SpatialVelocity

from drake_sa.autonomy.grasps import FINGER_BOXES_E, WRIST_BOX_E, hand_way_in_clearances
from drake_sa.common.rotations import rotation_angle
from drake_sa.robot.reachability import ANGLE_TOLERANCE, POSITION_TOLERANCE, solve_target_ik
from drake_sa.sim.scenario import load_scenario
from drake_sa.sim.station import Station, build_station
from tests.support import REPO

#: Marker ids of models/scene/README.md: the table's 0-5 and one on each object's top face.
TABLE_MARKER_IDS = range(6)
OBJECT_MARKER_IDS = {"jar": 10, "phone": 11, "pitcher": 12, "cup": 13, "bowl": 14}
#: Table markers' xy in the table frame (README), 0.5 mm above the top.
TABLE_MARKER_XY = {0: (-0.32, -0.51), 1: (0.0, -0.51), 2: (0.32, -0.51),
                   3: (-0.32, 0.51), 4: (0.0, 0.51), 5: (0.32, 0.51)}
MARKER_LIFT = 0.0005
#: The pitcher's handle sticks out of its footprint circle by 0.072 + 0.015 - 0.06 = 0.027 m,
#: so with min_gap 0.05 the real shapes stay at least 0.023 m apart.
MIN_TRUE_DISTANCE = 0.02
#: Solver feasibility slack on top of the IK tolerances (SNOPT meets constraints to ~1e-8).
IK_SLACK_POSITION, IK_SLACK_ANGLE = 1e-6, np.radians(1e-4)
RANDOM_SEEDS = (1, 2, 3)


@pytest.fixture(scope="module")
def scenario():
    return load_scenario()


@pytest.fixture(scope="module")
def station(scenario) -> Station:
    return build_station(scenario)


@pytest.fixture(scope="module")
def random_stations(scenario) -> dict[int, Station]:
    """One station per seed with the layout randomised (built once per module)."""
    stations = {}
    for seed in RANDOM_SEEDS:
        randomized = dataclasses.replace(
            scenario, seed=seed, layout=dataclasses.replace(scenario.layout, randomize=True))
        stations[seed] = build_station(randomized)
    return stations


@pytest.fixture(scope="module")
def dense_station() -> Station:
    """The dense table at its own seed 0."""
    return build_station(load_scenario(REPO / "diagrams" / "dense.yaml"))


def xy_of(station: Station) -> np.ndarray:
    return np.array([g.geometry.p_WG[:2] for g in station.goals])


def table_top(station: Station) -> tuple[np.ndarray, np.ndarray, float]:
    """xy corners and the height of the table top's upper face, from its `top` collision box."""
    plant, inspector = station.plant, station.scene_graph.model_inspector()
    body = plant.GetBodyByName("body", plant.GetModelInstanceByName("table"))
    context = plant.CreateDefaultContext()
    X_WB = plant.EvalBodyPoseInWorld(context, body)
    for geometry_id in plant.GetCollisionGeometriesForBody(body):
        if inspector.GetName(geometry_id).split("::")[-1] == "top":
            shape = inspector.GetShape(geometry_id)
            assert isinstance(shape, Box)
            X_WG = X_WB @ inspector.GetPoseInFrame(geometry_id)
            assert np.allclose(X_WG.rotation().matrix(), np.eye(3))
            half = 0.5 * np.array(shape.size())
            center = X_WG.translation()
            return center[:2] - half[:2], center[:2] + half[:2], center[2] + half[2]
    raise AssertionError("the table has no `top` collision geometry")


def object_pair_distances(station: Station, max_distance: float) -> dict[tuple[str, str], float]:
    """Smallest signed distance between the collision geometries of each two goal objects
    (only pairs closer than max_distance)."""
    plant = station.plant
    context = station.diagram.CreateDefaultContext()
    station.initialize(context)
    query = station.diagram.GetOutputPort("query_object").Eval(context)
    inspector = query.inspector()
    goal_names = {g.name for g in station.goals}
    closest: dict[tuple[str, str], float] = {}
    for pair in query.ComputeSignedDistancePairwiseClosestPoints(max_distance):
        names = tuple(sorted(plant.GetModelInstanceName(
            plant.GetBodyFromFrameId(inspector.GetFrameId(g)).model_instance())
            for g in (pair.id_A, pair.id_B)))
        if names[0] != names[1] and set(names) <= goal_names:
            closest[names] = min(closest.get(names, np.inf), pair.distance)
    return closest


def assert_no_overlaps(station: Station, min_gap: float):
    goals = station.goals
    for a, b in itertools.combinations(goals, 2):
        gap = (np.linalg.norm(a.geometry.p_WG[:2] - b.geometry.p_WG[:2])
               - a.geometry.footprint_radius - b.geometry.footprint_radius)
        assert gap >= min_gap - 1e-12, (a.name, b.name, gap)
    # The real shapes (handle and all) are apart too.
    assert object_pair_distances(station, MIN_TRUE_DISTANCE) == {}


def assert_targets_reachable(station: Station, ee_frame: str):
    plant = station.control_plant
    context = plant.CreateDefaultContext()
    frame_E = plant.GetFrameByName(ee_frame)
    lower, upper = plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()
    for goal in station.goals:
        assert len(goal.p_WT) >= 1, goal.name
        for p_WT, R_WT in zip(goal.p_WT, goal.R_WT):
            q = solve_target_ik(plant, ee_frame, station.q0, p_WT, R_WT)
            assert q is not None, (goal.name, p_WT)
            assert np.all((lower <= q) & (q <= upper))
            plant.SetPositions(context, q)
            X_WE = frame_E.CalcPoseInWorld(context)
            assert np.linalg.norm(X_WE.translation() - p_WT) <= POSITION_TOLERANCE + \
                IK_SLACK_POSITION
            assert rotation_angle(X_WE.rotation().matrix(), R_WT) <= ANGLE_TOLERANCE + \
                IK_SLACK_ANGLE


# --- The default scenario --------------------------------------------------------------------

def test_models_are_in_the_plant(station, scenario):
    plant = station.plant
    for name in ["jaco", "table", "floor", "jar", "phone", "pitcher", "cup"]:
        assert plant.HasModelInstanceNamed(name), name
    assert [g.name for g in station.goals] == ["jar", "phone", "pitcher", "cup"]
    assert plant.GetModelInstanceName(station.robot) == "jaco"
    assert plant.time_step() == 0.002
    assert station.control_plant.num_positions() == 10  # 7 arm joints + 3 fingers


def test_every_marker_is_present_where_the_readme_says(station):
    plant = station.plant
    context = plant.CreateDefaultContext()
    table = plant.GetModelInstanceByName("table")
    # The table is welded at (0.55, 0, 0) with no rotation.
    for marker_id in TABLE_MARKER_IDS:
        frame = plant.GetFrameByName(f"marker_{marker_id:02d}", table)
        x, y = TABLE_MARKER_XY[marker_id]
        np.testing.assert_allclose(frame.CalcPoseInWorld(context).translation(),
                                   [0.55 + x, y, MARKER_LIFT], atol=1e-12)
    for goal in station.goals:
        instance = plant.GetModelInstanceByName(goal.name)
        frame = plant.GetFrameByName(f"marker_{OBJECT_MARKER_IDS[goal.name]}", instance)
        X_WM = frame.CalcPoseInWorld(context)
        # Centred on the top face, its normal up.
        np.testing.assert_allclose(X_WM.translation(),
                                   [*goal.geometry.p_WG[:2], goal.geometry.top_z + MARKER_LIFT],
                                   atol=1e-9)
        np.testing.assert_allclose(X_WM.rotation().matrix()[:, 2], [0, 0, 1], atol=1e-12)


def test_goal_geometry_matches_the_models(station):
    by_name = {g.name: g.geometry for g in station.goals}
    expected = {"jar": ("cylinder", [0.04, 0.13], [0.58, 0.22]),
                "phone": ("box", [0.075, 0.15, 0.012], [0.70, 0.04]),
                "pitcher": ("cylinder", [0.06, 0.20], [0.72, -0.24]),
                "cup": ("cylinder", [0.04, 0.10], [0.57, -0.10])}
    for name, (kind, size, xy) in expected.items():
        assert by_name[name].kind == kind
        np.testing.assert_allclose(by_name[name].size, size)
        np.testing.assert_allclose(by_name[name].p_WG[:2], xy, atol=1e-12)
    # The phone is yawed 20 degrees in default.yaml.
    psi = np.radians(20.0)
    np.testing.assert_allclose(by_name["phone"].R_WG[:, 0], [np.cos(psi), np.sin(psi), 0],
                               atol=1e-12)


def test_objects_do_not_overlap(station, scenario):
    assert_no_overlaps(station, scenario.layout.min_gap)


def test_objects_stand_on_the_table_top(station):
    lo, hi, top_z = table_top(station)
    # Table top 0.8 x 1.2 centred at (0.55, 0), upper face at z = 0.
    np.testing.assert_allclose(lo, [0.15, -0.6], atol=1e-12)
    np.testing.assert_allclose(hi, [0.95, 0.6], atol=1e-12)
    assert top_z == pytest.approx(0.0, abs=1e-12)
    for goal in station.goals:
        g = goal.geometry
        height = g.size[1] if g.kind == "cylinder" else g.size[2]
        bottom = g.p_WG[2] - 0.5 * height
        assert bottom == pytest.approx(top_z, abs=1e-3), goal.name
        assert np.all(g.p_WG[:2] - g.footprint_radius >= lo), goal.name
        assert np.all(g.p_WG[:2] + g.footprint_radius <= hi), goal.name


def test_an_object_knocked_off_the_table_comes_to_rest_on_the_floor(station):
    """Without a floor it falls (and, spinning, eventually blows up): the study saw it once."""
    from pydrake.math import RigidTransform, RollPitchYaw
    from pydrake.systems.analysis import Simulator

    simulator = Simulator(station.diagram)
    context = simulator.get_mutable_context()
    station.initialize(context)
    station.diagram.GetInputPort("V_WE_command").FixValue(
        station.diagram.GetMyContextFromRoot(context), np.zeros(6))
    plant = station.plant
    plant_context = plant.GetMyContextFromRoot(context)
    phone = plant.GetBodyByName("body", plant.GetModelInstanceByName("phone"))
    # Past the table's far edge (x = 0.95), tumbling as a flung object does.
    plant.SetFreeBodyPose(plant_context, phone, RigidTransform(RollPitchYaw(0.3, 0.2, 0.0),
                                                               [1.2, 0.0, 0.1]))
    plant.SetFreeBodySpatialVelocity(plant_context, phone, SpatialVelocity(
        np.array([0.0, 5.0, 30.0]), np.array([1.0, 0.0, 0.0])))
    simulator.AdvanceTo(2.0)
    X_WB = plant.EvalBodyPoseInWorld(plant_context, phone)
    V_WB = plant.EvalBodySpatialVelocityInWorld(plant_context, phone)
    # The phone (12 mm thick) lies on the floor 0.74 m below the table top, at rest.
    assert X_WB.translation()[2] == pytest.approx(-0.74, abs=0.02)
    assert np.linalg.norm(V_WB.translational()) < 0.05
    assert np.linalg.norm(V_WB.rotational()) < 0.5


def test_the_layout_seed_overrides_the_scenario_seed(scenario):
    randomized = dataclasses.replace(scenario.layout, randomize=True, seed=5)
    a = build_station(dataclasses.replace(scenario, seed=1, layout=randomized))
    b = build_station(dataclasses.replace(scenario, seed=2, layout=randomized))
    c = build_station(dataclasses.replace(scenario, seed=5, layout=dataclasses.replace(
        randomized, seed=None)))
    np.testing.assert_array_equal(xy_of(a), xy_of(b))
    np.testing.assert_array_equal(xy_of(a), xy_of(c))


def test_every_goal_keeps_reachable_targets(station, scenario):
    # Kept targets with the arm's 8 side yaws (cylinders) or 2 top grasps (phone):
    counts = {g.name: len(g.p_WT) for g in station.goals}
    assert all(1 <= n <= (2 if name == "phone" else 8) for name, n in counts.items()), counts
    assert counts["phone"] == 2
    assert_targets_reachable(station, scenario.robot.ee_frame)


def test_initial_configuration_within_joint_limits(station, scenario):
    plant = station.plant
    lower = plant.GetPositionsFromArray(station.robot, plant.GetPositionLowerLimits())
    upper = plant.GetPositionsFromArray(station.robot, plant.GetPositionUpperLimits())
    q0 = station.q0
    assert np.all((lower <= q0) & (q0 <= upper))
    # q0 is the home posture of default.yaml, fingers open.
    np.testing.assert_allclose(q0, [1.026, 3.441, 2.431, 1.053, 5.815, 3.958, 3.673, 0, 0, 0])
    # Joints 2, 4 and 6 (the ones with limits) are well inside them.
    for i in (1, 3, 5):
        assert lower[i] + 0.1 < q0[i] < upper[i] - 0.1


def test_actuators_have_the_scenario_gains(station, scenario):
    plant = station.plant
    actuators = [plant.get_joint_actuator(i) for i in plant.GetJointActuatorIndices(station.robot)]
    assert len(actuators) == 10
    assert all(a.has_controller() for a in actuators)
    np.testing.assert_array_equal([a.get_controller_gains().p for a in actuators],
                                  scenario.robot.kp)
    np.testing.assert_array_equal([a.get_controller_gains().d for a in actuators],
                                  scenario.robot.kd)
    assert scenario.robot.kp[1] == 800.0 and scenario.robot.kd[1] == 80.0  # joint 2


# --- Randomised layouts ----------------------------------------------------------------------

def test_layouts_differ_between_seeds(random_stations, station):
    layouts = [xy_of(s) for s in random_stations.values()] + [xy_of(station)]
    for a, b in itertools.combinations(layouts, 2):
        assert np.max(np.abs(a - b)) > 0.01


def test_layout_is_identical_for_the_same_seed(random_stations, scenario):
    seed = RANDOM_SEEDS[0]
    again = build_station(dataclasses.replace(
        scenario, seed=seed, layout=dataclasses.replace(scenario.layout, randomize=True)))
    first = random_stations[seed]
    for a, b in zip(first.goals, again.goals):
        np.testing.assert_array_equal(a.geometry.p_WG, b.geometry.p_WG)
        np.testing.assert_array_equal(a.geometry.R_WG, b.geometry.R_WG)
        np.testing.assert_array_equal(a.p_WT, b.p_WT)


@pytest.mark.parametrize("seed", RANDOM_SEEDS)
def test_random_layout_in_region_without_overlaps(random_stations, scenario, seed):
    station = random_stations[seed]
    layout = scenario.layout
    lo, hi = np.array(layout.region_min), np.array(layout.region_max)
    for goal in station.goals:
        g = goal.geometry
        assert np.all(g.p_WG[:2] - g.footprint_radius >= lo - 1e-12), goal.name
        assert np.all(g.p_WG[:2] + g.footprint_radius <= hi + 1e-12), goal.name
        # Still upright on the table.
        height = g.size[1] if g.kind == "cylinder" else g.size[2]
        assert g.p_WG[2] - 0.5 * height == pytest.approx(0.0, abs=1e-3)
        np.testing.assert_allclose(g.R_WG[:, 2], [0, 0, 1], atol=1e-12)
    assert_no_overlaps(station, layout.min_gap)


@pytest.mark.parametrize("seed", RANDOM_SEEDS)
def test_random_layout_goals_stay_reachable(random_stations, scenario, seed):
    assert_targets_reachable(random_stations[seed], scenario.robot.ee_frame)


def test_the_dense_table_packs_the_same_goals_closer(station, dense_station):
    dense = load_scenario(REPO / "diagrams" / "dense.yaml")
    lo, hi = np.array(dense.layout.region_min), np.array(dense.layout.region_max)
    for goal in dense_station.goals:
        g = goal.geometry
        assert np.all(g.p_WG[:2] - g.footprint_radius >= lo - 1e-12), goal.name
        assert np.all(g.p_WG[:2] + g.footprint_radius <= hi + 1e-12), goal.name
    assert_no_overlaps(dense_station, dense.layout.min_gap)
    assert_targets_reachable(dense_station, dense.robot.ee_frame)

    def mean_gap(s: Station) -> float:
        xy = xy_of(s)
        return float(np.mean([np.linalg.norm(a - b) for a, b in itertools.combinations(xy, 2)]))

    assert mean_gap(dense_station) < 0.8 * mean_gap(station)


def test_a_crowded_draw_is_redrawn_not_fatal():
    """The study's scene 2 (study seed 0) on the dense table: its first draw runs out of room."""
    from drake_sa.study.plan import scene_seed

    dense = load_scenario(REPO / "diagrams" / "dense.yaml")
    dense.layout.seed = scene_seed(0, 2)
    station = build_station(dense)
    assert_no_overlaps(station, dense.layout.min_gap)


def test_the_wrist_box_covers_the_wrist_of_the_model(station, scenario):
    """WRIST_BOX_E (grasps.py) holds link 7's collision cylinder, to within 2 mm on each face."""
    plant, inspector = station.plant, station.scene_graph.model_inspector()
    context = plant.CreateDefaultContext()
    X_WE = plant.GetFrameByName(scenario.robot.ee_frame).CalcPoseInWorld(context)
    link_7 = plant.GetBodyByName("j2s7s300_link_7")
    X_EB = X_WE.inverse() @ plant.EvalBodyPoseInWorld(context, link_7)
    points = []
    for geometry_id in plant.GetCollisionGeometriesForBody(link_7):
        shape = inspector.GetShape(geometry_id)
        assert isinstance(shape, Cylinder)
        X_EG = X_EB @ inspector.GetPoseInFrame(geometry_id)
        r, half = shape.radius(), 0.5 * shape.length()
        points += [X_EG @ np.array([r * np.cos(a), r * np.sin(a), z])
                   for a in np.linspace(0.0, 2.0 * np.pi, 73) for z in (-half, half)]
    points = np.array(points)
    lo, hi = WRIST_BOX_E
    assert np.all(points >= lo) and np.all(points <= hi)
    np.testing.assert_allclose(points.min(axis=0), lo, atol=0.002)
    np.testing.assert_allclose(points.max(axis=0), hi, atol=0.002)


def test_the_finger_boxes_cover_the_open_fingers_of_the_model(station, scenario):
    """FINGER_BOXES_E (grasps.py) holds each finger's two collision capsules, open (joints at
    their start, 0), to within 2 mm on each face."""
    plant, inspector = station.plant, station.scene_graph.model_inspector()
    context = plant.CreateDefaultContext()
    X_WE = plant.GetFrameByName(scenario.robot.ee_frame).CalcPoseInWorld(context)
    for k, (lo, hi) in enumerate(FINGER_BOXES_E, start=1):
        extremes = []
        for name in (f"j2s7s300_link_finger_{k}", f"j2s7s300_link_finger_tip_{k}"):
            body = plant.GetBodyByName(name)
            X_EB = X_WE.inverse() @ plant.EvalBodyPoseInWorld(context, body)
            for geometry_id in plant.GetCollisionGeometriesForBody(body):
                shape = inspector.GetShape(geometry_id)
                assert isinstance(shape, Capsule)
                X_EG = X_EB @ inspector.GetPoseInFrame(geometry_id)
                r, half = shape.radius(), 0.5 * shape.length()
                # A capsule's extent along any axis is that of its two end spheres: centre ± r.
                for z in (-half, half):
                    centre = X_EG @ np.array([0.0, 0.0, z])
                    extremes += [centre - r, centre + r]
        points = np.array(extremes)
        assert np.all(points >= lo) and np.all(points <= hi), k
        np.testing.assert_allclose(points.min(axis=0), lo, atol=0.002)
        np.testing.assert_allclose(points.max(axis=0), hi, atol=0.002)


def test_every_kept_grasp_leaves_the_hand_clear_of_the_other_objects(station, random_stations,
                                                                      dense_station):
    """A grasp whose way in puts the wrist where a neighbour stands is not offered. The dense
    table at seed 0 once offered a cup behind the jar and the pitcher, all three of its grasps
    with the wrist 0.3-9 cm into a neighbour; the user drove the hand into the jar, which fell,
    and the hand jammed (before the servo's speed limits, it flung the jar aside instead). The
    default table's own layout has such a grasp too (the pitcher's from the left front, the
    wrist 4 cm into the cup)."""
    for s in (station, dense_station, *random_stations.values()):
        geometries = [g.geometry for g in s.goals]
        for i, goal in enumerate(s.goals):
            others = geometries[:i] + geometries[i + 1:]
            clearances = hand_way_in_clearances(goal.p_WT, goal.R_WT, others)
            assert np.all(clearances > 0.0), (goal.name, clearances)
