"""The simulated eye tracker: the gaze point on the world camera's image.

A head-mounted tracker (Pupil Core) reports gaze as a point on its world camera's image. Here
:class:`GazeCamera` projects the simulated eyes' gaze direction (in the head frame H, which the
world camera rides on: :mod:`drake_sa.gaze.systems.world_camera`) through the camera's intrinsics, so the
gaze point and the rendered markers are in one pixel frame. Pixels are OpenCV's (see
:mod:`drake_sa.gaze.fiducials`): (u, v) = (column, row), the top-left pixel's centre at (0, 0).
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import Context, DiscreteValues

from drake_sa.gaze.fiducials import project_points
from drake_sa.gaze.systems.gaze_source import NO_GAZE, GazeSource


def direction_to_pixel(d_C: np.ndarray, K: np.ndarray) -> np.ndarray:
    """The pixel (2,) a direction in the camera frame points at, or NaN (2,).

    ``d_C`` (3,) need not be unit. NaN when it points at or behind the camera's plane
    (d_z <= 0) or is not finite; otherwise the pinhole projection K·d / d_z, exactly
    :func:`drake_sa.gaze.fiducials.project_points` of the point d_C seen from the camera's origin.
    """
    d_C = np.asarray(d_C, dtype=float).reshape(1, 3)
    return project_points(np.eye(4), K, d_C)[0]


class GazeCamera(GazeSource):
    """Samples the tracker's gaze direction and reports it as a point on the world image.

    As a Pupil tracker does: every ``period`` the gaze direction (in the world camera's frame,
    which is the head frame H: +z forward, +x right, +y down) becomes the pixel it points at
    (:func:`direction_to_pixel` with ``K``), reported with the sample's confidence and time.

    .. pydrake_system::

        name: GazeCamera
        input_ports:
        - gaze_direction_C
        - gaze_confidence
        output_ports:
        - gaze_point
        - intrinsics

    ``gaze_direction_C`` (3) is the gaze direction in the camera frame (unit, though any length
    works); ``gaze_confidence`` (1) is the tracker's confidence in [0, 1]. ``gaze_point`` (4)
    is [u, v, confidence, t]: OpenCV pixels of ``K`` (NaN u, v when the direction points
    behind the camera or is not finite; a point outside the image is still reported, as Pupil
    does), the confidence passed through, and the time of the sample. Before the first sample
    (the simulator takes one at t = 0) it is [NaN, NaN, 0, NaN]. ``intrinsics`` (9) is ``K``
    row-major, for the consumers that turn pixels back into rays.

    The sample is a discrete update at t_n = n·period, as is, say, a FiducialLocalizer's
    reading of the :class:`WorldCamera` frame of t_n: a third discrete system updating at t_n
    sees both from t_(n-1), so gaze and image stay paired (compare ``t`` with the frame's time
    when in doubt).
    """

    def __init__(self, K: np.ndarray, width: int, height: int, period: float = 1.0 / 30.0):
        super().__init__()
        self._set_camera(width, height, period, K)
        self._gaze_direction_C_input = self.DeclareVectorInputPort("gaze_direction_C", 3)
        self._gaze_confidence_input = self.DeclareVectorInputPort("gaze_confidence", 1)
        sample = self.DeclareDiscreteState(NO_GAZE.copy())
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._sample)
        self.DeclareStateOutputPort("gaze_point", sample)
        self._declare_intrinsics_port()

    def _sample(self, context: Context, state: DiscreteValues) -> None:
        d_C = self._gaze_direction_C_input.Eval(context)
        confidence = self._gaze_confidence_input.Eval(context)[0]
        u, v = direction_to_pixel(d_C, self._K)
        state.set_value(0, np.array([u, v, confidence, context.get_time()]))
