"""Live gaze from a Pupil tracker, as the same ``gaze_point`` a :class:`GazeCamera` reports."""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import Context, DiscreteValues

from drake_sa.gaze.systems.gaze_source import NO_GAZE, GazeSource
from drake_sa.trackers.pupil import normalized_to_pixels
from drake_sa.trackers.pupil_network import GazeSample, PupilGazeClient, pupil_to_sim_time


class LiveGaze(GazeSource):
    """Polls a :class:`~drake_sa.trackers.pupil_network.PupilGazeClient` every ``period`` and reports the
    newest gaze sample as a point on the world camera's image.

    .. pydrake_system::

        name: LiveGaze
        output_ports:
        - gaze_point
        - received_count
        - dropped_count

    ``gaze_point`` (4) is [x_px, y_px, confidence, t], as :class:`GazeCamera
    <drake_sa.gaze.systems.gaze_camera.GazeCamera>`'s, so this system can replace it: the newest
    (latest Pupil timestamp) valid sample of those received in the period, in pixels of a
    ``width`` × ``height`` world image (:func:`drake_sa.trackers.pupil.normalized_to_pixels`; a point outside the image is
    still reported, as Pupil does), its confidence and its time on the simulation's clock.
    A sample is held until a newer one arrives, for at most ``max_age_s`` of wall-clock time;
    with no sample for longer, or while the client is not connected, it is [NaN, NaN, 0, NaN],
    as before the first sample (the update at t = 0 polls already).

    Time: the first sample received fixes the offset between Pupil's clock and the
    simulation's, t = pupil_t − pupil_t0 + sim_t0
    (:func:`~drake_sa.trackers.pupil_network.pupil_to_sim_time`), with pupil_t0 the newest
    timestamp of the update that received it and sim_t0 that update's time (no sample is ever
    placed in the simulation's future). The client only passes plausible
    timestamps (:class:`~drake_sa.trackers.pupil_network.GazeClock`: no 1e18, 2^64 − 1 or −5 can
    anchor the clock or jump it). The anchor (pupil_t0, sim_t0) is discrete state; a
    reconnection keeps it; when the client reports that another tracker clock took over
    (``clock_resets``: a restarted Capture, or its clock set), the next sample anchors it
    again, so the mapped times go on from the simulation's time instead of jumping.

    ``received_count`` and ``dropped_count`` (1 each) are the client's counts of valid samples
    received and of messages dropped for any reason (not gaze, an implausible timestamp, over
    the size bound; the client counts each reason), as of the last update.

    The client lives outside the Context: the samples it returns are consumed by the update
    that polled them, so this system is as unrepeatable as the tracker it listens to, and a
    simulation with it should run at a realtime rate of 1.
    """

    def __init__(self, client: PupilGazeClient, width: int, height: int,
                 period: float = 1.0 / 30.0, max_age_s: float = 0.25,
                 max_messages: int = 10000):
        super().__init__()
        self._set_camera(width, height, period)
        if not max_age_s > 0:
            raise ValueError(f"LiveGaze: max_age_s must be positive, got {max_age_s}")
        self._client = client
        self._max_age_s = float(max_age_s)
        self._max_messages = int(max_messages)
        self._point = self.DeclareDiscreteState(NO_GAZE.copy())
        self._received = self.DeclareDiscreteState(1)
        self._dropped = self.DeclareDiscreteState(1)
        # pupil_t0, sim_t0, and the client's clock_resets when they were set
        self._anchor = self.DeclareDiscreteState(np.array([np.nan, np.nan, 0.0]))
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._sample)
        self.DeclareStateOutputPort("gaze_point", self._point)
        self.DeclareStateOutputPort("received_count", self._received)
        self.DeclareStateOutputPort("dropped_count", self._dropped)

    @property
    def client(self) -> PupilGazeClient:
        return self._client

    def _sample(self, context: Context, state: DiscreteValues) -> None:
        samples = self._client.poll(self._max_messages)
        state.set_value(self._received, [self._client.received_count])
        state.set_value(self._dropped, [self._client.dropped_count])
        if samples:
            newest: GazeSample = max(reversed(samples), key=lambda s: s.timestamp)
            pupil_t0, sim_t0, resets = context.get_discrete_state(self._anchor).value()
            if math.isnan(pupil_t0) or resets != self._client.clock_resets:
                # The newest at this update's time: anchoring the first of a batch would put
                # the newer ones after it in the simulation's future.
                pupil_t0, sim_t0 = newest.timestamp, context.get_time()
                state.set_value(self._anchor, [pupil_t0, sim_t0, self._client.clock_resets])
            x, y = normalized_to_pixels(np.array([newest.norm_x, newest.norm_y]), self._width,
                                        self._height)
            t = pupil_to_sim_time(newest.timestamp, pupil_t0, sim_t0)
            state.set_value(self._point, np.array([x, y, newest.confidence, t]))
        elif (not self._client.connected
              or self._client.seconds_since_last_sample() > self._max_age_s):
            state.set_value(self._point, NO_GAZE.copy())
