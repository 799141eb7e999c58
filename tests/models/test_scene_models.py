"""Tests of the generated tabletop scene models (models/scene/)."""

from __future__ import annotations

import logging
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import pytest
from pydrake.geometry import (
    Box,
    ClippingRange,
    ColorRenderCamera,
    Cylinder,
    DepthRange,
    DepthRenderCamera,
    MakeRenderEngineVtk,
    RenderCameraCore,
    RenderEngineVtkParams,
    Role,
    SceneGraph,
)
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import (
    AddMultibodyPlantSceneGraph,
    CoulombFriction,
    MultibodyPlant,
)
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.sensors import CameraInfo, RgbdSensor

from tests.support import REPO

MODELS = REPO / "models"
PACKAGE_XML = MODELS / "package.xml"
SCENE = MODELS / "scene"
GENERATOR = SCENE / "generate_scene.py"

TABLE_TOP = (0.80, 1.20, 0.04)
TABLE_HEIGHT = 0.74
TABLE_MARKER_IDS = range(6)
MARKER_LIFT = 0.0005
# Objects may stand anywhere in this region of the table frame.
OBJECT_REGION = ((-0.25, 0.20), (-0.35, 0.35))


@dataclass(frozen=True)
class ExpectedObject:
    name: str
    shape: Cylinder | Box
    mass: float
    marker_id: int


OBJECTS = [
    ExpectedObject("jar", Cylinder(0.040, 0.13), 0.40, 10),
    ExpectedObject("phone", Box(0.075, 0.150, 0.012), 0.18, 11),
    ExpectedObject("pitcher", Cylinder(0.060, 0.20), 0.60, 12),
    ExpectedObject("cup", Cylinder(0.040, 0.10), 0.25, 13),
    ExpectedObject("bowl", Cylinder(0.080, 0.06), 0.30, 14),
]
# Side of each marker's black square (m).
MARKER_SIZES = {**{i: 0.08 for i in TABLE_MARKER_IDS},
                10: 0.05, 11: 0.05, 12: 0.06, 13: 0.05, 14: 0.06}


def make_parser(plant: MultibodyPlant) -> Parser:
    parser = Parser(plant)
    parser.package_map().AddPackageXml(str(PACKAGE_XML))
    return parser


def object_sdf(name: str) -> Path:
    return SCENE / "objects" / f"{name}.sdf"


def shape_height(shape: Cylinder | Box) -> float:
    return shape.length() if isinstance(shape, Cylinder) else shape.height()


def shape_params(shape: Cylinder | Box) -> tuple[float, ...]:
    if isinstance(shape, Cylinder):
        return (shape.radius(), shape.length())
    return (shape.width(), shape.depth(), shape.height())


def solid_inertia_about_bottom(shape: Cylinder | Box,
                               mass: float) -> np.ndarray:
    """Uniform solid, about the centre of its bottom face."""
    h = shape_height(shape)
    if isinstance(shape, Cylinder):
        r = shape.radius()
        about_com = np.diag([(3 * r**2 + h**2) / 12] * 2 + [r**2 / 2])
    else:
        x, y, z = shape_params(shape)
        about_com = np.diag([y**2 + z**2, x**2 + z**2, x**2 + y**2]) / 12
    return mass * (about_com + np.diag([(h / 2) ** 2, (h / 2) ** 2, 0.0]))


@pytest.fixture
def plant_and_graph() -> tuple[MultibodyPlant, SceneGraph]:
    plant = MultibodyPlant(time_step=0.0)
    scene_graph = SceneGraph()
    plant.RegisterAsSourceForSceneGraph(scene_graph)
    return plant, scene_graph


def assert_no_drake_warnings(caplog: pytest.LogCaptureFixture) -> None:
    warnings = [r.getMessage() for r in caplog.records
                if r.name.startswith("drake") and r.levelno >= logging.WARNING]
    assert not warnings, warnings


def assert_friction(scene_graph: SceneGraph, geometry_id) -> None:
    properties = scene_graph.model_inspector().GetProximityProperties(
        geometry_id)
    friction = properties.GetProperty("material", "coulomb_friction")
    assert isinstance(friction, CoulombFriction)
    assert friction.static_friction() == pytest.approx(0.6)
    assert friction.dynamic_friction() == pytest.approx(0.5)


def marker_frame_xyz(plant: MultibodyPlant, model, marker_id: int
                     ) -> np.ndarray:
    frame = plant.GetFrameByName(f"marker_{marker_id:02d}", model)
    assert frame.body().name() == "body"
    X_BM = frame.GetFixedPoseInBodyFrame()
    assert X_BM.rotation().IsExactlyIdentity()
    return X_BM.translation()


# --- (a) parsing ------------------------------------------------------------

@pytest.mark.parametrize("expected", OBJECTS, ids=lambda o: o.name)
def test_object_parses(expected: ExpectedObject, plant_and_graph,
                       caplog: pytest.LogCaptureFixture) -> None:
    plant, scene_graph = plant_and_graph
    caplog.set_level(logging.WARNING)
    (model,) = make_parser(plant).AddModels(str(object_sdf(expected.name)))
    plant.Finalize()
    assert_no_drake_warnings(caplog)
    assert plant.GetModelInstanceName(model) == expected.name

    body = plant.GetBodyByName("body", model)
    assert plant.GetBodyIndices(model) == [body.index()]
    assert body.default_mass() == pytest.approx(expected.mass)
    # Model frame = body frame, at the centre of the bottom face.
    X_BModel = plant.GetFrameByName("__model__", model) \
        .GetFixedPoseInBodyFrame()
    assert X_BModel.IsExactlyIdentity()

    inspector = scene_graph.model_inspector()
    by_name = {inspector.GetName(g).split("::")[-1]: g
               for g in plant.GetCollisionGeometriesForBody(body)}
    main = inspector.GetShape(by_name["main"])
    assert type(main) is type(expected.shape)
    np.testing.assert_allclose(shape_params(main),
                               shape_params(expected.shape))
    height = shape_height(expected.shape)
    X_BG = inspector.GetPoseInFrame(by_name["main"])
    assert X_BG.rotation().IsExactlyIdentity()
    np.testing.assert_allclose(X_BG.translation(), [0, 0, height / 2])
    for geometry_id in by_name.values():
        assert_friction(scene_graph, geometry_id)

    np.testing.assert_allclose(marker_frame_xyz(plant, model,
                                                expected.marker_id),
                               [0, 0, height + MARKER_LIFT], atol=1e-12)
    solids = {n for n in by_name if not n.startswith("foot_")}
    assert {n for n in by_name if n.startswith("foot_")}, "contact feet"
    if solids == {"main"}:
        inertia = body.default_spatial_inertia().CalcRotationalInertia()
        np.testing.assert_allclose(
            inertia.CopyToFullMatrix3(),
            solid_inertia_about_bottom(expected.shape, expected.mass),
            rtol=1e-6, atol=1e-12)


def test_pitcher_has_handle_on_plus_x(plant_and_graph) -> None:
    plant, scene_graph = plant_and_graph
    (model,) = make_parser(plant).AddModels(str(object_sdf("pitcher")))
    plant.Finalize()
    inspector = scene_graph.model_inspector()
    body = plant.GetBodyByName("body", model)
    names = {inspector.GetName(g): g
             for g in plant.GetCollisionGeometriesForBody(body)
             if "::foot_" not in inspector.GetName(g)}
    assert set(names) == {"pitcher::main", "pitcher::handle"}
    handle_x = inspector.GetPoseInFrame(names["pitcher::handle"]) \
        .translation()[0]
    assert handle_x > 0.06
    com = body.default_spatial_inertia().get_com()
    assert 0 < com[0] < 0.01


def test_table_parses(plant_and_graph,
                      caplog: pytest.LogCaptureFixture) -> None:
    plant, scene_graph = plant_and_graph
    caplog.set_level(logging.WARNING)
    (model,) = make_parser(plant).AddModels(str(SCENE / "table.sdf"))
    plant.Finalize()
    assert_no_drake_warnings(caplog)
    body = plant.GetBodyByName("body", model)
    assert plant.GetModelInstanceName(model) == "table"
    assert body.default_mass() > 5.0
    assert plant.GetFrameByName("__model__", model) \
        .GetFixedPoseInBodyFrame().IsExactlyIdentity()

    inspector = scene_graph.model_inspector()
    (top,) = plant.GetCollisionGeometriesForBody(body)
    assert inspector.GetName(top) == "table::top"
    shape = inspector.GetShape(top)
    assert isinstance(shape, Box)
    np.testing.assert_allclose(shape_params(shape), TABLE_TOP)
    np.testing.assert_allclose(inspector.GetPoseInFrame(top).translation(),
                               [0, 0, -TABLE_TOP[2] / 2])
    assert_friction(scene_graph, top)

    # The legs reach the floor.
    frame_id = plant.GetBodyFrameIdOrThrow(body.index())
    lowest = min(
        inspector.GetPoseInFrame(g).translation()[2]
        - inspector.GetShape(g).height() / 2
        for g in inspector.GetGeometries(frame_id, Role.kIllustration)
        if isinstance(inspector.GetShape(g), Box))
    assert lowest == pytest.approx(-TABLE_HEIGHT)

    # Markers: on the top, inside it, clear of the objects and each other.
    half_extents = {}
    for marker_id in TABLE_MARKER_IDS:
        x, y, z = marker_frame_xyz(plant, model, marker_id)
        assert z == pytest.approx(MARKER_LIFT)
        half = MARKER_SIZES[marker_id] * 10 / 8 / 2  # With quiet zone.
        half_extents[marker_id] = (x, y, half)
        assert abs(x) + half < TABLE_TOP[0] / 2
        assert abs(y) + half < TABLE_TOP[1] / 2
        (x_lo, x_hi), (y_lo, y_hi) = OBJECT_REGION
        assert (x + half < x_lo or x - half > x_hi
                or y + half < y_lo or y - half > y_hi)
    for a, (xa, ya, ha) in half_extents.items():
        for b, (xb, yb, hb) in half_extents.items():
            if a < b:
                assert (abs(xa - xb) > ha + hb or abs(ya - yb) > ha + hb)


@pytest.mark.parametrize("time_step", [0.001, 0.01])
def test_objects_rest_on_the_table(time_step: float) -> None:
    """Dropped from 1 mm, every object settles upright at z = 0."""
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, time_step=time_step)
    parser = make_parser(plant)
    (table,) = parser.AddModels(str(SCENE / "table.sdf"))
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("body", table))
    bodies = {}
    for name, (x, y, yaw) in PLACEMENTS.items():
        (model,) = parser.AddModels(str(object_sdf(name)))
        bodies[name] = plant.GetBodyByName("body", model)
        plant.SetDefaultFloatingBaseBodyPose(
            bodies[name], RigidTransform(RollPitchYaw(0, 0, yaw),
                                         [x, y, 0.001]))
    plant.Finalize()
    simulator = Simulator(builder.Build())
    simulator.AdvanceTo(0.5)
    plant_context = plant.GetMyContextFromRoot(simulator.get_context())
    for name, body in bodies.items():
        X_WB = body.EvalPoseInWorld(plant_context)
        x, y, _ = PLACEMENTS[name]
        np.testing.assert_allclose(X_WB.translation(), [x, y, 0], atol=5e-4,
                                   err_msg=name)
        assert X_WB.rotation().col(2)[2] > 0.9999, name


# --- (b) the generator is in sync -------------------------------------------

def test_generator_check_passes() -> None:
    result = subprocess.run([sys.executable, str(GENERATOR), "--check"],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stdout + result.stderr


def test_marker_texture_has_quiet_zone() -> None:
    image = cv2.imread(str(SCENE / "markers" / "tag36h11_10.png"),
                       cv2.IMREAD_GRAYSCALE)
    side = image.shape[0]
    assert image.shape == (side, side) and side % 10 == 0
    cell = side // 10
    ring = np.ones_like(image, dtype=bool)
    ring[cell:-cell, cell:-cell] = False
    assert (image[ring] == 255).all()  # White quiet zone.
    border = np.zeros_like(image, dtype=bool)
    border[cell:-cell, cell:-cell] = True
    border[2 * cell:-2 * cell, 2 * cell:-2 * cell] = False
    assert (image[border] == 0).all()  # Black border of the tag.


# --- (c) rendering: the textures work ---------------------------------------

WIDTH, HEIGHT, FOV_Y = 640, 480, np.deg2rad(56.0)
CAMERA_HEIGHT = 0.90
# Object poses on the table: (x, y, yaw).
PLACEMENTS = {"jar": (-0.15, -0.20, 0.3), "phone": (0.10, -0.15, 0.5),
              "pitcher": (-0.10, 0.20, -0.4), "cup": (0.12, 0.18, 1.0),
              "bowl": (0.0, 0.0, 2.0)}


@dataclass
class RenderedScene:
    image: np.ndarray  # RGB.
    intrinsics: np.ndarray  # 3 x 3.
    # Marker id -> its four black-square corners in the camera frame, in
    # OpenCV's order (the PNG's top-left, top-right, bottom-right,
    # bottom-left), and its centre.
    corners_C: dict[int, np.ndarray]
    centres_C: dict[int, np.ndarray]


def camera_pose() -> RigidTransform:
    """Above the table looking down: image right = table +y, down = +x."""
    R_WC = RotationMatrix(np.array([[0.0, 1, 0], [1, 0, 0], [0, 0, -1]]))
    return RigidTransform(R_WC, [0.0, 0.0, CAMERA_HEIGHT])


@pytest.fixture(scope="module")
def rendered() -> RenderedScene:
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
    scene_graph.AddRenderer("vtk",
                            MakeRenderEngineVtk(RenderEngineVtkParams()))
    parser = make_parser(plant)
    (table,) = parser.AddModels(str(SCENE / "table.sdf"))
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("body", table))
    models = {"table": table}
    for name, (x, y, yaw) in PLACEMENTS.items():
        (models[name],) = parser.AddModels(str(object_sdf(name)))
        plant.SetDefaultFloatingBaseBodyPose(
            plant.GetBodyByName("body", models[name]),
            RigidTransform(RollPitchYaw(0, 0, yaw), [x, y, 0]))
    plant.Finalize()

    info = CameraInfo(WIDTH, HEIGHT, FOV_Y)
    core = RenderCameraCore("vtk", info, ClippingRange(0.01, 10.0),
                            RigidTransform())
    X_WC = camera_pose()
    sensor = builder.AddSystem(RgbdSensor(
        scene_graph.world_frame_id(), X_WC, ColorRenderCamera(core, False),
        DepthRenderCamera(core, DepthRange(0.02, 5.0))))
    builder.Connect(scene_graph.get_query_output_port(),
                    sensor.query_object_input_port())
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    image = sensor.color_image_output_port().Eval(
        sensor.GetMyContextFromRoot(context)).data[:, :, :3].copy()

    plant_context = plant.GetMyContextFromRoot(context)
    corners_C, centres_C = {}, {}
    for model in models.values():
        for marker_id, size in MARKER_SIZES.items():
            name = f"marker_{marker_id:02d}"
            if not plant.HasFrameNamed(name, model):
                continue
            X_CM = X_WC.inverse() @ plant.GetFrameByName(name, model) \
                .CalcPoseInWorld(plant_context)
            h = size / 2
            corners_M = np.array([[-h, h, 0], [h, h, 0],
                                  [h, -h, 0], [-h, -h, 0]]).T
            corners_C[marker_id] = (X_CM @ corners_M).T
            centres_C[marker_id] = X_CM.translation()
    assert set(centres_C) == set(MARKER_SIZES)
    return RenderedScene(image, info.intrinsic_matrix(), corners_C,
                         centres_C)


def project(intrinsics: np.ndarray, points_C: np.ndarray) -> np.ndarray:
    """Pinhole projection of camera-frame points (+z forward, +y down)."""
    uvw = np.atleast_2d(points_C) @ intrinsics.T
    return uvw[:, :2] / uvw[:, 2:]


def in_view(pixels: np.ndarray, margin: float = 5.0) -> bool:
    return bool(((pixels >= margin)
                 & (pixels <= [WIDTH - 1 - margin, HEIGHT - 1 - margin]))
                .all())


def detect(image_rgb: np.ndarray) -> dict[int, np.ndarray]:
    gray = cv2.cvtColor(image_rgb, cv2.COLOR_RGB2GRAY)
    detector = cv2.aruco.ArucoDetector(
        cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11),
        cv2.aruco.DetectorParameters())
    corners, ids, _ = detector.detectMarkers(gray)
    ids = [] if ids is None else ids.ravel().tolist()
    assert len(set(ids)) == len(ids), ids
    return {i: c.reshape(4, 2) for i, c in zip(ids, corners)}


def test_render_detects_every_marker_in_view(rendered: RenderedScene) -> None:
    expected = {i for i, corners in rendered.corners_C.items()
                if in_view(project(rendered.intrinsics, corners))}
    assert expected == set(MARKER_SIZES), "camera should see every marker"
    detections = detect(rendered.image)
    assert set(detections) == expected


def test_render_marker_centres_and_corners(rendered: RenderedScene) -> None:
    """Placement (centre) and orientation (corner order, not mirrored)."""
    detections = detect(rendered.image)
    assert detections
    for marker_id, corners in detections.items():
        centre = project(rendered.intrinsics, rendered.centres_C[marker_id])
        error = np.linalg.norm(corners.mean(axis=0) - centre[0])
        assert error < 3.0, (marker_id, error)
        expected = project(rendered.intrinsics, rendered.corners_C[marker_id])
        errors = np.linalg.norm(corners - expected, axis=1)
        assert errors.max() < 3.0, (marker_id, errors)
