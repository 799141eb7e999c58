"""Writes the world-camera video with the gaze heat map of the paper's Figure 2 over it."""

from __future__ import annotations

import logging
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np
from pydrake.common.value import Value
from pydrake.systems.framework import Context, EventStatus, LeafSystem
from pydrake.systems.sensors import ImageRgba8U

from drake_sa.trackers.pupil import DEFAULT_MIN_CONFIDENCE
from drake_sa.gaze.heatmap import render_gaze_overlay

_log = logging.getLogger(__name__)

#: The codec for each file suffix. opencv-python-headless's bundled FFmpeg writes both here.
FOURCC = {".mp4": "mp4v", ".avi": "MJPG"}


class GazeHeatmapRecorder(LeafSystem):
    """Renders the gaze heat map over the world-camera image every 1/``fps`` s into a video.

    Each frame (:func:`drake_sa.gaze.heatmap.render_gaze_overlay`): the camera image, the heat map of
    ``gaze_distribution`` around the visible objects' image centres (Gaussian blobs of radius
    ``sigma_px``, in absolute probability units, JET colours at ``alpha``), each visible object
    labelled "name p", and the gaze marker (green crosshair; a grey ring when the confidence is
    below ``min_confidence``; nothing when there is no gaze).

    .. pydrake_system::

        name: GazeHeatmapRecorder
        input_ports:
        - image
        - gaze_point
        - object_centres
        - object_visible
        - gaze_distribution

    ``image`` is an ImageRgba8U of ``width`` × ``height``; ``gaze_point`` (4) is [x_px, y_px,
    confidence, t] (NaN pixels = no gaze); ``object_centres`` (2G) is [x0, y0, x1, y1, ...]
    px; ``object_visible`` (G) is > 0.5 when object i is in view; ``gaze_distribution`` (G) is
    what to show: the smoothed gaze belief or the per-frame distribution, the caller chooses.

    The file (``.mp4``: 'mp4v' codec, or ``.avi``: MJPG) plays at ``fps``. A periodic publish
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
                 offset: float = 0.0):
        super().__init__()
        self._path = Path(path)
        if self._path.suffix.lower() not in FOURCC:
            raise ValueError(f"GazeHeatmapRecorder: path must end in one of {list(FOURCC)}, "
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
        self._writer: cv2.VideoWriter | None = None
        self._frame_times: list[float] = []
        self._last_time = -np.inf
        self._closed = False

        G = len(self._names)
        self._image_input = self.DeclareAbstractInputPort("image", Value(ImageRgba8U(self._width, self._height)))
        self._gaze_point_input = self.DeclareVectorInputPort("gaze_point", 4)
        self._object_centres_input = self.DeclareVectorInputPort("object_centres", 2 * G)
        self._object_visible_input = self.DeclareVectorInputPort("object_visible", G)
        self._gaze_distribution_input = self.DeclareVectorInputPort("gaze_distribution", G)
        self.DeclarePeriodicPublishEvent(1.0 / self._fps, float(offset), self._write_frame)

    @property
    def path(self) -> Path:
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
            labels=self._labels)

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
        fourcc = FOURCC[self._path.suffix.lower()]
        writer = cv2.VideoWriter(str(self._path), cv2.VideoWriter_fourcc(*fourcc), self._fps,
                                 (self._width, self._height))
        if not writer.isOpened():
            raise RuntimeError(f"GazeHeatmapRecorder: OpenCV cannot write {self._path} with "
                               f"codec '{fourcc}'; try the other of {list(FOURCC)}")
        self._writer = writer

    def close(self) -> None:
        """Finishes the video file. Idempotent; a no-op if no frame was ever written."""
        if self._writer is not None:
            self._writer.release()
            self._writer = None
        self._closed = True
