"""The user's head as a moving SceneGraph frame: a world camera rides on it, Meshcat shows it."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import Value
from pydrake.geometry import (
    Box,
    FramePoseVector,
    GeometryFrame,
    GeometryInstance,
    MakePhongIllustrationProperties,
    SceneGraph,
    Sphere,
)
from pydrake.math import RigidTransform
from pydrake.systems.framework import Context, LeafSystem

#: The name of the geometry source and of its one frame.
SOURCE_NAME = "user_head"
FRAME_NAME = "head"
#: A head-sized sphere [m], its centre in H (camera convention: +z forward, +x right, +y down).
#: A Pupil Core's world camera sits on the frame above the right eye, in front of the brow, so
#: the skull's centre is about 10 cm behind it, a little to its left and below. The sphere's
#: front (z = -0.01) stays behind the camera's image plane.
HEAD_RADIUS = 0.09
HEAD_CENTRE_H = (-0.03, 0.03, -0.10)
HEAD_RGBA = (0.87, 0.70, 0.58, 1.0)
#: The eye tracker's world camera: a small dark box at H's origin, its long side along x.
WORLD_CAMERA_SIZE = (0.03, 0.02, 0.025)
WORLD_CAMERA_RGBA = (0.1, 0.1, 0.1, 1.0)


class HeadPoseSource(LeafSystem):
    """Poses the frame "head" of its own SceneGraph source ("user_head") at the input X_WH.

    Its geometry (a skin-coloured sphere for the head, behind H's origin, and a small dark box
    for the tracker's world camera at H's origin) has only the illustration role: Meshcat shows
    it, cameras (perception) and contact (proximity) never see it. Attach a camera to
    :attr:`frame_id` to render the user's view (``add_world_camera`` in
    :mod:`drake_sa.gaze.systems.gaze_camera`). Everything is registered in the constructor, so
    construct it before the diagram's context is created, and connect ``geometry_pose`` to
    ``scene_graph.get_source_pose_port(head.source_id)``.

    .. pydrake_system::

        name: HeadPoseSource
        input_ports:
        - X_WH
        output_ports:
        - geometry_pose

    ``X_WH`` (abstract RigidTransform) is the head's (= world camera's) pose in the world, in
    the camera convention: +z forward, +x right, +y down. ``geometry_pose`` is the
    FramePoseVector holding it for the head frame.
    """

    def __init__(self, scene_graph: SceneGraph):
        super().__init__()
        self._source_id = scene_graph.RegisterSource(SOURCE_NAME)
        self._frame_id = scene_graph.RegisterFrame(self._source_id, GeometryFrame(FRAME_NAME))
        for name, shape, X_HG, rgba in (
                ("head", Sphere(HEAD_RADIUS), RigidTransform(np.array(HEAD_CENTRE_H)),
                 HEAD_RGBA),
                ("world_camera", Box(*WORLD_CAMERA_SIZE), RigidTransform(), WORLD_CAMERA_RGBA)):
            instance = GeometryInstance(X_HG, shape, name)
            instance.set_illustration_properties(MakePhongIllustrationProperties(np.array(rgba)))
            scene_graph.RegisterGeometry(self._source_id, self._frame_id, instance)
        self._X_WH_input = self.DeclareAbstractInputPort("X_WH", Value(RigidTransform()))
        # Cached on the input alone: SceneGraph pulls the pose at every plant step.
        self.DeclareAbstractOutputPort("geometry_pose", lambda: Value(FramePoseVector()),
                                       self._calc_geometry_pose,
                                       prerequisites_of_calc={self.all_input_ports_ticket()})

    @property
    def source_id(self):
        """The SourceId of "user_head" in the scene graph."""
        return self._source_id

    @property
    def frame_id(self):
        """The FrameId of the head frame H (the world camera's frame)."""
        return self._frame_id

    def _calc_geometry_pose(self, context: Context, output) -> None:
        X_WH = self._X_WH_input.Eval(context)
        poses = output.get_mutable_value()
        poses.clear()
        poses.set_value(self._frame_id, X_WH)
