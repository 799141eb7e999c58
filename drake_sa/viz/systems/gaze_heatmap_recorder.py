"""Writes the world-camera video with the gaze heat map of the paper's Figure 2 over it."""

from __future__ import annotations

import contextlib
import logging
import os
import sys
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np
from pydrake.common.value import AbstractValue, Value
from pydrake.math import RigidTransform
from pydrake.systems.framework import Context, EventStatus, LeafSystem
from pydrake.systems.sensors import ImageRgba8U

from drake_sa.common.confidence import DEFAULT_MIN_CONFIDENCE
from drake_sa.gaze.fiducials import in_view, project_points
from drake_sa.gaze.heatmap import render_gaze_overlay

_log = logging.getLogger(__name__)

#: The codecs tried for each file suffix, in order, with the suffix each writes. An .mp4 is
#: H.264 where OpenCV's FFmpeg has an H.264 encoder; opencv-python-headless's wheels have none
#: (no x264), so it falls back to VP9 in WebM, the other codec every current browser plays.
#: MPEG-4 Part 2 ('mp4v'), which such wheels do write, is not used: Chromium cannot play it.
CODECS = {".mp4": (("avc1", ".mp4"), ("VP90", ".webm")), ".webm": (("VP90", ".webm"),),
          ".avi": (("MJPG", ".avi"),)}


@contextlib.contextmanager
def _quiet_native_stderr():
    """Keeps FFmpeg's and OpenCV's C-level messages about codecs it tries (and does not have)
    off the terminal while a writer is opened."""
    os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")
    level = cv2.utils.logging.getLogLevel()
    cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_SILENT)
    sys.stderr.flush()
    saved = os.dup(2)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 2)
            yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)
        cv2.utils.logging.setLogLevel(level)


def open_video_writer(path: Path, fps: float, width: int, height: int
                      ) -> tuple[cv2.VideoWriter, Path, str]:
    """A writer for ``path`` with the first codec of :data:`CODECS` OpenCV can write, the file it
    writes (its suffix may differ from ``path``'s) and the codec."""
    for fourcc, suffix in CODECS[path.suffix.lower()]:
        target = path.with_suffix(suffix)
        with _quiet_native_stderr():
            writer = cv2.VideoWriter(str(target), cv2.VideoWriter_fourcc(*fourcc), fps,
                                     (width, height))
        if writer.isOpened():
            return writer, target, fourcc
        writer.release()
    tried = ", ".join(f for f, _ in CODECS[path.suffix.lower()])
    raise RuntimeError(f"GazeHeatmapRecorder: OpenCV cannot write {path} with any of {tried}; "
                       "try a .avi (MJPG)")


class GazeHeatmapRecorder(LeafSystem):
    """Renders the gaze heat map over the world-camera image every 1/``fps`` s into a video.

    Each frame (:func:`drake_sa.gaze.heatmap.render_gaze_overlay`): the camera image, the heat map of
    ``gaze_distribution`` around the visible objects' image centres (Gaussian blobs of radius
    ``sigma_px``, in absolute probability units, JET colours at ``alpha``), each visible object
    labelled "name p" (the ``true_goal`` ringed and marked "(goal)"), the gaze marker (green
    crosshair; a grey ring when the confidence is below ``min_confidence``; nothing when there
    is no gaze), the colour scale titled ``belief_name`` and, top left, the time and
    ``belief_name``. Given the goal's marker in the world (``goal_marker_W``) and the camera's
    intrinsics ``K``, the goal keeps its ring and label while its marker is hidden (the arm in
    front of it): at the marker's projection through the estimated camera pose (inputs
    ``X_WC`` and ``camera_pose_valid``, the FiducialLocalizer's), while that is in view.

    .. pydrake_system::

        name: GazeHeatmapRecorder
        input_ports:
        - image
        - gaze_point
        - object_centres
        - object_visible
        - gaze_distribution
        - X_WC (optional)
        - camera_pose_valid (optional)

    ``image`` is an ImageRgba8U of ``width`` × ``height``; ``gaze_point`` (4) is [x_px, y_px,
    confidence, t] (NaN pixels = no gaze); ``object_centres`` (2G) is [x0, y0, x1, y1, ...]
    px; ``object_visible`` (G) is > 0.5 when object i is in view; ``gaze_distribution`` (G) is
    what to show: the smoothed gaze belief or the per-frame distribution, the caller chooses.

    The file plays at ``fps``: an ``.mp4`` is H.264 where OpenCV can write it, else VP9 in a
    ``.webm`` beside it (:data:`CODECS`; :attr:`path` is the file written), which browsers
    play; ``.webm`` is VP9 and ``.avi`` MJPG. A periodic publish
    at t = ``offset`` + k/``fps`` writes one frame per period, so simulating [0, T] with the
    default offset 0 writes floor(T·fps) + 1 frames: t = 0 is included (Simulator.Initialize
    publishes it) and so is t = T when k/fps lands on T exactly (1 s at 30 fps: 31 frames;
    but 3·0.1 = 0.30000000000000004, so 0.3 s at 10 fps gives 3, not 4).

    Timing: a publish sees the discrete state *before* the updates due at the same time, so a
    frame at t_k shows the world camera's (ZeroOrderHold) sample from t_(k-1), and the frame at
    t = 0 its initial, all-black image. With ``offset`` = 0.5/fps (and the camera at the same
    rate) every frame shows the newest sample instead, half a period after it was taken.

    The writer opens at the first frame and :meth:`close` finishes the file: call it when the
    simulation is done (it is safe to call twice, or when nothing was written). Until then an
    MP4 has no index: if the process dies first, players refuse the file. There
    is no forced publish, so a ``ForcedPublish`` of the diagram adds no frame, and a publish
    at the time of the last frame (e.g. a second ``Initialize``) is skipped; one at an
    earlier time raises, since the file would go back in time.
    """

    def __init__(self, path: str | Path, fps: float, width: int, height: int,
                 goal_names: Sequence[str], sigma_px: float, *, alpha: float = 0.5,
                 min_confidence: float = DEFAULT_MIN_CONFIDENCE, labels: bool = True,
                 offset: float = 0.0, true_goal: int | None = None,
                 belief_name: str = "p(goal | gaze)", goal_marker_W: np.ndarray | None = None,
                 K: np.ndarray | None = None):
        super().__init__()
        self._path = Path(path)
        if self._path.suffix.lower() not in CODECS:
            raise ValueError(f"GazeHeatmapRecorder: path must end in one of {list(CODECS)}, "
                             f"got {self._path}")
        if not fps > 0 or width <= 0 or height <= 0 or not sigma_px > 0:
            raise ValueError("GazeHeatmapRecorder: fps, width, height and sigma_px must be "
                             "positive")
        if not 0.0 <= offset < 1.0 / fps:
            raise ValueError(f"GazeHeatmapRecorder: offset must be in [0, 1/fps), got {offset}")
        self._names = list(goal_names)
        if not self._names:
            raise ValueError("GazeHeatmapRecorder: need at least one goal")
        self._fps = float(fps)
        self._width, self._height = int(width), int(height)
        self._sigma_px = float(sigma_px)
        self._alpha = float(alpha)
        self._min_confidence = float(min_confidence)
        self._labels = bool(labels)
        self._true_goal, self._belief_name = true_goal, belief_name
        self._writer: cv2.VideoWriter | None = None
        self._frame_times: list[float] = []
        self._last_time = -np.inf
        self._closed = False

        G = len(self._names)
        self._image_input = self.DeclareAbstractInputPort(
            "image", Value(ImageRgba8U(self._width, self._height)))
        self._gaze_point_input = self.DeclareVectorInputPort("gaze_point", 4)
        self._object_centres_input = self.DeclareVectorInputPort("object_centres", 2 * G)
        self._object_visible_input = self.DeclareVectorInputPort("object_visible", G)
        self._gaze_distribution_input = self.DeclareVectorInputPort("gaze_distribution", G)
        self._goal_marker_W = None
        if goal_marker_W is not None:
            if K is None or true_goal is None:
                raise ValueError("GazeHeatmapRecorder: goal_marker_W needs K and true_goal")
            self._goal_marker_W = np.asarray(goal_marker_W, dtype=float).reshape(1, 3)
            self._K = np.asarray(K, dtype=float)
            self._X_WC_input = self.DeclareAbstractInputPort(
                "X_WC", AbstractValue.Make(RigidTransform()))
            self._pose_valid_input = self.DeclareVectorInputPort("camera_pose_valid", 1)
        self.DeclarePeriodicPublishEvent(1.0 / self._fps, float(offset), self._write_frame)

    @property
    def path(self) -> Path:
        """The video file: the given path, or its .webm fallback once the first frame is written
        (see :data:`CODECS`)."""
        return self._path

    @property
    def frames_written(self) -> int:
        return len(self._frame_times)

    @property
    def frame_times(self) -> list[float]:
        """The context time of each frame written, in file order."""
        return list(self._frame_times)

    def render(self, context: Context) -> np.ndarray:
        """The frame for ``context``: (height, width, 3) uint8 **RGB** (the file holds BGR)."""
        image = self._image_input.Eval(context)
        if (image.width(), image.height()) != (self._width, self._height):
            raise ValueError(f"GazeHeatmapRecorder: image is {image.width()}x{image.height()}, "
                             f"the video {self._width}x{self._height}")
        return render_gaze_overlay(
            image.data, self._gaze_point_input.Eval(context),
            self._object_centres_input.Eval(context),
            self._object_visible_input.Eval(context),
            self._gaze_distribution_input.Eval(context), self._sigma_px,
            names=self._names, alpha=self._alpha, min_confidence=self._min_confidence,
            labels=self._labels, true_goal=self._true_goal,
            caption=f"t = {context.get_time():6.2f} s   {self._belief_name}",
            scale_title=self._belief_name, goal_xy=self._goal_xy(context))

    def _goal_xy(self, context: Context) -> np.ndarray | None:
        """The goal marker's pixel through the estimated camera pose; None without a pose or
        out of view."""
        if self._goal_marker_W is None or not self._pose_valid_input.Eval(context)[0] > 0.5:
            return None
        X_WC = self._X_WC_input.Eval(context).GetAsMatrix4()
        xy = project_points(X_WC, self._K, self._goal_marker_W)
        return xy[0] if in_view(xy, self._width, self._height)[0] else None

    def _write_frame(self, context: Context) -> EventStatus:
        t = context.get_time()
        if t == self._last_time:
            _log.warning("GazeHeatmapRecorder: second publish at t=%.4f s skipped", t)
            return EventStatus.DidNothing()
        if t < self._last_time:
            return EventStatus.Failed(self, f"publish at t={t:.4f} s after a frame at "
                                      f"t={self._last_time:.4f} s: the video cannot go back "
                                      "in time (close() it and use a new recorder)")
        if self._closed:
            return EventStatus.Failed(self, f"{self._path} is already closed")
        frame = self.render(context)
        if self._writer is None:
            self._open()
        self._writer.write(cv2.cvtColor(frame, cv2.COLOR_RGB2BGR))
        self._frame_times.append(t)
        self._last_time = t
        return EventStatus.Succeeded()

    def _open(self) -> None:
        self._path.parent.mkdir(parents=True, exist_ok=True)
        self._writer, self._path, fourcc = open_video_writer(self._path, self._fps,
                                                             self._width, self._height)
        _log.debug("GazeHeatmapRecorder: writing %s (%s)", self._path, fourcc)

    def close(self) -> None:
        """Finishes the video file. Idempotent; a no-op if no frame was ever written."""
        if self._writer is not None:
            self._writer.release()
            self._writer = None
        self._closed = True
