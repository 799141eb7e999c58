"""The head frame, the world camera riding on it, and the gaze point on the world image.

The render tests build the default scenario's plant with a HeadPoseSource and the world camera
at Pupil Core's 1280x720 (at 640x480 only three table tags decode from the base head pose, and
the pose from a moved head is several cm off), then render through the camera's sampled output.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest
from pydrake.common.value import Value
from pydrake.geometry import (
    Box,
    ClippingRange,
    ColorRenderCamera,
    MakeRenderEngineVtk,
    Meshcat,
    MeshcatVisualizer,
    MeshcatVisualizerParams,
    RenderCameraCore,
    RenderEngineVtkParams,
    Role,
    SceneGraph,
)
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.parsing import ModelDirectives, ProcessModelDirectives
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantValueSource, TrajectorySource
from pydrake.systems.sensors import CameraInfo, ImageRgba8U
from pydrake.trajectories import PiecewisePolynomial

from drake_sa.gaze import fiducials as F
from drake_sa.gaze.systems.gaze_camera import GazeCamera, direction_to_pixel
from drake_sa.gaze.systems.world_camera import (
    CLEAR_COLOR,
    WORLD_RENDERER_NAME,
    WorldCamera,
    add_world_camera,
)
from drake_sa.humans.head_motion import base_head_pose, look_at
from drake_sa.humans.systems.head_pose_source import FRAME_NAME, SOURCE_NAME, HeadPoseSource
from drake_sa.sim.scenario import load_scenario
from drake_sa.sim.station import make_parser

WIDTH, HEIGHT, FOV_Y, FPS = 1280, 720, math.radians(60.0), 30.0
#: A second head pose: 14 cm and 4.4 degrees from the base pose, the view turned right.
X_WH_MOVED = look_at((-0.10, 0.18, 0.56), (0.62, -0.08, 0.0))


def pose_error(X_true: np.ndarray, X_est: np.ndarray) -> tuple[float, float]:
    """(position error [m], rotation error [deg])."""
    R = X_true[:3, :3].T @ X_est[:3, :3]
    return (float(np.linalg.norm(X_est[:3, 3] - X_true[:3, 3])),
            math.degrees(math.acos(np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0))))


def add_scene(builder: DiagramBuilder) -> tuple[MultibodyPlant, SceneGraph]:
    """The default scenario's plant (arm, table, objects), finalised."""
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
    ProcessModelDirectives(ModelDirectives(directives=load_scenario().directives), plant,
                           make_parser(plant))
    plant.Finalize()
    return plant, scene_graph


@dataclass
class Rig:
    diagram: Diagram
    plant: MultibodyPlant
    scene_graph: SceneGraph
    head: HeadPoseSource
    camera: WorldCamera
    K: np.ndarray
    simulator: Simulator

    def render(self, X_WH: np.ndarray) -> tuple[np.ndarray, float]:
        """(RGBA image, image time) sampled by the camera at t = 0 with the head at X_WH.

        The plant is never integrated (its free objects would take minutes to settle); the
        simulator only runs the camera's t = 0 sample.
        """
        context = self.simulator.get_mutable_context()
        context.SetTime(0.0)
        self.head.GetInputPort("X_WH").FixValue(self.head.GetMyContextFromRoot(context),
                                                RigidTransform(X_WH))
        self.simulator.Initialize()
        self.simulator.AdvanceTo(0.0)
        camera_context = self.camera.GetMyContextFromRoot(context)
        image = np.array(self.camera.color_image_output_port().Eval(camera_context).data)
        return image, float(self.camera.image_time_output_port().Eval(camera_context)[0])


@pytest.fixture(scope="module")
def rig() -> Rig:
    builder = DiagramBuilder()
    plant, scene_graph = add_scene(builder)
    head = builder.AddNamedSystem("head", HeadPoseSource(scene_graph))
    builder.Connect(head.GetOutputPort("geometry_pose"),
                    scene_graph.get_source_pose_port(head.source_id))
    camera, K = add_world_camera(builder, scene_graph, head.frame_id, WIDTH, HEIGHT, FOV_Y, FPS)
    diagram = builder.Build()
    return Rig(diagram, plant, scene_graph, head, camera, K, Simulator(diagram))


@pytest.fixture(scope="module")
def frames(rig: Rig) -> dict[str, np.ndarray]:
    images = {}
    for name, X_WH in (("base", base_head_pose()), ("moved", X_WH_MOVED)):
        images[name], t = rig.render(X_WH)
        assert t == 0.0
    return images


@pytest.fixture(scope="module")
def markers(rig: Rig):
    plant_context = rig.plant.GetMyContextFromRoot(rig.simulator.get_context())
    table = F.load_marker_table()
    return (table, F.marker_poses_in_world(rig.plant, plant_context, table),
            F.marker_corners_in_world(rig.plant, plant_context, table))


# --- the head frame -------------------------------------------------------------------------


def test_head_frame_follows_x_wh() -> None:
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
    plant.Finalize()
    head = builder.AddSystem(HeadPoseSource(scene_graph))
    builder.Connect(head.GetOutputPort("geometry_pose"),
                    scene_graph.get_source_pose_port(head.source_id))
    X_WH = RigidTransform(RollPitchYaw(0.3, -0.2, 1.1), [0.1, -0.4, 0.7])
    source = builder.AddSystem(ConstantValueSource(Value(X_WH)))
    builder.Connect(source.get_output_port(), head.GetInputPort("X_WH"))
    meshcat = Meshcat()
    MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat,
                                   MeshcatVisualizerParams(role=Role.kIllustration))
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    query = scene_graph.get_query_output_port().Eval(scene_graph.GetMyContextFromRoot(context))
    assert query.GetPoseInWorld(head.frame_id).IsExactlyEqualTo(X_WH)

    inspector = scene_graph.model_inspector()
    assert inspector.GetName(head.source_id) == SOURCE_NAME
    assert inspector.GetName(head.frame_id) == FRAME_NAME
    geometries = inspector.GetGeometries(head.frame_id)
    assert sorted(inspector.GetName(g) for g in geometries) == ["head", "world_camera"]
    for g in geometries:  # Illustration only: Meshcat shows them, cameras and contact do not.
        assert inspector.GetIllustrationProperties(g) is not None
        assert inspector.GetPerceptionProperties(g) is None
        assert inspector.GetProximityProperties(g) is None
    diagram.ForcedPublish(context)
    assert meshcat.HasPath(f"/drake/visualizer/{FRAME_NAME}")


# --- the world camera -----------------------------------------------------------------------


def test_camera_samples_at_t0_and_its_k(rig: Rig, frames: dict[str, np.ndarray]) -> None:
    assert rig.camera.period() == pytest.approx(1.0 / FPS)
    assert frames["base"].shape == (HEIGHT, WIDTH, 4)
    camera_context = rig.camera.GetMyContextFromRoot(rig.simulator.get_context())
    rig.render(base_head_pose())
    np.testing.assert_array_equal(
        rig.camera.color_image_unsampled_output_port().Eval(camera_context).data, frames["base"])
    np.testing.assert_array_equal(
        rig.K, F.render_intrinsics(CameraInfo(WIDTH, HEIGHT, FOV_Y).intrinsic_matrix()))
    # Adding a second camera reuses the renderer.
    builder = DiagramBuilder()
    _, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
    for name in ("left", "right"):
        add_world_camera(builder, scene_graph, scene_graph.world_frame_id(), 64, 48, FOV_Y, FPS,
                         name=name)
    assert scene_graph.RendererCount() == 1
    builder.Build()


class _FrameReader(LeafSystem):
    """A periodic discrete update that records (t, image_time, sampled == rendered now)."""

    def __init__(self, period: float):
        super().__init__()
        self.DeclareAbstractInputPort("color_image", Value(ImageRgba8U()))
        self.DeclareAbstractInputPort("color_image_unsampled", Value(ImageRgba8U()))
        self.DeclareVectorInputPort("image_time", 1)
        self.DeclareDiscreteState(1)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._read)
        self.log = []

    def _read(self, context, state) -> None:
        sampled = np.array(self.get_input_port(0).Eval(context).data)
        now = np.array(self.get_input_port(1).Eval(context).data)
        self.log.append((context.get_time(), self.get_input_port(2).Eval(context)[0],
                         np.array_equal(sampled, now)))


def test_a_discrete_reader_gets_the_frame_and_time_of_now() -> None:
    """A discrete update at t_n reads the frame rendered at t_n and image_time t_n (a box
    sliding through the view makes every frame different)."""
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
    plant.RegisterVisualGeometry(plant.world_body(), RigidTransform([0.0, 0.0, 1.0]),
                                 Box(0.5, 0.5, 0.01), "box", [0.5, 0.5, 0.5, 1.0])
    plant.Finalize()
    head = builder.AddSystem(HeadPoseSource(scene_graph))
    builder.Connect(head.GetOutputPort("geometry_pose"),
                    scene_graph.get_source_pose_port(head.source_id))
    sliding = builder.AddSystem(TrajectorySource(PiecewisePolynomial.FirstOrderHold(
        [0.0, 1.0], np.array([[0.0, 1.0]]))))
    pose = builder.AddSystem(_SlidingHead())
    builder.Connect(sliding.get_output_port(), pose.get_input_port())
    builder.Connect(pose.get_output_port(), head.GetInputPort("X_WH"))
    camera, _ = add_world_camera(builder, scene_graph, head.frame_id, 64, 48, FOV_Y, 10.0)
    reader = builder.AddSystem(_FrameReader(0.1))
    for name in ("color_image", "color_image_unsampled", "image_time"):
        builder.Connect(camera.GetOutputPort(name), reader.GetInputPort(name))
    Simulator(builder.Build()).AdvanceTo(0.45)
    assert [round(t, 9) for t, _, _ in reader.log] == [0.0, 0.1, 0.2, 0.3, 0.4]
    for t, image_time, same in reader.log:
        assert image_time == t and same, (t, image_time, same)


class _SlidingHead(LeafSystem):
    """X_WH translated along x by the input."""

    def __init__(self):
        super().__init__()
        self.DeclareVectorInputPort("x", 1)
        self.DeclareAbstractOutputPort(
            "X_WH", lambda: Value(RigidTransform()),
            lambda context, out: out.set_value(
                RigidTransform([self.get_input_port().Eval(context)[0], 0.0, 0.0])))


def table_diffuse(rig: Rig) -> np.ndarray:
    """The diffuse RGB of the table top's visual ("top_visual" in models/scene/table.sdf)."""
    inspector = rig.scene_graph.model_inspector()
    body = rig.plant.GetBodyByName("body", rig.plant.GetModelInstanceByName(F.TABLE_MODEL))
    top, = [g for g in inspector.GetGeometries(rig.plant.GetBodyFrameIdOrThrow(body.index()),
                                                Role.kPerception)
            if inspector.GetName(g).endswith("top_visual")]
    rgba = inspector.GetPerceptionProperties(top).GetProperty("phong", "diffuse")
    return np.array([rgba.r(), rgba.g(), rgba.b()])


def test_base_view_shows_the_table_and_its_markers(rig: Rig, frames: dict[str, np.ndarray],
                                                   markers) -> None:
    image = frames["base"]
    # The lower middle of the view is table top: the table's diffuse colour, shaded.
    region = image[int(0.6 * HEIGHT):int(0.85 * HEIGHT), int(0.3 * WIDTH):int(0.7 * WIDTH), :3]
    rgb = region.reshape(-1, 3).astype(float)
    chroma = rgb / np.maximum(rgb.sum(axis=1, keepdims=True), 1.0)
    diffuse = table_diffuse(rig)
    table_like = (np.abs(chroma - diffuse / diffuse.sum()).max(axis=1) < 0.02) & (
        rgb.sum(axis=1) > 150)
    assert np.mean(table_like) > 0.8
    table, _, _ = markers
    detections = F.detect_markers(image)
    assert len(set(detections) & set(F.table_marker_ids(table))) >= 3


def test_head_geometry_is_invisible_to_cameras(rig: Rig, frames: dict[str, np.ndarray]) -> None:
    """The same views rendered in a scene with no head geometry at all are identical."""
    builder = DiagramBuilder()
    _, scene_graph = add_scene(builder)
    scene_graph.AddRenderer(WORLD_RENDERER_NAME, MakeRenderEngineVtk(
        RenderEngineVtkParams(default_clear_color=np.array(CLEAR_COLOR))))
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    query = scene_graph.get_query_output_port().Eval(scene_graph.GetMyContextFromRoot(context))
    core = RenderCameraCore(WORLD_RENDERER_NAME, CameraInfo(WIDTH, HEIGHT, FOV_Y), ClippingRange(0.05, 5.0),
                            RigidTransform())
    camera = ColorRenderCamera(core, False)

    def render_without_head(X_WC: np.ndarray) -> np.ndarray:
        return np.array(query.RenderColorImage(camera, scene_graph.world_frame_id(),
                                               RigidTransform(X_WC)).data)

    np.testing.assert_array_equal(frames["base"], render_without_head(base_head_pose()))
    # A camera 0.4 m in front of the face, looking back at it, sees no head either.
    X_WH = base_head_pose()
    X_WE = look_at(X_WH[:3, 3] + 0.4 * X_WH[:3, 2], X_WH[:3, 3])
    with_head, _ = rig.render(X_WH)
    query_with_head = rig.scene_graph.get_query_output_port().Eval(
        rig.scene_graph.GetMyContextFromRoot(rig.simulator.get_context()))
    facing = np.array(query_with_head.RenderColorImage(camera, rig.scene_graph.world_frame_id(),
                                                       RigidTransform(X_WE)).data)
    np.testing.assert_array_equal(facing, render_without_head(X_WE))


def test_moving_the_head_moves_the_view_and_the_pnp_pose(rig: Rig, frames: dict[str, np.ndarray],
                                                         markers) -> None:
    table, _, corners_W = markers
    moved_by = pose_error(base_head_pose(), X_WH_MOVED)
    assert moved_by[0] > 0.1 and moved_by[1] > 4.0
    difference = np.abs(frames["base"][:, :, :3].astype(int) - frames["moved"][:, :, :3]).mean()
    assert difference > 10.0
    for name, X_WH in (("base", base_head_pose()), ("moved", X_WH_MOVED)):
        pose = F.estimate_camera_pose(F.detect_markers(frames[name]), corners_W, rig.K,
                                      table_ids=F.table_marker_ids(table))
        assert pose is not None, name
        position_error, rotation_error = pose_error(X_WH, pose.X_WC)
        assert position_error < 0.01, name
        assert rotation_error < 1.0, name


# --- the gaze point -------------------------------------------------------------------------


def test_direction_to_pixel() -> None:
    K = np.array([[500.0, 0.0, 320.0], [0.0, 510.0, 240.0], [0.0, 0.0, 1.0]])
    np.testing.assert_allclose(direction_to_pixel([0.0, 0.0, 1.0], K), [320.0, 240.0])
    np.testing.assert_allclose(direction_to_pixel([0.2, -0.1, 2.0], K), [370.0, 214.5])
    np.testing.assert_allclose(direction_to_pixel([0.4, -0.2, 4.0], K), [370.0, 214.5])
    for behind in ([0.0, 0.0, -1.0], [0.3, 0.1, 0.0], [np.nan, 0.0, 1.0]):
        assert np.all(np.isnan(direction_to_pixel(behind, K)))


def make_gaze_camera(K: np.ndarray, period: float = 1.0 / 30.0):
    dut = GazeCamera(K, WIDTH, HEIGHT, period)
    simulator = Simulator(dut)
    context = simulator.get_mutable_context()

    def set_inputs(d_C, confidence) -> None:
        dut.GetInputPort("gaze_direction_C").FixValue(context, np.asarray(d_C, dtype=float))
        dut.GetInputPort("gaze_confidence").FixValue(context, [confidence])

    def gaze_point() -> np.ndarray:
        return dut.GetOutputPort("gaze_point").Eval(context)

    return dut, simulator, set_inputs, gaze_point


def test_gaze_at_a_world_point_lands_on_its_projection(rig: Rig) -> None:
    X_WH = X_WH_MOVED
    p_W = np.array([0.62, -0.10, 0.07])
    d_C = F.points_in_camera(X_WH, p_W)[0]
    d_C /= np.linalg.norm(d_C)
    dut, simulator, set_inputs, gaze_point = make_gaze_camera(rig.K)
    set_inputs(d_C, 0.83)
    np.testing.assert_array_equal(gaze_point()[2:], [0.0, np.nan])  # No sample yet.
    simulator.AdvanceTo(0.0)
    out = gaze_point()
    np.testing.assert_allclose(out[:2], F.project_points(X_WH, rig.K, p_W)[0], atol=1e-9, rtol=0)
    assert out[2] == 0.83 and out[3] == 0.0
    np.testing.assert_array_equal(dut.GetOutputPort("intrinsics").Eval(
        simulator.get_context()), rig.K.ravel())
    set_inputs(-d_C, 0.5)  # Behind the camera.
    simulator.AdvanceTo(0.04)
    out = gaze_point()
    assert np.all(np.isnan(out[:2])) and out[2] == 0.5


def test_gaze_point_is_sampled_and_held(rig: Rig) -> None:
    period = 1.0 / 30.0
    dut, simulator, set_inputs, gaze_point = make_gaze_camera(rig.K, period)
    set_inputs([0.0, 0.0, 1.0], 0.9)
    simulator.AdvanceTo(0.25)  # Samples at 0, 1/30, ..., 7/30.
    out = gaze_point()
    assert out[3] == pytest.approx(7 * period, abs=1e-12)
    np.testing.assert_allclose(out[:3], [rig.K[0, 2], rig.K[1, 2], 0.9])
    set_inputs([0.1, 0.0, 1.0], 0.2)
    simulator.AdvanceTo(0.26)  # Before the next sample (8/30 = 0.2667): the old value holds.
    np.testing.assert_array_equal(gaze_point(), out)
    simulator.AdvanceTo(0.27)
    out = gaze_point()
    assert out[3] == pytest.approx(8 * period, abs=1e-12)
    np.testing.assert_allclose(out[:3], [rig.K[0, 2] + 0.1 * rig.K[0, 0], rig.K[1, 2], 0.2])


def test_gaze_pixels_match_the_rendered_pixels(rig: Rig, frames, markers) -> None:
    """Gaze toward a marker corner lands on the detected corner: GazeCamera's pixels (through
    the K of add_world_camera) and the rendered image share one convention. A half-pixel error
    in K (VTK's offset) would show as a 0.5 px mean residual."""
    _, _, corners_W = markers
    residuals = []
    for name, X_WH in (("base", base_head_pose()), ("moved", X_WH_MOVED)):
        for marker_id, detected in F.detect_markers(frames[name]).items():
            d_C = F.points_in_camera(X_WH, corners_W[marker_id])
            gazed = np.array([direction_to_pixel(d, rig.K) for d in d_C])
            residuals.append(detected - gazed)
    residuals = np.concatenate(residuals)
    assert len(residuals) >= 40
    assert np.all(np.abs(residuals.mean(axis=0)) < 0.25), residuals.mean(axis=0)
    assert np.sqrt(np.mean(np.sum(residuals ** 2, axis=1))) < 1.5


def test_gaze_camera_rejects_bad_arguments() -> None:
    with pytest.raises(ValueError, match="3x3"):
        GazeCamera(np.eye(2), WIDTH, HEIGHT)
    with pytest.raises(ValueError, match="period"):
        GazeCamera(np.eye(3), WIDTH, HEIGHT, period=0.0)
