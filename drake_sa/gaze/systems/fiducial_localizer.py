"""The world camera's view of the markers: object centres in the image and the camera's pose."""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping, Sequence

import cv2
import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import Context, DiscreteValues, LeafSystem
from pydrake.systems.sensors import ImageRgba8U

from drake_sa.gaze import fiducials
from drake_sa.gaze.fiducials import Localization

_log = logging.getLogger(__name__)



def _pack(X_WC: np.ndarray) -> np.ndarray:
    """12 floats: p (3) then R (9, row-major)."""
    return np.concatenate([X_WC[:3, 3], X_WC[:3, :3].ravel()])


def _unpack(pose: np.ndarray) -> np.ndarray:
    X = np.eye(4)
    X[:3, 3], X[:3, :3] = pose[:3], pose[3:].reshape(3, 3)
    return X


def pose_error(X_true: np.ndarray, X_est: np.ndarray) -> tuple[float, float]:
    """(position error [m], rotation angle error [deg]) of an estimated pose."""
    R = X_true[:3, :3].T @ X_est[:3, :3]
    angle = math.degrees(math.acos(min(max((np.trace(R) - 1.0) / 2.0, -1.0), 1.0)))
    return float(np.linalg.norm(X_est[:3, 3] - X_true[:3, 3])), angle


class FiducialLocalizer(LeafSystem):
    """Each period: where the objects are in the world camera's image, and where the camera is.

    .. pydrake_system::

        name: FiducialLocalizer
        input_ports:
        - image (detected mode only)
        - X_WC_true
        output_ports:
        - object_centres
        - object_visible
        - X_WC
        - camera_pose_valid
        - camera_pose_time
        - camera_pose_error
        - unknown_marker_count

    Two modes:

    * ``"detected"``: :func:`~drake_sa.gaze.fiducials.detect_markers` on ``image`` (ImageRgba8U,
      e.g. an RgbdSensor's ``color_image``), the objects' centres from their markers
      (:func:`~drake_sa.gaze.fiducials.object_image_centres`) and the camera's pose from the table
      markers (:func:`~drake_sa.gaze.fiducials.estimate_camera_pose`). A pose with ``rms_px`` above
      ``max_rms_px`` or ``position_std_m`` above ``max_position_std_m`` (or NaN) is rejected and
      the last good one is held. ``X_WC_true`` (optional here) only serves the error report.
      A frame that cannot be read (an empty or unreadable image) counts as a frame without
      markers.
    * ``"projected"``: no image; the centres are
      :func:`~drake_sa.gaze.fiducials.projected_image_centres` of ``p_W_markers`` seen from
      ``X_WC_true``, which is also the ``X_WC`` output (for studies without rendering;
      occlusion is not modelled).

    ``object_centres`` (2G) is [x0, y0, x1, y1, ...] in pixels (OpenCV's convention, see
    :mod:`drake_sa.gaze.fiducials`; for Drake renders pass K = ``render_intrinsics(K)``), NaN
    where ``object_visible`` (G, 0/1) is 0. ``X_WC`` (RigidTransform) is the pose estimate, the
    identity until ``camera_pose_valid`` (1) is 1, i.e. until a frame has given a good pose;
    ``camera_pose_time`` (1) is the time of the frame it came from (NaN before), so a consumer
    can tell a held pose from a fresh one. ``camera_pose_error`` (2) is [position m, rotation
    deg] of the ``X_WC`` output against ``X_WC_true`` at the same frame (0 in projected mode,
    NaN without a pose or without ``X_WC_true``). ``unknown_marker_count`` (1) counts, over all
    frames, the detected markers that are neither an object's nor the table's (one per marker
    per frame); they are otherwise ignored.

    Timing: the update at t_n reads the frame at t_n, and its results are the state seen from
    t_{n+1} on (Drake's x[n+1] = f(u[n])): one period of latency, as a real detector has, the
    same in both modes so that they can be swapped. Before the first frame nothing is
    visible and there is no pose.
    """

    def __init__(self, objects: Sequence[str], marker_to_object: Mapping[int, str],
                 table_corners_W: Mapping[int, np.ndarray], p_W_markers: np.ndarray,
                 K: np.ndarray, width: int, height: int,
                 mode: Localization | str = Localization.DETECTED,
                 period: float = 1.0 / 30.0, *, max_rms_px: float = 2.0,
                 max_position_std_m: float = 0.02, corner_noise_px: float = 1.0,
                 dist: np.ndarray | None = None, normals_W: np.ndarray | None = None):
        """
        Args:
            objects: the goals' object names, in the goals' order (G).
            marker_to_object: marker id -> object name (``fiducials.object_marker_map``).
            table_corners_W: table marker id -> its corners (4, 3) in the world
                (``fiducials.marker_corners_in_world`` restricted to the table's ids).
            p_W_markers: (G, 3) the objects' marker centres in the world (projected mode).
            K: (3, 3) the world camera's intrinsics, OpenCV's pixel convention.
            width, height: the image size [px].
            mode: ``"detected"`` or ``"projected"``.
            period: the camera's period [s].
            max_rms_px, max_position_std_m, corner_noise_px: the pose's acceptance test (the
                std is predicted for ``corner_noise_px`` of corner noise).
            dist: OpenCV distortion coefficients of the camera (None: none).
            normals_W: (G, 3) the object markers' normals, for the projected mode's
                facing test (None: no test).
        """
        super().__init__()
        mode = Localization.parse(mode, "FiducialLocalizer: mode")
        self._objects = list(objects)
        self._marker_to_object = dict(marker_to_object)
        self._corners_W = {int(i): np.asarray(c, dtype=float).reshape(4, 3)
                           for i, c in table_corners_W.items()}
        self._table_ids = sorted(self._corners_W)
        self._p_W_markers = np.asarray(p_W_markers, dtype=float).reshape(-1, 3)
        self._K = np.asarray(K, dtype=float).reshape(3, 3)
        self._width, self._height = int(width), int(height)
        self._mode = mode
        self._max_rms, self._max_std = float(max_rms_px), float(max_position_std_m)
        self._corner_noise = float(corner_noise_px)
        self._dist = dist
        self._normals_W = normals_W
        self._warned = set()
        G = len(self._objects)
        if mode == Localization.PROJECTED and len(self._p_W_markers) != G:
            raise ValueError(f"FiducialLocalizer: p_W_markers has {len(self._p_W_markers)} rows "
                             f"for {G} objects")

        self._image = (self.DeclareAbstractInputPort("image", AbstractValue.Make(ImageRgba8U()))
                       if mode == Localization.DETECTED else None)
        self._X_WC_true = self.DeclareAbstractInputPort(
            "X_WC_true", AbstractValue.Make(RigidTransform()))

        self._centres = self.DeclareDiscreteState(np.full(2 * G, np.nan))
        self._visible = self.DeclareDiscreteState(np.zeros(G))
        self._pose = self.DeclareDiscreteState(_pack(np.eye(4)))
        self._valid = self.DeclareDiscreteState(np.zeros(1))
        self._pose_time = self.DeclareDiscreteState(np.full(1, np.nan))
        self._error = self.DeclareDiscreteState(np.full(2, np.nan))
        self._unknown = self.DeclareDiscreteState(np.zeros(1))
        self.DeclarePeriodicDiscreteUpdateEvent(float(period), 0.0, self._update)

        self.DeclareStateOutputPort("object_centres", self._centres)
        self.DeclareStateOutputPort("object_visible", self._visible)
        self.DeclareAbstractOutputPort(
            "X_WC", lambda: AbstractValue.Make(RigidTransform()), self._calc_X_WC,
            prerequisites_of_calc={self.discrete_state_ticket(self._pose)})
        self.DeclareStateOutputPort("camera_pose_valid", self._valid)
        self.DeclareStateOutputPort("camera_pose_time", self._pose_time)
        self.DeclareStateOutputPort("camera_pose_error", self._error)
        self.DeclareStateOutputPort("unknown_marker_count", self._unknown)

    @property
    def mode(self) -> str:
        return self._mode

    def _warn_once(self, key: str, message: str, *args) -> None:
        if key not in self._warned:
            self._warned.add(key)
            _log.warning(message + " (reported once)", *args)

    def _true_pose(self, context: Context) -> np.ndarray | None:
        if not self._X_WC_true.HasValue(context):
            return None
        return self._X_WC_true.Eval(context).GetAsMatrix4()

    def _detections(self, context: Context) -> dict[int, np.ndarray]:
        image = self._image.Eval(context)
        if image.width() == 0 or image.height() == 0:
            self._warn_once("empty", "FiducialLocalizer: empty image at t=%.3f s",
                            context.get_time())
            return {}
        if (image.width(), image.height()) != (self._width, self._height):
            self._warn_once("size", "FiducialLocalizer: image is %dx%d, K is for %dx%d",
                            image.width(), image.height(), self._width, self._height)
        try:
            return fiducials.detect_markers(np.asarray(image.data))
        except cv2.error as e:
            self._warn_once("cv2", "FiducialLocalizer: marker detection failed: %s", e)
            return {}

    def _update(self, context: Context, state: DiscreteValues) -> None:
        t = context.get_time()
        X_true = self._true_pose(context)
        if self._mode == Localization.PROJECTED:
            if X_true is None:
                raise RuntimeError("FiducialLocalizer: X_WC_true must be connected in "
                                   "projected mode")
            seen = fiducials.projected_image_centres(X_true, self._K, self._p_W_markers,
                                                     self._width, self._height, self._normals_W)
            X_WC, valid, error, pose_time = X_true, True, (0.0, 0.0), t
        else:
            detections = self._detections(context)
            seen = fiducials.object_image_centres(detections, self._marker_to_object,
                                                  self._objects, known_ids=self._table_ids)
            X_WC = _unpack(context.get_discrete_state(self._pose).value())
            valid = bool(context.get_discrete_state(self._valid).value()[0])
            pose_time = float(context.get_discrete_state(self._pose_time).value()[0])
            estimate = fiducials.estimate_camera_pose(
                detections, self._corners_W, self._K, self._dist, table_ids=self._table_ids,
                corner_noise_px=self._corner_noise)
            if estimate is not None and self._acceptable(estimate):
                X_WC, valid, pose_time = estimate.X_WC, True, t
            error = (pose_error(X_true, X_WC) if valid and X_true is not None
                     else (math.nan, math.nan))
        state.set_value(self._centres, np.asarray(seen.centres, dtype=float).ravel())
        state.set_value(self._visible, np.asarray(seen.visible, dtype=float))
        state.set_value(self._pose, _pack(np.asarray(X_WC, dtype=float)))
        state.set_value(self._valid, [float(valid)])
        state.set_value(self._pose_time, [pose_time])
        state.set_value(self._error, np.asarray(error, dtype=float))
        state.set_value(self._unknown,
                        context.get_discrete_state(self._unknown).value() + seen.num_unknown)

    def _acceptable(self, estimate: fiducials.CameraPose) -> bool:
        return bool(estimate.rms_px <= self._max_rms
                    and estimate.position_std_m <= self._max_std)  # False for NaN

    def _calc_X_WC(self, context: Context, output: AbstractValue) -> None:
        X = _unpack(context.get_discrete_state(self._pose).value())
        output.set_value(RigidTransform(RotationMatrix(X[:3, :3]), X[:3, 3]))
