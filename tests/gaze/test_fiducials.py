"""Tests of drake_sa.gaze.fiducials: marker detection, camera localisation, object centres, gaze rays.

The rendered tests draw the default scenario's scene with Drake's VTK renderer from a head-like
camera (the user in the wheelchair, left of the arm) and check the image-side results against
the plant's known geometry.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import cv2
import numpy as np
import pytest
from pydrake.geometry import (
    ClippingRange,
    ColorRenderCamera,
    DepthRange,
    DepthRenderCamera,
    MakeRenderEngineVtk,
    RenderCameraCore,
    RenderEngineVtkParams,
)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.parsing import ModelDirectives, ProcessModelDirectives
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.sensors import CameraInfo

from drake_sa.gaze import fiducials as F
from drake_sa.sim.scenario import load_scenario
from drake_sa.sim.station import make_parser
from tests.sim.render_probe import sphere_on_axis

# Pupil Core's world camera resolution: at 640×480 the far objects' 5 cm tags are too small to decode.
WIDTH, HEIGHT, FOV_Y = 1280, 720, math.radians(60.0)
TABLE_IDS = list(range(6))
OBJECT_MARKERS = {"jar": 10, "phone": 11, "pitcher": 12, "cup": 13, "bowl": 14}
MARKER_SIZES = {**{i: 0.08 for i in TABLE_IDS}, 10: 0.05, 11: 0.05, 12: 0.06, 13: 0.05,
                14: 0.06}
# A marker must be detected when, in its narrowest image direction, each of its 8 cells spans
# at least this many pixels (measured: tags under about 1.6 px per cell are never decoded, and a
# steeply seen, rolled table tag at 2.37 px per cell was missed too).
RESOLVABLE_PX_PER_CELL = 2.5


def look_at(eye, target, roll: float = 0.0) -> np.ndarray:
    """X_WC of a camera (+z forward, +x right, +y down) at ``eye`` looking at ``target``."""
    eye = np.asarray(eye, dtype=float)
    z = np.asarray(target, dtype=float) - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    R = np.column_stack([x, np.cross(z, x), z]) @ RotationMatrix.MakeZRotation(roll).matrix()
    X = np.eye(4)
    X[:3, :3], X[:3, 3] = R, eye
    return X


# The user's head in the wheelchair looking at the table centre, and a turned, rolled head.
VIEWS = {
    "head": look_at([-0.15, 0.30, 0.50], [0.55, 0.0, 0.0]),
    "turned": look_at([-0.10, 0.22, 0.55], [0.62, -0.10, 0.0], roll=math.radians(17.0)),
}


def camera_info() -> CameraInfo:
    return CameraInfo(WIDTH, HEIGHT, FOV_Y)


def render_cameras(info: CameraInfo) -> tuple[ColorRenderCamera, DepthRenderCamera]:
    core = RenderCameraCore("vtk", info, ClippingRange(0.01, 10.0), RigidTransform())
    return ColorRenderCamera(core, False), DepthRenderCamera(core, DepthRange(0.02, 5.0))


def rotation_angle_deg(R: np.ndarray) -> float:
    return math.degrees(math.acos(np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)))


def pose_error(X_true: np.ndarray, X_est: np.ndarray) -> tuple[float, float]:
    """(position error [m], rotation error [deg])."""
    return (float(np.linalg.norm(X_est[:3, 3] - X_true[:3, 3])),
            rotation_angle_deg(X_true[:3, :3].T @ X_est[:3, :3]))


@dataclass
class Frame:
    X_WC: np.ndarray
    gray: np.ndarray
    depth: np.ndarray  # (H, W) metres along +z of the camera.
    detections: dict[int, np.ndarray]


@dataclass
class Scene:
    objects: list[str]  # The scenario's goals.
    marker_table: dict[int, F.MarkerSpec]
    X_WM: dict[int, np.ndarray]
    corners_W: dict[int, np.ndarray]
    K: np.ndarray  # OpenCV intrinsics of the rendered images.
    frames: dict[str, Frame]


@pytest.fixture(scope="module")
def scene() -> Scene:
    scenario = load_scenario()
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
    scene_graph.AddRenderer("vtk", MakeRenderEngineVtk(RenderEngineVtkParams()))
    ProcessModelDirectives(ModelDirectives(directives=scenario.directives), plant,
                           make_parser(plant))
    plant.Finalize()
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    query = scene_graph.get_query_output_port().Eval(scene_graph.GetMyContextFromRoot(context))
    info = camera_info()
    color_camera, depth_camera = render_cameras(info)
    frames = {}
    for name, X_WC in VIEWS.items():
        X = RigidTransform(X_WC)
        rgba = query.RenderColorImage(color_camera, scene_graph.world_frame_id(), X).data
        depth = query.RenderDepthImage(depth_camera, scene_graph.world_frame_id(), X).data
        gray = F.to_gray(np.array(rgba))
        frames[name] = Frame(X_WC, gray, np.array(depth[:, :, 0]), F.detect_markers(gray))
    plant_context = plant.GetMyContextFromRoot(context)
    marker_table = F.load_marker_table()
    return Scene(
        objects=[goal.object for goal in scenario.goals],
        marker_table=marker_table,
        X_WM=F.marker_poses_in_world(plant, plant_context, marker_table),
        corners_W=F.marker_corners_in_world(plant, plant_context, marker_table),
        K=F.render_intrinsics(info.intrinsic_matrix()),
        frames=frames,
    )


# --- the renderer's pixel convention -------------------------------------------------------------

def test_vtk_render_principal_point() -> None:
    """A sphere on the optical axis renders centred on render_intrinsics' (cx, cy)."""
    measured = sphere_on_axis("vtk", WIDTH, HEIGHT, FOV_Y)
    assert measured["pixels"] > 1000
    np.testing.assert_allclose(measured["centroid"], measured["principal_point"], atol=0.05)


# --- (a) detection against the known geometry ----------------------------------------------------

def narrowest_px_per_cell(pixels: np.ndarray) -> float:
    """The quad's narrowest width (area / longest side) per tag cell."""
    area = F.quad_area(pixels)
    longest = np.linalg.norm(np.roll(pixels, -1, axis=0) - pixels, axis=1).max()
    return area / longest / 8.0


def unoccluded(frame: Frame, X_WC: np.ndarray, K: np.ndarray, corners_W: np.ndarray) -> bool:
    """The rendered depth over a 7×7 grid spanning the (slightly inset) marker is its own."""
    s = np.linspace(0.05, 0.95, 7)
    a, b = np.meshgrid(s, s)
    a, b = a.ravel()[:, None], b.ravel()[:, None]
    samples_W = ((1 - a) * (1 - b) * corners_W[0] + a * (1 - b) * corners_W[1]
                 + a * b * corners_W[2] + (1 - a) * b * corners_W[3])
    pixels = np.rint(F.project_points(X_WC, K, samples_W)).astype(int)
    expected = F.points_in_camera(X_WC, samples_W)[:, 2]
    seen = frame.depth[pixels[:, 1], pixels[:, 0]]
    return bool(np.all(np.abs(seen - expected) < 0.01))


@pytest.mark.parametrize("view", VIEWS)
def test_every_visible_marker_is_detected_where_it_is(scene: Scene, view: str) -> None:
    frame = scene.frames[view]
    visible, resolvable = set(), set()
    for marker_id, corners_W in scene.corners_W.items():
        pixels = F.project_points(frame.X_WC, scene.K, corners_W)
        in_front = F.points_in_camera(frame.X_WC, corners_W)[:, 2] > 0
        if not F.in_view(pixels, WIDTH, HEIGHT, in_front, margin=2.0).all():
            continue
        if not unoccluded(frame, frame.X_WC, scene.K, corners_W):
            continue
        visible.add(marker_id)
        if narrowest_px_per_cell(pixels) >= RESOLVABLE_PX_PER_CELL:
            resolvable.add(marker_id)
    detected = set(frame.detections)
    assert resolvable <= detected, f"missed {sorted(resolvable - detected)}"
    assert detected <= visible, f"spurious {sorted(detected - visible)}"
    assert len(detected) >= 5
    for marker_id, corners in frame.detections.items():
        expected = F.project_points(frame.X_WC, scene.K, scene.corners_W[marker_id])
        # Corner by corner: the order is OpenCV's (a wrong order is off by a tag's side).
        corner_errors = np.linalg.norm(corners - expected, axis=1)
        assert corner_errors.max() < 3.0, (marker_id, corner_errors)
        centre = F.project_points(frame.X_WC, scene.K,
                                  scene.X_WM[marker_id][:3, 3])[0]
        assert np.linalg.norm(F.quad_centre(corners) - centre) < 3.0, marker_id


# --- (b) camera pose from the table markers ------------------------------------------------------

@pytest.mark.parametrize("view", VIEWS)
def test_camera_pose_from_table_markers(scene: Scene, view: str) -> None:
    frame = scene.frames[view]
    pose = F.estimate_camera_pose(frame.detections, scene.corners_W, scene.K,
                                  table_ids=TABLE_IDS)
    assert pose is not None
    assert len(pose.marker_ids) >= 3 and set(pose.marker_ids) <= set(TABLE_IDS)
    position_error, rotation_error = pose_error(frame.X_WC, pose.X_WC)
    assert position_error < 0.01 and rotation_error < 1.0, (position_error, rotation_error)
    assert pose.rms_px < 1.5
    # The predicted spread is consistent with the error (at 1 px corner noise).
    assert position_error < 3 * pose.position_std_m < 0.03
    assert rotation_error < 3 * pose.rotation_std_deg < 1.5


def test_single_tag_pose_reports_its_uncertainty(scene: Scene) -> None:
    """One small tag fits its corners well but is poorly conditioned: the std says so."""
    frame = scene.frames["head"]
    every = F.estimate_camera_pose(frame.detections, scene.corners_W, scene.K,
                                   table_ids=TABLE_IDS)
    one = F.estimate_camera_pose(frame.detections, scene.corners_W, scene.K, table_ids=[1])
    assert one is not None and one.marker_ids == (1,)
    assert one.position_std_m > 2 * every.position_std_m
    assert one.rotation_std_deg > 2 * every.rotation_std_deg
    position_error, rotation_error = pose_error(frame.X_WC, one.X_WC)
    assert position_error < 3 * one.position_std_m
    assert rotation_error < 3 * one.rotation_std_deg


# --- (c) object centres: detected vs projected ---------------------------------------------------

@pytest.mark.parametrize("view", VIEWS)
def test_projected_and_detected_object_centres_agree(scene: Scene, view: str) -> None:
    frame = scene.frames[view]
    marker_to_object = F.object_marker_map(scene.marker_table, scene.objects)
    detected = F.object_image_centres(frame.detections, marker_to_object, scene.objects,
                                      known_ids=TABLE_IDS)
    assert detected.num_unknown == 0
    assert detected.visible.sum() >= 3
    assert np.isnan(detected.centres[~detected.visible]).all()
    object_marker = {name: i for i, name in marker_to_object.items()}
    p_W = np.array([scene.X_WM[object_marker[name]][:3, 3] for name in scene.objects])
    normals_W = np.array([scene.X_WM[object_marker[name]][:3, 2] for name in scene.objects])
    projected = F.projected_image_centres(frame.X_WC, scene.K, p_W, WIDTH, HEIGHT, normals_W)
    assert (projected.visible | ~detected.visible).all()  # Detected => projected visible.
    errors = np.linalg.norm(detected.centres - projected.centres, axis=1)[detected.visible]
    assert errors.max() < 3.0, errors
    # From the camera pose the table markers give (the pipeline without ground truth).
    pose = F.estimate_camera_pose(frame.detections, scene.corners_W, scene.K,
                                  table_ids=TABLE_IDS)
    estimated = F.projected_image_centres(pose.X_WC, scene.K, p_W, WIDTH, HEIGHT, normals_W)
    errors = np.linalg.norm(detected.centres - estimated.centres, axis=1)[detected.visible]
    assert errors.max() < 3.0, errors


# --- (d) bad input ------------------------------------------------------------------------------

@pytest.mark.parametrize("image", [np.zeros((HEIGHT, WIDTH), np.uint8),
                                   np.full((HEIGHT, WIDTH), 255, np.uint8),
                                   np.random.default_rng(0).integers(0, 256, (HEIGHT, WIDTH),
                                                                     dtype=np.uint8)],
                         ids=["black", "white", "noise"])
def test_no_markers(scene: Scene, image: np.ndarray) -> None:
    detections = F.detect_markers(image)
    assert detections == {}
    assert F.estimate_camera_pose(detections, scene.corners_W, scene.K,
                                  table_ids=TABLE_IDS) is None
    centres = F.object_image_centres(detections, {10: "jar"}, ["jar", "cup"])
    assert not centres.visible.any() and np.isnan(centres.centres).all()
    assert centres.num_unknown == 0


def test_no_table_marker_gives_no_pose(scene: Scene) -> None:
    objects_only = {i: c for i, c in scene.frames["head"].detections.items()
                    if i not in TABLE_IDS}
    assert objects_only
    assert F.estimate_camera_pose(objects_only, scene.corners_W, scene.K,
                                  table_ids=TABLE_IDS) is None


def paste_tag(gray: np.ndarray, marker_id: int, top_left: tuple[int, int],
              side: int) -> np.ndarray:
    """The image with tag ``marker_id`` (and a one-cell white margin) pasted axis-aligned."""
    cells = cv2.aruco.generateImageMarker(F.DICTIONARY, marker_id, 8, borderBits=1)
    tag = cv2.copyMakeBorder(cells, 1, 1, 1, 1, cv2.BORDER_CONSTANT, value=255)
    tag = cv2.resize(tag, (side, side), interpolation=cv2.INTER_NEAREST)
    out = gray.copy()
    row, col = top_left
    out[row:row + side, col:col + side] = tag
    return out


def test_unknown_marker_is_ignored_and_counted(scene: Scene,
                                               caplog: pytest.LogCaptureFixture) -> None:
    frame = scene.frames["head"]
    image = paste_tag(frame.gray, 20, (20, 60), 60)  # In the sky, top left.
    detections = F.detect_markers(image)
    assert set(detections) == set(frame.detections) | {20}
    marker_to_object = F.object_marker_map(scene.marker_table, scene.objects)
    caplog.set_level(logging.DEBUG, logger="drake_sa.gaze.fiducials")
    with_unknown = F.object_image_centres(detections, marker_to_object, scene.objects,
                                          known_ids=TABLE_IDS)
    assert with_unknown.num_unknown == 1
    assert any("20" in r.getMessage() for r in caplog.records)
    without = F.object_image_centres(frame.detections, marker_to_object, scene.objects,
                                     known_ids=TABLE_IDS)
    np.testing.assert_array_equal(with_unknown.visible, without.visible)
    np.testing.assert_allclose(with_unknown.centres, without.centres, atol=1e-9)
    # Without known_ids the table markers count as unknown too.
    assert F.object_image_centres(detections, marker_to_object, scene.objects).num_unknown \
        == 1 + len(set(detections) & set(TABLE_IDS))
    # The pose ignores it as well.
    a = F.estimate_camera_pose(detections, scene.corners_W, scene.K, table_ids=TABLE_IDS)
    b = F.estimate_camera_pose(frame.detections, scene.corners_W, scene.K, table_ids=TABLE_IDS)
    np.testing.assert_allclose(a.X_WC, b.X_WC, atol=1e-9)


def test_duplicate_id_keeps_the_larger(caplog: pytest.LogCaptureFixture) -> None:
    image = np.full((HEIGHT, WIDTH), 128, np.uint8)
    image = paste_tag(image, 20, (40, 40), 60)
    image = paste_tag(image, 20, (200, 300), 120)
    with caplog.at_level(logging.WARNING, logger="drake_sa.gaze.fiducials"):
        detections = F.detect_markers(image)
    assert set(detections) == {20}
    # The larger copy: its black square spans 96 px from (312, 212).
    np.testing.assert_allclose(detections[20][0], [311.5, 211.5], atol=1.0)
    assert any("twice" in r.getMessage() for r in caplog.records)


# --- (e) gaze rays -------------------------------------------------------------------------------

TABLE_POINTS_W = np.array([[0.55, 0.0, 0.0], [0.40, 0.20, 0.0], [0.75, -0.25, 0.0],
                           [0.62, 0.08, 0.0]])


@pytest.mark.parametrize("view", VIEWS)
def test_gaze_ray_meets_the_table_at_the_fixated_point(scene: Scene, view: str) -> None:
    frame = scene.frames[view]
    pixels = F.project_points(frame.X_WC, scene.K, TABLE_POINTS_W)
    assert F.in_view(pixels, WIDTH, HEIGHT).all()
    pose = F.estimate_camera_pose(frame.detections, scene.corners_W, scene.K,
                                  table_ids=TABLE_IDS)
    for p_W, z_px in zip(TABLE_POINTS_W, pixels):
        origin, direction = F.gaze_ray(frame.X_WC, scene.K, z_px)
        assert np.linalg.norm(direction) == pytest.approx(1.0)
        hit = F.intersect_plane(origin, direction, plane_z=0.0)
        assert hit is not None and np.linalg.norm(hit - p_W) < 1e-3
        # With the camera pose from the markers instead of the true one.
        hit = F.intersect_plane(*F.gaze_ray(pose.X_WC, scene.K, z_px))
        assert hit is not None and np.linalg.norm(hit - p_W) < 0.005


# --- pure functions, by hand ----------------------------------------------------------------------

K_HAND = np.array([[500.0, 0.0, 320.0], [0.0, 400.0, 240.0], [0.0, 0.0, 1.0]])


def test_project_points_by_hand() -> None:
    X_WC = look_at([0.1, -0.2, 0.7], [0.5, 0.3, 0.0], roll=0.4)
    R, p = X_WC[:3, :3], X_WC[:3, 3]
    on_axis = p + 2.0 * R[:, 2]
    off_axis = p + R @ np.array([0.1, -0.2, 2.0])
    behind = p - 1.0 * R[:, 2]
    pixels = F.project_points(X_WC, K_HAND, np.array([on_axis, off_axis, behind]))
    np.testing.assert_allclose(pixels[0], [320.0, 240.0], atol=1e-9)
    np.testing.assert_allclose(pixels[1], [320.0 + 500 * 0.05, 240.0 - 400 * 0.1], atol=1e-9)
    assert np.isnan(pixels[2]).all()
    np.testing.assert_allclose(F.points_in_camera(X_WC, off_axis), [[0.1, -0.2, 2.0]],
                               atol=1e-12)
    assert F.in_view(pixels, 640, 480).tolist() == [True, True, False]


def test_in_view_edges() -> None:
    pixels = np.array([[-0.5, -0.5], [639.5, 479.5], [-0.6, 10.0], [10.0, 479.6],
                       [320.0, 240.0], [np.nan, 5.0]])
    assert F.in_view(pixels, 640, 480).tolist() == [True, True, False, False, True, False]
    in_front = np.array([True, True, True, True, False, True])
    assert F.in_view(pixels, 640, 480, in_front).tolist() == [True, True, False, False,
                                                              False, False]
    assert F.in_view(pixels, 640, 480, margin=1.0).tolist() == [False, False, False, False,
                                                                True, False]


def test_marker_corners_by_hand() -> None:
    np.testing.assert_allclose(F.marker_corners(np.eye(4), 0.08),
                               [[-0.04, 0.04, 0], [0.04, 0.04, 0], [0.04, -0.04, 0],
                                [-0.04, -0.04, 0]])
    # Turned 90 degrees about z (the tag's top towards world -x) and moved.
    X_WM = np.eye(4)
    X_WM[:3, :3] = RotationMatrix.MakeZRotation(math.pi / 2).matrix()
    X_WM[:3, 3] = [1.0, 2.0, 0.5]
    np.testing.assert_allclose(F.marker_corners(X_WM, 0.1),
                               [[0.95, 1.95, 0.5], [0.95, 2.05, 0.5], [1.05, 2.05, 0.5],
                                [1.05, 1.95, 0.5]], atol=1e-12)


def test_quad_centre_is_the_projected_centre() -> None:
    square = np.array([[0, 0], [2, 0], [2, 2], [0, 2]], dtype=float)
    np.testing.assert_allclose(F.quad_centre(square), [1, 1])
    # A square seen obliquely: the diagonals meet at its centre's image, the mean does not.
    X_WC = look_at([0.0, -0.4, 0.3], [0.0, 0.0, 0.0])
    corners_W = F.marker_corners(np.eye(4), 0.2)
    quad = F.project_points(X_WC, K_HAND, corners_W)
    centre = F.project_points(X_WC, K_HAND, np.zeros(3))[0]
    np.testing.assert_allclose(F.quad_centre(quad), centre, atol=1e-9)
    assert np.linalg.norm(quad.mean(axis=0) - centre) > 1.0
    degenerate = np.array([[0, 0], [1, 0], [2, 0], [3, 0]], dtype=float)
    np.testing.assert_allclose(F.quad_centre(degenerate), [1.5, 0])


def test_object_image_centres_by_hand() -> None:
    square = np.array([[10, 10], [30, 10], [30, 30], [10, 30]], dtype=float)
    detections = {10: square, 13: square + 100, 3: square + 50, 99: square}
    result = F.object_image_centres(detections, {10: "jar", 13: "cup", 14: "bowl"},
                                    ["cup", "jar", "phone"], known_ids=[3])
    np.testing.assert_allclose(result.centres[:2], [[120, 120], [20, 20]])
    assert np.isnan(result.centres[2]).all()
    assert result.visible.tolist() == [True, True, False]
    assert result.num_unknown == 1  # 99; the table's 3 is known.
    # Two markers on one object: their mean.
    both = F.object_image_centres({10: square, 11: square + 10}, {10: "jar", 11: "jar"}, ["jar"])
    np.testing.assert_allclose(both.centres, [[25, 25]])


def test_projected_image_centres_by_hand() -> None:
    X_WC = np.eye(4)  # Camera at the origin looking along world +z.
    p_W = np.array([[0.0, 0.0, 2.0], [0.0, 0.0, -2.0], [10.0, 0.0, 1.0], [0.2, 0.1, 1.0]])
    result = F.projected_image_centres(X_WC, K_HAND, p_W, 640, 480)
    assert result.visible.tolist() == [True, False, False, True]
    np.testing.assert_allclose(result.centres[[0, 3]], [[320, 240], [420, 280]])
    assert np.isnan(result.centres[[1, 2]]).all()
    # A marker facing away from the camera is not visible.
    normals = np.array([[0, 0, -1.0], [0, 0, 1.0], [0, 0, 1.0], [0, 0, 1.0]])
    assert F.projected_image_centres(X_WC, K_HAND, p_W, 640, 480, normals).visible.tolist() \
        == [True, False, False, False]


def test_gaze_ray_and_plane_by_hand() -> None:
    X_WC = look_at([0.0, 0.0, 1.0], [1.0, 0.0, 0.0])  # 45 degrees down along +x.
    origin, direction = F.gaze_ray(X_WC, K_HAND, [320.0, 240.0])
    np.testing.assert_allclose(origin, [0, 0, 1])
    np.testing.assert_allclose(direction, np.array([1, 0, -1]) / math.sqrt(2), atol=1e-12)
    np.testing.assert_allclose(F.intersect_plane(origin, direction), [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(F.intersect_plane(origin, direction, plane_z=0.5),
                               [0.5, 0, 0.5], atol=1e-12)
    assert F.intersect_plane(origin, [1.0, 0.0, 0.0]) is None  # Parallel.
    assert F.intersect_plane(origin, [0.0, 0.0, 1.0]) is None  # Away from the table.
    # Zero distortion is no distortion; a pixel right of centre turns the ray right (-y).
    a = F.gaze_ray(X_WC, K_HAND, [400.0, 100.0])
    b = F.gaze_ray(X_WC, K_HAND, [400.0, 100.0], dist=np.zeros(5))
    np.testing.assert_allclose(a[1], b[1], atol=1e-9)
    assert F.gaze_ray(X_WC, K_HAND, [400.0, 240.0])[1][1] < 0


def test_invert_pose() -> None:
    X = look_at([0.3, -0.2, 0.9], [0.5, 0.1, 0.0], roll=0.7)
    np.testing.assert_allclose(F.invert_pose(X) @ X, np.eye(4), atol=1e-12)


def test_to_gray() -> None:
    rgba = np.zeros((4, 5, 4), np.uint8)
    rgba[..., 0] = 255
    assert F.to_gray(rgba).shape == (4, 5)
    assert F.to_gray(rgba[..., :3]).tolist() == F.to_gray(rgba).tolist()
    with pytest.raises(ValueError):
        F.to_gray(np.zeros((4, 5, 2), np.uint8))


# --- the marker table ----------------------------------------------------------------------------

def test_marker_table_matches_the_scene() -> None:
    table = F.load_marker_table()
    assert {i: spec.size_m for i, spec in table.items()} == pytest.approx(MARKER_SIZES)
    assert F.table_marker_ids(table) == TABLE_IDS
    assert all(spec.frame == f"marker_{i:02d}" for i, spec in table.items())
    assert {spec.model: i for i, spec in table.items() if i >= 10} == OBJECT_MARKERS
    assert F.object_marker_map(table, ["jar", "cup"]) == {10: "jar", 13: "cup"}


def test_marker_corners_in_world(scene: Scene) -> None:
    # The default scenario has no bowl; the table is welded at x = 0.55.
    assert set(scene.corners_W) == set(MARKER_SIZES) - {14}
    np.testing.assert_allclose(scene.corners_W[1],
                               [[0.51, -0.47, 5e-4], [0.59, -0.47, 5e-4],
                                [0.59, -0.55, 5e-4], [0.51, -0.55, 5e-4]], atol=1e-9)
    np.testing.assert_allclose(scene.corners_W[10].mean(axis=0), [0.58, 0.22, 0.1305],
                               atol=1e-9)
