"""Pupil Capture's network API: a gaze client, and a loopback stand-in that speaks it.

The protocol (Pupil Capture's IPC backbone): a REQ socket on Capture's Pupil
Remote port (50020) sends ``SUB_PORT`` and gets the backbone's publisher port back as a string;
a SUB socket connects to that port and subscribes to a topic prefix (``gaze.``). Each message
is two frames: the topic (``gaze.3d.01.``, ``gaze.3d.0.``, ...) and a msgpack dict with
``topic``, ``norm_pos`` ([x, y], normalised, origin at the image's BOTTOM-left), ``confidence``
([0, 1]), ``timestamp`` (s, Pupil clock), ``base_data`` (the pupil data it came from) and, for
3d gaze, ``gaze_point_3d``.

:class:`PupilGazeClient` is the receiving end: non-blocking, it never raises on bad data, and
it reconnects by itself when the tracker goes away. The publishing end, for tests and demos
without a tracker, is :class:`drake_sa.trackers.pupil_standin.StandInPupilCapture`. No Drake in
here.

What the client accepts (a live stream must not stop on one bad message: every message refused
is dropped, counted and logged, the first of each kind as a warning):

- a message of at most MAX_MESSAGE_BYTES (1 MiB; a gaze datum is a few kB): a bigger one is
  dropped as it is read, and the samples beside it are kept (counted in
  :attr:`PupilGazeClient.oversize_count`). Beyond MAX_WIRE_MESSAGE_BYTES (16 MiB), ZMQ refuses
  it as soon as its header arrives (ZMQ_MAXMSGSIZE), so none fills memory; that cuts the
  connection, which the client sees on its socket monitor and replaces at once with a new
  handshake (one reconnection per such message, counted the same way; the samples in flight
  then are lost);
- a gaze datum (:func:`decode_gaze`): two frames, a msgpack map with a finite ``timestamp``,
  ``confidence`` in [0, 1] and ``norm_pos`` of two numbers (NaN only with confidence 0: a
  blink, as Pupil sends them); else :attr:`~PupilGazeClient.garbage_count`;
- a plausible timestamp (:class:`GazeClock`): in [0, MAX_PUPIL_TIME_S] (1e10 s; Pupil's clock
  counts seconds since boot, or since 1970 after a time sync), and within MAX_CLOCK_STEP_S
  (10 s) of the running clock: no more than that before the last accepted sample, nor more
  than that plus the wall-clock time since it after it. CLOCK_RESYNC_SAMPLES (10) samples in a
  row that agree with one another on another clock (a restarted Capture) become the running
  clock (counted in :attr:`~PupilGazeClient.clock_resets`) once the running one has been silent
  for CLOCK_SILENCE_S (0.5 s), so a burst of bad timestamps inside a good stream never takes
  it over; the others are :attr:`~PupilGazeClient.bad_time_count`.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Sequence
from pathlib import Path
from typing import NamedTuple

import msgpack
import zmq
from zmq.utils.monitor import recv_monitor_message

from drake_sa.trackers.pupil import GAZE_COLUMNS, GAZE_TIMESTAMP, gaze_columns, read_number_table

_log = logging.getLogger(__name__)

#: Pupil Remote's default port.
PUPIL_REMOTE_PORT = 50020
#: The one address the stand-in ever binds.
LOOPBACK = "127.0.0.1"
#: The topic the loaders give samples when the file does not say (3d gaze from both eyes).
DEFAULT_GAZE_TOPIC = "gaze.3d.01."
#: The largest message the client accepts [bytes]: Capture's gaze datum, with the one or two
#: pupil data it came from and their 3d eye models, is a few kB.
MAX_MESSAGE_BYTES = 1 << 20
#: The largest message ZMQ reads at all [bytes], a memory bound: a bigger one cuts the
#: connection (and the samples in flight with it). Between the two the client drops the message
#: itself and keeps the stream (at 1 MiB ZMQ cut it, losing the good samples sent beside it).
MAX_WIRE_MESSAGE_BYTES = 16 << 20
#: The largest plausible Pupil time [s]: 317 years (Unix time is 1.7e9 s in 2024).
MAX_PUPIL_TIME_S = 1e10
#: How far a timestamp may step from the last accepted one [s]: back (out of order), or ahead
#: beyond the wall-clock time since that one arrived (a recording streamed faster than real time
#: still steps a few ms a sample).
MAX_CLOCK_STEP_S = 10.0
#: Samples in a row agreeing on a new clock that make it the running one...
CLOCK_RESYNC_SAMPLES = 10
#: ...once the running clock has been silent this long [s] (wall time since its last sample).
#: A restarted Capture is silent for seconds, and a time sync moves every sample at once; a
#: burst of bad timestamps inside a good stream is neither (30 of them, in range and agreeing,
#: once made the client follow them after 10 and drop the good samples after). Our choice.
CLOCK_SILENCE_S = 0.5
#: A connection ZMQ cuts and does not retry within this time [s] was cut for a protocol error,
#: here an oversize message (a tracker that went away is retried at once).
CUT_GRACE_S = 0.1


class GazeSample(NamedTuple):
    """One gaze datum: ``timestamp`` (s, Pupil clock), ``norm_x``, ``norm_y`` (normalised,
    bottom-left origin; may lie outside [0, 1] when gaze leaves the image), ``confidence``
    ([0, 1]) and the message's ``topic``."""

    timestamp: float
    norm_x: float
    norm_y: float
    confidence: float
    topic: str = DEFAULT_GAZE_TOPIC


class BadGazeMessage(ValueError):
    """A message that is not a gaze datum (raised by :func:`decode_gaze`, never by the client)."""


class GazeClock:
    """The running Pupil clock a live stream's timestamps must follow (the module's rules).

    :meth:`check` accepts a plausible timestamp (it becomes the clock) and says why it refuses
    another. Pure: the wall-clock time ``now`` is an argument.
    """

    def __init__(self, max_step_s: float = MAX_CLOCK_STEP_S,
                 resync_samples: int = CLOCK_RESYNC_SAMPLES,
                 silence_s: float = CLOCK_SILENCE_S):
        self.max_step_s, self.resync_samples = float(max_step_s), int(resync_samples)
        self.silence_s = float(silence_s)
        #: The last accepted timestamp (None before the first) and when it arrived.
        self.last: float | None = None
        self._last_wall = 0.0
        self._candidate: tuple[float, float, int] | None = None   # (t, wall, samples so far)
        #: Times another clock took over.
        self.resets = 0

    def _follows(self, t: float, last: float, last_wall: float, now: float) -> bool:
        step = t - last
        return -self.max_step_s <= step <= self.max_step_s + max(0.0, now - last_wall)

    def check(self, t: float, now: float) -> str | None:
        """None if ``t`` is plausible (it is the running clock from now on), else why not."""
        if not (math.isfinite(t) and 0.0 <= t <= MAX_PUPIL_TIME_S):
            return f"timestamp {t!r} is not a Pupil time (0 to {MAX_PUPIL_TIME_S:g} s)"
        if self.last is None or self._follows(t, self.last, self._last_wall, now):
            self.last, self._last_wall, self._candidate = t, now, None
            return None
        c = self._candidate
        count = c[2] + 1 if c is not None and self._follows(t, c[0], c[1], now) else 1
        if count >= self.resync_samples and now - self._last_wall >= self.silence_s:
            self.resets += 1
            self.last, self._last_wall, self._candidate = t, now, None
            return None
        self._candidate = (t, now, count)
        return (f"timestamp {t:.6f} jumps {t - self.last:+.3f} s from the running clock "
                f"({self.last:.6f}; at most {self.max_step_s:g} s, plus the wall-clock time "
                "since, is plausible)")


def encode_gaze(sample: GazeSample) -> list[bytes]:
    """The two frames Pupil Capture publishes for ``sample``: topic, msgpack payload."""
    payload = {
        "topic": sample.topic,
        "norm_pos": [float(sample.norm_x), float(sample.norm_y)],
        "confidence": float(sample.confidence),
        "timestamp": float(sample.timestamp),
        "base_data": [],
    }
    return [sample.topic.encode("utf-8"), msgpack.packb(payload, use_bin_type=True)]


def _finite_float(payload: dict, key: str) -> float:
    if key not in payload:
        raise BadGazeMessage(f"no '{key}'")
    value = payload[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise BadGazeMessage(f"'{key}' is {type(value).__name__}, not a number")
    value = float(value)
    if not math.isfinite(value):
        raise BadGazeMessage(f"'{key}' is {value}")
    return value


def _payload_map(frames: Sequence[bytes]) -> dict:
    """The msgpack map of a two-frame (topic, payload) message, or :class:`BadGazeMessage`."""
    if len(frames) != 2:
        raise BadGazeMessage(f"{len(frames)} frames, expected 2 (topic, payload)")
    try:
        payload = msgpack.unpackb(bytes(frames[1]), raw=False, strict_map_key=False)
    except Exception as error:  # noqa: BLE001 - msgpack raises many types; never let one out
        raise BadGazeMessage(f"payload is not msgpack: {type(error).__name__}: {error}") from None
    if not isinstance(payload, dict):
        raise BadGazeMessage(f"payload is a {type(payload).__name__}, not a map")
    return payload


def decode_gaze(frames: Sequence[bytes]) -> GazeSample:
    """The sample in a received message, or :class:`BadGazeMessage`.

    ``frames`` must be exactly [topic, msgpack dict]; the dict needs a finite ``timestamp``,
    ``confidence`` in [0, 1] and ``norm_pos`` of two finite numbers, or NaN with confidence 0
    (a blink; ``base_data`` and ``gaze_point_3d`` are not needed, 2d gaze has no
    ``gaze_point_3d``). The topic is the first frame's. Whether the timestamp is plausible
    depends on the stream (:class:`GazeClock`).
    """
    payload = _payload_map(frames)
    try:
        topic = bytes(frames[0]).decode("utf-8")
    except UnicodeDecodeError as error:
        raise BadGazeMessage(f"topic is not UTF-8: {error}") from None
    timestamp = _finite_float(payload, "timestamp")
    confidence = _finite_float(payload, "confidence")
    if not 0.0 <= confidence <= 1.0:
        raise BadGazeMessage(f"confidence {confidence} is outside [0, 1]")
    norm_pos = payload.get("norm_pos")
    if not isinstance(norm_pos, (list, tuple)) or len(norm_pos) != 2:
        raise BadGazeMessage(f"norm_pos is {norm_pos!r}, not [x, y]")
    if confidence == 0.0 and all(isinstance(v, float) and math.isnan(v) for v in norm_pos):
        return GazeSample(timestamp, math.nan, math.nan, confidence, topic)    # a blink
    norm_x, norm_y = (_finite_float({"norm_pos": v}, "norm_pos") for v in norm_pos)
    return GazeSample(timestamp, norm_x, norm_y, confidence, topic)


def surface_topic(surface: str) -> str:
    """The topic Capture's Surface Tracker publishes a surface's gaze on."""
    return f"surfaces.{surface}"


def encode_surface_gaze(surface: str, samples: Sequence[GazeSample]) -> list[bytes]:
    """The two frames Capture's Surface Tracker publishes for ``samples`` mapped onto
    ``surface``: topic ``surfaces.NAME``, a msgpack map with the surface's ``name`` and its
    ``gaze_on_surfaces`` (each norm_pos in the surface's normalised coordinates, origin
    bottom-left; ``on_surf`` whether it lies on it), as Capture sends them."""
    topic = surface_topic(surface)
    payload = {
        "topic": topic, "name": surface, "timestamp": float(samples[-1].timestamp) if samples
        else 0.0,
        "gaze_on_surfaces": [{
            "topic": f"{s.topic}_on_surface", "norm_pos": [float(s.norm_x), float(s.norm_y)],
            "confidence": float(s.confidence), "timestamp": float(s.timestamp),
            "on_surf": bool(0.0 <= s.norm_x <= 1.0 and 0.0 <= s.norm_y <= 1.0)}
            for s in samples],
    }
    return [topic.encode("utf-8"), msgpack.packb(payload, use_bin_type=True)]


def decode_surface_gaze(frames: Sequence[bytes], surface: str) -> list[GazeSample]:
    """The gaze samples on ``surface`` in a Surface Tracker message (its ``gaze_on_surfaces``,
    in the surface's normalised coordinates), or :class:`BadGazeMessage`; a message about
    another surface whose name starts alike (``table2`` for ``table``) gives none. Each gaze
    entry follows :func:`decode_gaze`'s rules."""
    payload = _payload_map(frames)
    if payload.get("name") != surface:
        return []
    entries = payload.get("gaze_on_surfaces")
    if not isinstance(entries, list):
        raise BadGazeMessage(f"gaze_on_surfaces is {entries!r}, not a list")
    samples = []
    for entry in entries:
        if not isinstance(entry, dict):
            raise BadGazeMessage(f"a gaze_on_surfaces entry is {entry!r}, not a map")
        topic = str(entry.get("topic", surface_topic(surface)))
        samples.append(decode_gaze([topic.encode("utf-8"),
                                    msgpack.packb(entry, use_bin_type=True)]))
    return samples


def load_gaze_csv(path: str | Path, topic: str = DEFAULT_GAZE_TOPIC) -> list[GazeSample]:
    """The rows of a gaze file as samples, in file order.

    Reads Pupil Player's ``gaze_positions.csv`` (``gaze_timestamp``, or ``timestamp`` in older
    exports, ``confidence``, ``norm_pos_x``, ``norm_pos_y``; other columns are ignored) or any
    CSV with those headers, by :mod:`drake_sa.trackers.pupil`'s rules (confidence in [0, 1],
    timestamps finite and not decreasing, no ±inf; a blink, NaN position with confidence 0, is
    kept as a sample without a position); a broken one raises its
    :class:`~drake_sa.errors.DataFileError` naming the file, line and column. Every sample gets
    ``topic``.
    """
    table = read_number_table(path, GAZE_COLUMNS)
    t, confidence, xy = gaze_columns(table, GAZE_TIMESTAMP, ("norm_pos_x", "norm_pos_y"))
    return [GazeSample(*row, topic) for row in zip(t.tolist(), xy[:, 0].tolist(),
                                                   xy[:, 1].tolist(), confidence.tolist())]


def _close(socket: zmq.Socket | None) -> None:
    if socket is not None:
        socket.close(linger=0)


class PupilGazeClient:
    """Receives gaze from Pupil Capture; never blocks longer than asked, never raises on data.

    Connecting: a REQ socket to ``tcp://host:port`` sends ``SUB_PORT``; the reply (the port as
    a string) gives the SUB socket's address, ``tcp://host:<reply>``, and the SUB subscribes
    to ``topic``. The handshake is asynchronous: :meth:`poll` sends the request and returns,
    and later polls pick up the reply. A reply that has not come within ``timeout_s`` means
    Capture is not there: the REQ socket is closed (LINGER 0) and a new one asks again (ZMQ's
    "lazy pirate" pattern; a REQ socket cannot send twice without a reply).

    Receiving: :meth:`poll` returns the valid samples waiting, oldest first. Messages refused
    (the module's rules: not gaze, :attr:`garbage_count`; an implausible timestamp,
    :attr:`bad_time_count`; over MAX_MESSAGE_BYTES, :attr:`oversize_count`) are dropped and
    counted, all of them in :attr:`dropped_count`; the first of each kind is logged as a
    warning, the rest only counted. When another clock takes over (:class:`GazeClock`), a
    warning says so and the samples of the old clock still in that poll's batch are dropped
    (counted), so one batch never mixes two clocks.

    Outages: no message at all for ``stall_s`` (Capture quit, crashed, its eye processes
    stopped, or the network went) closes the SUB socket and starts the handshake again, so a
    restarted Capture, whose backbone may publish on another port, is found again. One warning
    is logged when an outage begins and one info when the first valid sample after it arrives.
    Messages in flight when the SUB socket is closed, and those published before the new one
    has subscribed, are lost (ZMQ's PUB/SUB "slow joiner").

    Time: samples carry Pupil's clock. :func:`pupil_to_sim_time` maps it to a simulation's
    clock with an offset fixed at the first sample received (what :class:`LiveGaze
    <drake_sa.trackers.systems.live_gaze.LiveGaze>` does).

    Use :meth:`close` (or ``with``) to release the sockets.
    """

    def __init__(self, host: str = LOOPBACK, port: int = PUPIL_REMOTE_PORT,
                 topic: str = "gaze.", timeout_s: float = 0.5, stall_s: float = 1.0,
                 rcvhwm: int = 10000, context: zmq.Context | None = None,
                 surface: str | None = None):
        if not timeout_s > 0 or not stall_s > 0:
            raise ValueError(f"PupilGazeClient: timeout_s and stall_s must be positive, got "
                             f"{timeout_s} and {stall_s}")
        #: With a surface, the gaze Capture's Surface Tracker maps onto it (``topic`` is then
        #: ``surfaces.NAME``, and each message may carry several samples).
        self.surface = surface or None
        if self.surface is not None:
            topic = surface_topic(self.surface)
        self.host, self.port, self.topic = str(host), int(port), str(topic)
        self.timeout_s, self.stall_s, self._rcvhwm = float(timeout_s), float(stall_s), int(rcvhwm)
        self._own_context = context is None
        self._context = zmq.Context() if context is None else context
        self._req: zmq.Socket | None = None
        self._req_deadline = 0.0
        self._sub: zmq.Socket | None = None
        self._sub_port: int | None = None
        self._sub_since = 0.0
        self._last_message: float | None = None
        self._last_sample: float | None = None
        self._outage_since: float | None = None
        self._monitor: zmq.Socket | None = None
        self._cut_since: float | None = None
        self._warned: set[str] = set()
        self._closed = False
        self.clock = GazeClock()
        #: Valid samples received; messages dropped (any reason) and by reason: not gaze, an
        #: implausible timestamp, over MAX_MESSAGE_BYTES; SUB connections made (the first one
        #: included); handshakes that timed out (stall_count below: stalls).
        self.received_count = 0
        self.dropped_count = 0
        self.garbage_count = 0
        self.bad_time_count = 0
        self.oversize_count = 0
        self.connection_count = 0
        self.handshake_timeouts = 0
        #: Times the stream stalled (no message for stall_s: a new handshake followed).
        self.stall_count = 0

    # -- state ------------------------------------------------------------------------------

    @property
    def address(self) -> str:
        return f"tcp://{self.host}:{self.port}"

    @property
    def connected(self) -> bool:
        """Subscribed (the handshake succeeded and no stall has been detected since)."""
        return self._sub is not None

    @property
    def sub_port(self) -> int | None:
        """The publisher port Capture gave in the last handshake."""
        return self._sub_port

    @property
    def clock_resets(self) -> int:
        """Times another Pupil clock took over (a restarted Capture, or its clock set)."""
        return self.clock.resets

    @property
    def in_outage(self) -> bool:
        """A handshake has failed or the stream stalled, and no valid sample has come since."""
        return self._outage_since is not None

    def seconds_since_last_sample(self) -> float:
        """Wall-clock seconds since the last valid sample arrived (inf before the first)."""
        if self._last_sample is None:
            return math.inf
        return time.monotonic() - self._last_sample

    # -- the state machine ------------------------------------------------------------------

    def _begin_outage(self, now: float, why: str) -> None:
        if self._outage_since is None:
            self._outage_since = now
            _log.warning("pupil: %s; reconnecting to %s (retrying every %.2f s, logged once "
                         "per outage)", why, self.address, self.timeout_s)

    def _start_handshake(self, now: float) -> None:
        req = self._context.socket(zmq.REQ)
        req.setsockopt(zmq.LINGER, 0)
        req.setsockopt(zmq.RCVTIMEO, int(self.timeout_s * 1000))
        req.setsockopt(zmq.SNDTIMEO, int(self.timeout_s * 1000))
        req.connect(self.address)
        try:
            req.send(b"SUB_PORT", zmq.NOBLOCK)
        except zmq.ZMQError:  # cannot queue: try again next time
            req.close(linger=0)
            return
        self._req, self._req_deadline = req, now + self.timeout_s

    def _finish_handshake(self, now: float) -> None:
        """Reads the reply if there is one, or gives up on the REQ once its deadline passed."""
        assert self._req is not None
        reply = None
        if self._req.poll(0, zmq.POLLIN):
            try:
                reply = self._req.recv(zmq.NOBLOCK)
            except zmq.ZMQError:
                reply = None
        if reply is None:
            if now >= self._req_deadline:
                _close(self._req)
                self._req = None
                self.handshake_timeouts += 1
                self._begin_outage(now, f"no reply to SUB_PORT within {self.timeout_s:.2f} s")
            return
        _close(self._req)
        self._req = None
        try:
            sub_port = int(reply.decode("ascii").strip())
            if not 0 < sub_port < 65536:
                raise ValueError(sub_port)
        except (UnicodeDecodeError, ValueError):
            self._begin_outage(now, f"SUB_PORT reply {reply[:40]!r} is not a port")
            return
        sub = self._context.socket(zmq.SUB)
        sub.setsockopt(zmq.LINGER, 0)
        sub.setsockopt(zmq.RCVHWM, self._rcvhwm)
        sub.setsockopt(zmq.MAXMSGSIZE, MAX_WIRE_MESSAGE_BYTES)
        # Who cut the connection: ZMQ retries one the tracker dropped, not one it cut itself
        self._monitor = sub.get_monitor_socket(zmq.EVENT_DISCONNECTED
                                               | zmq.EVENT_CONNECT_RETRIED | zmq.EVENT_CONNECTED)
        self._cut_since = None
        sub.connect(f"tcp://{self.host}:{sub_port}")
        sub.setsockopt(zmq.SUBSCRIBE, self.topic.encode("utf-8"))
        self._sub, self._sub_port, self._sub_since = sub, sub_port, now
        self.connection_count += 1
        _log.debug("pupil: subscribed to '%s' on tcp://%s:%d", self.topic, self.host, sub_port)

    def _drop(self, kind: str, message: str, count: int = 1) -> None:
        """Counts ``count`` dropped messages of a kind; logs the first of each kind."""
        self.dropped_count += count
        setattr(self, f"{kind}_count", getattr(self, f"{kind}_count") + count)
        if kind not in self._warned:
            self._warned.add(kind)
            _log.warning("pupil: dropped %s. Further ones are only counted (%s_count).",
                         message, kind)

    def _close_sub(self) -> None:
        if self._sub is not None and self._monitor is not None:
            self._sub.disable_monitor()
        _close(self._monitor)
        _close(self._sub)
        self._sub = self._monitor = None

    def _watch_cuts(self, now: float, stalled: bool) -> bool:
        """Whether ZMQ cut the connection for good (an oversize message): then it is closed,
        counted, and the next step starts a new handshake at once. A cut not retried by the
        time the stream counts as stalled is one too (a short ``stall_s``)."""
        while self._monitor is not None and self._monitor.poll(0):
            event = recv_monitor_message(self._monitor)["event"]
            if event == zmq.EVENT_DISCONNECTED:
                self._cut_since = now
            else:            # ZMQ reconnects by itself: the tracker went (the stall check's case)
                self._cut_since = None
        if self._cut_since is None or (now - self._cut_since < CUT_GRACE_S and not stalled):
            return False
        self._close_sub()
        self._drop("oversize", f"a message over {MAX_WIRE_MESSAGE_BYTES} bytes (ZMQ cut the "
                   "connection; subscribing again)")
        return True

    def _receive(self, max_messages: int, out: list[GazeSample]) -> None:
        assert self._sub is not None
        got_any = False
        for _ in range(max(0, max_messages - len(out))):
            try:
                frames = self._sub.recv_multipart(zmq.NOBLOCK, copy=True)
            except zmq.Again:
                break
            got_any = True
            size = sum(len(frame) for frame in frames)
            if size > MAX_MESSAGE_BYTES:
                self._drop("oversize", f"a message of {size} bytes (over {MAX_MESSAGE_BYTES}; "
                           "a gaze datum is a few kB)")
                continue
            try:
                batch = ([decode_gaze(frames)] if self.surface is None
                         else decode_surface_gaze(frames, self.surface))
            except BadGazeMessage as error:
                first = bytes(frames[0])[:40] if frames else b""
                self._drop("garbage", f"a message that is not gaze ({error}; first frame "
                           f"{first!r})")
                continue
            for sample in batch:
                resets = self.clock.resets
                why = self.clock.check(sample.timestamp, time.monotonic())
                if why is not None:
                    self._drop("bad_time", f"a sample with an implausible timestamp ({why})")
                    continue
                if self.clock.resets != resets:
                    _log.warning("pupil: the tracker's clock jumped to %.6f (a restarted "
                                 "Capture, or its clock set); following it from now on",
                                 sample.timestamp)
                    if out:  # one batch, one clock
                        self._drop("bad_time", "samples of the old clock", count=len(out))
                        out.clear()
                out.append(sample)
        now = time.monotonic()
        if got_any:
            self._last_message = now
        last = max(self._last_message or self._sub_since, self._sub_since)
        stalled = not got_any and now - last > self.stall_s
        if self._watch_cuts(now, stalled):
            return
        if stalled:
            self._close_sub()
            self.stall_count += 1
            self._begin_outage(now, f"no gaze for {self.stall_s:.2f} s (tracker stalled or "
                                    "disconnected)")

    def _step(self, max_messages: int, out: list[GazeSample]) -> None:
        now = time.monotonic()
        if self._sub is None and self._req is None:
            self._start_handshake(now)
        if self._req is not None:
            self._finish_handshake(now)
        if self._sub is not None:
            self._receive(max_messages, out)

    def _wait(self, seconds: float) -> None:
        """Waits up to ``seconds`` for something to read on the socket in use."""
        socket = self._sub if self._sub is not None else self._req
        ms = max(0, int(seconds * 1000))
        if socket is None:
            time.sleep(ms / 1000)
        else:
            socket.poll(ms, zmq.POLLIN)

    def poll(self, max_messages: int = 1000, wait_s: float = 0.0) -> list[GazeSample]:
        """The valid samples received since the last call, oldest first (at most
        ``max_messages`` messages are read, valid or not; the rest wait for the next call).

        Non-blocking by default; with ``wait_s`` > 0 it waits up to that long for the first
        sample (still returning at once when there is one). Also runs the connection: starts,
        completes or retries the handshake, and detects stalls.
        """
        if self._closed:
            raise RuntimeError("PupilGazeClient: poll() after close()")
        out: list[GazeSample] = []
        deadline = time.monotonic() + max(0.0, float(wait_s))
        while True:
            self._step(int(max_messages), out)
            remaining = deadline - time.monotonic()
            if out or remaining <= 0:
                break
            # Wake up for the handshake's deadline and the stall check, not only for data.
            self._wait(min(remaining, self.timeout_s, self.stall_s, 0.05))
        if out:
            now = time.monotonic()
            gap_start = self._last_sample if self._last_sample is not None else self._outage_since
            self._last_sample = now
            self.received_count += len(out)
            if self._outage_since is not None:
                _log.info("pupil: gaze is back from %s after %.2f s without it", self.address,
                          now - gap_start)
                self._outage_since = None
        return out

    def close(self) -> None:
        """Closes the sockets (and the ZMQ context, if this client made it)."""
        if self._closed:
            return
        self._closed = True
        _close(self._req)
        self._close_sub()
        self._req = None
        if self._own_context:
            self._context.term()

    def __enter__(self) -> PupilGazeClient:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def pupil_to_sim_time(pupil_t: float, pupil_t0: float, sim_t0: float) -> float:
    """sim_t = pupil_t − pupil_t0 + sim_t0: Pupil's clock mapped to a simulation's by the
    offset fixed when the first sample (Pupil time ``pupil_t0``) arrived at sim time
    ``sim_t0``. The offset stays fixed: a restarted Capture whose clock was reset shows up as
    a jump in the mapped times."""
    return pupil_t - pupil_t0 + sim_t0
