"""What every gaze source shares: the no-gaze sample, the world image's size and intrinsics.

A gaze source is a LeafSystem with a ``gaze_point`` output (4) = [u, v, confidence, t] in the
world camera's OpenCV pixels: the simulated tracker (:class:`~drake_sa.gaze.systems.gaze_camera.
GazeCamera`), a Pupil recording (:class:`~drake_sa.trackers.systems.recorded_gaze.RecordedPupilGaze`)
or a live Pupil tracker (:class:`~drake_sa.trackers.systems.live_gaze.LiveGaze`). The consumers
(fixation likelihood, heat map, gripper weight) only need that port and the numbers here.
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, Context, LeafSystem

#: ``gaze_point`` when there is no gaze: before the first sample, no sample, a tracker that is
#: down. Every gaze source reports this.
NO_GAZE = np.array([np.nan, np.nan, 0.0, np.nan])


class GazeSource(LeafSystem):
    """The base of the gaze sources: checks and keeps the world image's K, size and period.

    A subclass calls :meth:`_set_camera` before declaring its ports, and
    :meth:`_declare_intrinsics_port` for an ``intrinsics`` output (9, ``K`` row-major).
    """

    def _set_camera(self, width: int, height: int, period: float,
                    K: np.ndarray | None = None) -> None:
        name = type(self).__name__
        if K is not None:
            K = np.array(K, dtype=float)
            if K.shape != (3, 3) or not np.all(np.isfinite(K)):
                raise ValueError(f"{name}: K must be a finite 3x3 matrix, got shape {K.shape}")
        if width <= 0 or height <= 0:
            raise ValueError(f"{name}: image size must be positive, got {width}x{height}")
        if not period > 0:
            raise ValueError(f"{name}: period must be positive, got {period}")
        self._K = K
        self._width, self._height, self._period = int(width), int(height), float(period)

    def _declare_intrinsics_port(self) -> None:
        self.DeclareVectorOutputPort("intrinsics", 9, self._calc_intrinsics,
                                     prerequisites_of_calc={self.nothing_ticket()})

    def _calc_intrinsics(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._K.ravel())

    @property
    def K(self) -> np.ndarray | None:
        """The world image's intrinsics (3, 3) in OpenCV's pixel convention (None: unknown)."""
        return None if self._K is None else self._K.copy()

    @property
    def width(self) -> int:
        return self._width

    @property
    def height(self) -> int:
        return self._height

    @property
    def period(self) -> float:
        """The period of the source's samples [s]."""
        return self._period


__all__ = ["NO_GAZE", "GazeSource"]
