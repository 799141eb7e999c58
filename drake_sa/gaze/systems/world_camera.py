"""The eye tracker's world camera: the rendered scene image, riding on the user's head.

The world camera is an ``RgbdSensor`` on the head frame H
(:class:`~drake_sa.humans.systems.head_pose_source.HeadPoseSource`), sampled every frame period.
Pixels are OpenCV's (see :mod:`drake_sa.gaze.fiducials`): :func:`add_world_camera` returns the K
that matches its rendered pixels in that convention (Drake's renders sit half a pixel off their
``CameraInfo``, VTK's and GL's alike).

Two of Drake's renderers can draw it (:class:`Renderer`): VTK, which renders headless through
EGL anywhere, and Drake's own OpenGL one, which needs an X display (a desktop's, where it can draw
with the GPU, or Xvfb's). On these GPU-less machines both rasterise in software and GL's frame
of the station costs about 0.8x VTK's CPU time at 1280x720 and 0.9x at 640x480
(docs/speed.md). One process uses one of them: VTK's EGL context and GL's GLX context do not
coexist in a process here (a VTK camera after a GL one renders black with "Unable to eglMakeCurrent", a
GL one after VTK fails in GLX).
"""

from __future__ import annotations

import os
from typing import NamedTuple

import numpy as np
from pydrake.common.value import Value
from pydrake.geometry import (
    ClippingRange,
    ColorRenderCamera,
    DepthRange,
    DepthRenderCamera,
    FrameId,
    MakeRenderEngineGl,
    MakeRenderEngineVtk,
    RenderCameraCore,
    RenderEngineGlParams,
    RenderEngineVtkParams,
    Rgba,
    SceneGraph,
)
from pydrake.math import RigidTransform
from pydrake.systems.framework import Context, Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.sensors import CameraInfo, ImageRgba8U, RgbdSensor

from drake_sa.common.modes import Mode
from drake_sa.gaze.fiducials import render_intrinsics

#: The camera renders what lies between these distances from it [m].
CLIPPING_NEAR, CLIPPING_FAR = 0.05, 5.0
#: The world camera renderer's background: the grey the floor renders as (the station hides
#: the floor from cameras, see ``station.CAMERA_HIDDEN_MODELS``), so tags at the table's edge
#: keep their contrast against what lies beyond it.
CLEAR_COLOR = (0.3, 0.3, 0.3)


class Renderer(Mode):
    """Which of Drake's render engines draws the world camera's image."""

    #: RenderEngineVtk: headless through EGL, wherever Drake runs.
    VTK = "vtk"
    #: RenderEngineGl: Drake's OpenGL renderer; needs an X display (``DISPLAY``).
    GL = "gl"


#: The name the world camera's renderer is added to SceneGraph under.
WORLD_RENDERER_NAME = "world"
#: The engine type names SceneGraph reports, whose pixel convention :func:`render_intrinsics`
#: was measured on (tests/gaze/test_fiducials.py and tests/sim/test_render_engine_gl.py).
RENDERER_TYPES = {Renderer.VTK: "RenderEngineVtk", Renderer.GL: "RenderEngineGl"}


def renderer_problem(renderer: Renderer | str) -> str | None:
    """Why ``renderer`` cannot render in this process's environment, or None."""
    if Renderer.parse(renderer) == Renderer.GL and not os.environ.get("DISPLAY"):
        return ("the gl renderer needs an X display and DISPLAY is not set: run under Xvfb "
                "(xvfb-run -a COMMAND) or use vtk, which renders headless")
    return None


def make_render_engine(renderer: Renderer | str):
    """A render engine of the given kind with the world camera's background colour."""
    if Renderer.parse(renderer) == Renderer.GL:
        return MakeRenderEngineGl(RenderEngineGlParams(default_clear_color=Rgba(*CLEAR_COLOR)))
    return MakeRenderEngineVtk(RenderEngineVtkParams(default_clear_color=np.array(CLEAR_COLOR)))


class _ImageSampler(LeafSystem):
    """Holds the input image and the time it was taken, both sampled in one unrestricted update
    every ``period`` from t = 0."""

    def __init__(self, period: float, width: int, height: int):
        super().__init__()
        self._image_input = self.DeclareAbstractInputPort(
            "image", Value(ImageRgba8U(width, height)))
        image = self.DeclareAbstractState(Value(ImageRgba8U(width, height)))
        time = self.DeclareAbstractState(Value(np.nan))
        self._image, self._time = image, time
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, 0.0, self._sample)
        self.DeclareStateOutputPort("image", image)
        self.DeclareVectorOutputPort(
            "image_time", 1,
            lambda context, out: out.SetAtIndex(0, context.get_abstract_state(time).get_value()),
            prerequisites_of_calc={self.xa_ticket()})

    def _sample(self, context: Context, state) -> None:
        state.get_mutable_abstract_state(self._image).set_value(self._image_input.Eval(context))
        state.get_mutable_abstract_state(self._time).set_value(context.get_time())


class WorldCamera(Diagram):
    """An ``RgbdSensor`` whose colour image and its time are sampled every ``period``.

    Like pydrake's ``RgbdSensorDiscrete``, with the same port names and accessors, but:

    - it samples only the colour image: ``RgbdSensorDiscrete`` also renders both depth images
      (32F and 16U, one render each) at every sample, which doubled the cost of a frame here;
    - the image and its time are sampled in one update. Drake runs unrestricted updates
      (which hold abstract values such as images) before discrete ones at the same instant,
      so a periodic *discrete* update at t_n = n·period (e.g. a FiducialLocalizer's) reads the
      frame of t_n and ``image_time`` = t_n; an unrestricted one reads the frame and time of
      t_(n-1). (``RgbdSensorDiscrete`` holds its time in a discrete update, so a discrete
      consumer there reads the frame of t_n labelled t_(n-1).)

    Ports: input ``geometry_query`` (SceneGraph's query object); outputs ``color_image``
    (ImageRgba8U, all zero before the first sample), ``image_time`` (1: the time of the
    sample, NaN before the first), ``color_image_unsampled`` (the sensor's own output,
    rendered on demand at the context's time; a consumer sampling at the same instants shares
    the sample's render through the cache) and ``body_pose_in_world`` (the camera body's
    pose, not sampled).
    """

    def __init__(self, sensor: RgbdSensor, period: float):
        super().__init__()
        self._period = float(period)
        builder = DiagramBuilder()
        self._sensor = builder.AddNamedSystem("rgbd_sensor", sensor)
        intrinsics = sensor.default_color_render_camera().core().intrinsics()
        sampler = builder.AddNamedSystem("color_sampler", _ImageSampler(
            self._period, intrinsics.width(), intrinsics.height()))
        builder.Connect(sensor.color_image_output_port(), sampler.GetInputPort("image"))
        builder.ExportInput(sensor.query_object_input_port(), "geometry_query")
        builder.ExportOutput(sampler.GetOutputPort("image"), "color_image")
        builder.ExportOutput(sampler.GetOutputPort("image_time"), "image_time")
        builder.ExportOutput(sensor.color_image_output_port(), "color_image_unsampled")
        builder.ExportOutput(sensor.body_pose_in_world_output_port(), "body_pose_in_world")
        builder.BuildInto(self)

    def sensor(self) -> RgbdSensor:
        return self._sensor

    def period(self) -> float:
        return self._period

    def query_object_input_port(self):
        return self.GetInputPort("geometry_query")

    def color_image_output_port(self):
        return self.GetOutputPort("color_image")

    def color_image_unsampled_output_port(self):
        return self.GetOutputPort("color_image_unsampled")

    def image_time_output_port(self):
        return self.GetOutputPort("image_time")

    def body_pose_in_world_output_port(self):
        return self.GetOutputPort("body_pose_in_world")


class WorldCameraHandle(NamedTuple):
    camera: WorldCamera
    K: np.ndarray


def world_camera_intrinsics(width: int, height: int, fov_y_rad: float) -> np.ndarray:
    """K (3, 3) of the world camera's rendered pixels in OpenCV's convention; the same K
    serves the ``projected`` localisation, which renders nothing."""
    info = CameraInfo(int(width), int(height), float(fov_y_rad))
    return render_intrinsics(info.intrinsic_matrix())


def add_world_camera(builder: DiagramBuilder, scene_graph: SceneGraph, frame_id: FrameId,
                     width: int, height: int, fov_y_rad: float, fps: float,
                     renderer: Renderer | str = Renderer.VTK,
                     renderer_name: str = WORLD_RENDERER_NAME,
                     name: str = "world_camera") -> WorldCameraHandle:
    """Adds the world camera on frame ``frame_id`` (the head), sampled at ``fps``.

    The camera frame is ``frame_id``'s frame itself (+z forward, +x right, +y down). Adds a
    ``renderer`` engine named ``renderer_name`` to ``scene_graph`` if it has no renderer of
    that name (call this before the diagram's context is created); an existing renderer of
    that name must be one of :data:`RENDERER_TYPES`, whose pixel convention K accounts for.
    The camera sees the perception role only. Connects SceneGraph's query output to it, and
    adds it to ``builder`` as ``name``.

    Returns (camera, K): the :class:`WorldCamera` (its ``color_image`` output is the image
    sampled every 1 / ``fps`` s from t = 0) and the intrinsics (3, 3) of its rendered pixels in
    OpenCV's convention (for :func:`drake_sa.gaze.fiducials.estimate_camera_pose` and
    :class:`GazeCamera`).
    """
    if not scene_graph.HasRenderer(renderer_name):
        problem = renderer_problem(renderer)
        if problem:
            raise ValueError(f"add_world_camera: {problem}")
        scene_graph.AddRenderer(renderer_name, make_render_engine(renderer))
    renderer_type = scene_graph.GetRendererTypeName(renderer_name)
    if not renderer_type.endswith(tuple(RENDERER_TYPES.values())):
        raise ValueError(f"add_world_camera: renderer '{renderer_name}' is a {renderer_type}; "
                         "the returned K is only known for "
                         f"{' and '.join(RENDERER_TYPES.values())}")
    if not fps > 0:
        raise ValueError(f"add_world_camera: fps must be positive, got {fps}")
    info = CameraInfo(int(width), int(height), float(fov_y_rad))
    core = RenderCameraCore(renderer_name, info, ClippingRange(CLIPPING_NEAR, CLIPPING_FAR),
                            RigidTransform())
    # RgbdSensor's constructors all take a depth camera; it is never rendered here.
    sensor = RgbdSensor(parent_id=frame_id, X_PB=RigidTransform(),
                        color_camera=ColorRenderCamera(core, show_window=False),
                        depth_camera=DepthRenderCamera(core, DepthRange(CLIPPING_NEAR,
                                                                         CLIPPING_FAR)))
    camera = builder.AddNamedSystem(name, WorldCamera(sensor, 1.0 / fps))
    builder.Connect(scene_graph.get_query_output_port(), camera.query_object_input_port())
    return WorldCameraHandle(camera, world_camera_intrinsics(width, height, fov_y_rad))
