"""A Pupil Core recording played back as the tracker's world camera and gaze.

:class:`RecordedPupilGaze` stands in for the simulated head (``WorldCamera`` + ``GazeCamera``) or
for the live tracker (``LiveGaze``): its ``color_image``, ``gaze_point`` and ``intrinsics``
outputs are those systems' ports, so a :class:`~drake_sa.gaze.systems.fiducial_localizer.
FiducialLocalizer` in ``"detected"`` mode finds the objects by their AprilTags in the real
video and a :class:`~drake_sa.gaze.systems.fixation_likelihood.FixationGoalLikelihood` runs on the
recorded gaze as it would live.
"""

from __future__ import annotations

import logging
from pathlib import Path

import cv2
import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, Context
from pydrake.systems.sensors import ImageRgba8U

from drake_sa.common.confidence import DEFAULT_MIN_CONFIDENCE
from drake_sa.gaze.systems.gaze_source import NO_GAZE, GazeSource
from drake_sa.trackers.pupil import (
    DataFileError,
    read_gaze_positions,
    read_world_timestamps,
    world_timing_problems,
    world_video_size,
)

_log = logging.getLogger(__name__)

#: The recording's files, by Pupil's names.
WORLD_VIDEO, WORLD_TIMESTAMPS, GAZE_POSITIONS = ("world.mp4", "world_timestamps.npy",
                                                 "gaze_positions.csv")
#: A gaze sample older than this [s] at the recording time is not reported.
MAX_GAZE_AGE_S = 0.1
#: Times within this [s] of a frame's or a sample's timestamp count as at it (the mapping
#: start + t rounds; without it the update at t_n = n·period could miss frame n by 1e-12 s).
TIME_TOLERANCE_S = 1e-6


class RecordedPupilGaze(GazeSource):
    """Plays back a Pupil Core recording: its world video frames and its gaze.

    .. pydrake_system::

        name: RecordedPupilGaze
        output_ports:
        - color_image
        - gaze_point
        - intrinsics
        - frame_index

    The recording directory holds Pupil's ``world.mp4``, ``world_timestamps.npy`` (one Pupil
    time per frame) and ``gaze_positions.csv`` (a Pupil Player export's columns, read by
    :func:`~drake_sa.trackers.pupil.read_gaze_positions`). A missing or malformed file raises the
    readers' :class:`~drake_sa.trackers.pupil.DataFileError`, which names the file (and the line
    and column, or the index): the readers' rules (:mod:`drake_sa.trackers.pupil`) hold here
    too, so confidence outside [0, 1], ±inf, a NaN timestamp, timestamps that go backwards or
    a truncated row are errors, and a blink (NaN position, confidence 0) is a sample of no
    gaze.

    Time: the context time t corresponds to the recording time T = start + t, with
    start = ``start_time`` (Pupil time) or, by default, the first frame's timestamp; a Pupil
    time T maps back to the simulation time T − start.

    Outputs, all pure functions of the context time (see Design):

    * ``color_image`` (ImageRgba8U, W×H of the video): the frame with the latest timestamp
      ≤ T, converted from OpenCV's BGR to RGBA (alpha 255). Before the first frame, all zero
      (as WorldCamera's before its first sample). A video with fewer frames than
      timestamps holds its last decoded frame (a warning is logged once).
    * ``gaze_point`` (4) = [x_px, y_px, confidence, t], as GazeCamera's and LiveGaze's: the
      newest gaze sample with timestamp ≤ T, in pixels of the W×H image (Pupil's bottom-left
      origin flipped, :meth:`~drake_sa.trackers.pupil.GazePositions.pixels`), its confidence and its
      time on the simulation's clock. [NaN, NaN, 0, NaN] when that sample is older than
      ``MAX_GAZE_AGE_S`` (0.1 s), when its confidence is below ``min_confidence`` (a newer
      low-confidence sample hides an older good one, as a live tracker's would), or when
      there is none.
    * ``intrinsics`` (9): ``K`` row-major. K must come from the caller (the Pupil world
      camera's calibration, in OpenCV's pixel convention): recordings do not always carry it.
    * ``frame_index`` (1): the index of the frame in ``color_image`` (−1 before the first).

    Design: rather than periodic updates, every output is computed on demand from the context
    time (cached per time by Drake, and the decoded frame cached here by index). The outputs
    are piecewise constant in t, the recording's own sampling, so any consumer at any period
    sees the frame and gaze of its instant: a FiducialLocalizer updating at t_n reads the frame
    of t_n, as it reads WorldCamera's. (Unlike GazeCamera's state output, a discrete consumer
    at t_n reads the gaze of t_n, not of t_(n-1).) Run the consumers at :attr:`period`, the
    world camera's mean frame period, to see every frame once. There is no state, so a
    simulation is repeatable and can restart at any time.
    The video is read lazily with one open ``cv2.VideoCapture``, forward only: a later frame
    is reached by decoding the ones between; an earlier one (time going backwards, a new
    simulation) reopens the video. The capture lives outside the Context (it only caches what
    is a function of t), so one system should not serve two simulations interleaved, which
    would be correct but slow.
    """

    def __init__(self, recording_dir: Path | str, K: np.ndarray, *,
                 min_confidence: float = DEFAULT_MIN_CONFIDENCE,
                 start_time: float | None = None):
        """
        Args:
            recording_dir: the Pupil recording (``world.mp4``, ``world_timestamps.npy``,
                ``gaze_positions.csv``).
            K: (3, 3) the world camera's intrinsics, OpenCV's pixel convention.
            min_confidence: gaze samples below this confidence are reported as no gaze.
            start_time: the Pupil time at simulation time 0 (None: the first frame's).
        """
        super().__init__()
        self._dir = Path(recording_dir)
        self._min_confidence = float(min_confidence)

        self._video_path = self._dir / WORLD_VIDEO
        timestamps_path = self._dir / WORLD_TIMESTAMPS
        timestamps = read_world_timestamps(timestamps_path)      # finite, in order
        if timestamps.size == 0:
            raise DataFileError(timestamps_path, None, None, "expected at least one timestamp")
        gaze = read_gaze_positions(self._dir / GAZE_POSITIONS, min_confidence=0.0)
        for problem in world_timing_problems(timestamps, gaze.timestamp, timestamps_path,
                                             self._dir / GAZE_POSITIONS):
            _log.warning(problem)
        if not self._video_path.is_file():
            raise DataFileError(self._video_path, None, None, "no such file")
        width, height = world_video_size(self._video_path)
        if width <= 0 or height <= 0:
            raise DataFileError(self._video_path, None, None, f"video size {width}x{height}")

        self._start = float(timestamps[0] if start_time is None else start_time)
        self._frame_times = timestamps - self._start  # simulation times of the frames
        order = np.argsort(gaze.timestamp, kind="stable")
        self._gaze_times = gaze.timestamp[order] - self._start
        self._gaze_pixels = gaze.pixels(width, height)[order]
        self._gaze_confidence = gaze.confidence[order]
        # The world camera's mean frame period (1/30 s for a one-frame recording).
        self._set_camera(width, height, float(np.mean(np.diff(timestamps)))
                         if timestamps.size > 1 else 1.0 / 30.0, K)

        self._capture = None
        self._next_index = 0  # the index of the frame the capture reads next
        self._cached_index = -1  # the index of the frame in self._cached
        self._cached = ImageRgba8U(self._width, self._height)  # all zero
        self._last_readable = None  # the number of frames the video has, once known
        self._warned_short = False

        self.DeclareAbstractOutputPort(
            "color_image", lambda: AbstractValue.Make(ImageRgba8U(self._width, self._height)),
            self._calc_image, prerequisites_of_calc={self.time_ticket()})
        self.DeclareVectorOutputPort("gaze_point", 4, self._calc_gaze,
                                     prerequisites_of_calc={self.time_ticket()})
        self._declare_intrinsics_port()
        self.DeclareVectorOutputPort("frame_index", 1, self._calc_frame_index,
                                     prerequisites_of_calc={self.time_ticket()})

    # --- accessors ------------------------------------------------------------------------------

    @property
    def start_time(self) -> float:
        """The Pupil time at simulation time 0."""
        return self._start

    @property
    def duration(self) -> float:
        """The simulation time of the last frame [s]."""
        return float(self._frame_times[-1])

    def frame_times(self) -> np.ndarray:
        """The frames' simulation times (F,) [s]."""
        return self._frame_times.copy()

    def to_sim_time(self, pupil_time: np.ndarray | float) -> np.ndarray | float:
        """Pupil time → simulation time (T − start)."""
        return np.asarray(pupil_time, dtype=float) - self._start

    # --- the frame ------------------------------------------------------------------------------

    def frame_index_at(self, t: float) -> int:
        """The index (by timestamp) of the frame shown at simulation time t, −1 before any."""
        return int(np.searchsorted(self._frame_times, t + TIME_TOLERANCE_S, side="right")) - 1

    def _open(self) -> None:
        if self._capture is not None:
            self._capture.release()
        self._capture = cv2.VideoCapture(str(self._video_path))
        if not self._capture.isOpened():
            self._capture = None
            raise DataFileError(self._video_path, None, None, "OpenCV cannot open this video")
        self._next_index = 0

    def _frame(self, index: int) -> int:
        """Makes ``self._cached`` the frame ``index`` (or the last decodable one before it);
        returns the index of the frame it holds."""
        if index < 0:
            return -1
        if self._last_readable is not None:
            index = min(index, self._last_readable - 1)
        if index == self._cached_index:
            return index
        if self._capture is None or index < self._next_index:
            self._open()
        bgr = None
        while self._next_index <= index:
            if self._next_index < index:
                ok = self._capture.grab()
                frame = None
            else:
                ok, frame = self._capture.read()
            if not ok:
                break
            self._next_index += 1
            bgr = frame
        if bgr is None:  # the video ended before ``index``
            self._last_readable = self._next_index
            if not self._warned_short:
                self._warned_short = True
                _log.warning("%s: %d frames, but %d timestamps; holding the last frame",
                             self._video_path, self._last_readable, self._frame_times.size)
            if self._last_readable == 0:
                raise DataFileError(self._video_path, None, None, "the video has no frames")
            return self._frame(self._last_readable - 1)
        if bgr.shape[:2] != (self._height, self._width):
            raise DataFileError(self._video_path, None, None,
                                f"frame {index} is {bgr.shape[1]}x{bgr.shape[0]}, the video "
                                f"{self._width}x{self._height}")
        image = ImageRgba8U(self._width, self._height)
        image.mutable_data[:] = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGBA).reshape(
            self._height, self._width, 4)
        self._cached, self._cached_index = image, index
        return index

    def _calc_image(self, context: Context, output: AbstractValue) -> None:
        shown = self._frame(self.frame_index_at(context.get_time()))
        output.set_value(self._cached if shown >= 0 else ImageRgba8U(self._width, self._height))

    def _calc_frame_index(self, context: Context, output: BasicVector) -> None:
        output.SetAtIndex(0, float(self._frame(self.frame_index_at(context.get_time()))))

    # --- the gaze -------------------------------------------------------------------------------

    def gaze_point_at(self, t: float) -> np.ndarray:
        """The ``gaze_point`` (4) at simulation time t."""
        k = int(np.searchsorted(self._gaze_times, t + TIME_TOLERANCE_S, side="right")) - 1
        if k < 0:
            return NO_GAZE.copy()
        t_k, confidence = float(self._gaze_times[k]), float(self._gaze_confidence[k])
        if t - t_k > MAX_GAZE_AGE_S or not confidence >= self._min_confidence:
            return NO_GAZE.copy()
        x, y = self._gaze_pixels[k]
        return np.array([x, y, confidence, t_k])

    def _calc_gaze(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self.gaze_point_at(context.get_time()))

