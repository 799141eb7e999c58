"""A loopback stand-in for Pupil Capture's network API (Pupil Remote + the gaze publisher).

It speaks the protocol :mod:`drake_sa.trackers.pupil_network`'s client listens to, on 127.0.0.1
only, for tests and demos without a tracker. No Drake in here.
"""

from __future__ import annotations

import collections
import math
import threading
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import zmq

from drake_sa.trackers.pupil_network import LOOPBACK, GazeSample, encode_gaze


@dataclass
class _Entry:
    due: float                      # time.monotonic() when it is to be published
    frames: list[bytes]
    sample: GazeSample | None       # None for raw frames


class StandInPupilCapture:
    """A loopback stand-in for Pupil Capture's network API, for tests and demos.

    On 127.0.0.1 only: a REP socket on ``port`` (Pupil Remote) answers ``SUB_PORT`` (and
    ``PUB_PORT``, ``t``, ``v``) and an XPUB socket on ``pub_port`` publishes [topic, msgpack]
    messages, as Capture's backbone does. A port of 0 picks a free one at the first
    :meth:`start`; :meth:`stop` then :meth:`start` again binds the same ports, as a restarted
    Capture with a fixed Pupil Remote port would.

    XPUB rather than PUB: subscribers see no difference, but the stand-in sees their
    subscriptions, so it knows when a message will reach a subscriber (:meth:`wait_for_subscriber`)
    and records every message it publishes with a subscriber listening in :attr:`sent` and
    every one that fell due with nobody listening (stopped, or before the subscription) in
    :attr:`unsent`; entries that fell due while it was stopped are settled as unsent when it
    starts again. Queued entries survive :meth:`stop`, so a :meth:`stream` goes on after a
    restart as a recording played through an outage would.

    A background thread does the socket work; it ends on :meth:`stop` or after
    ``max_lifetime_s`` by itself. Use ``with`` or call :meth:`stop`.
    """

    def __init__(self, port: int = 0, pub_port: int = 0, max_lifetime_s: float = 60.0):
        self._port, self._pub_port = int(port), int(pub_port)
        self._max_lifetime_s = float(max_lifetime_s)
        self._lock = threading.Lock()
        self._queue: collections.deque[_Entry] = collections.deque()
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._ready = threading.Event()
        self._subscribed = threading.Event()
        self._error: BaseException | None = None
        self._flush = True
        self._subscriptions: collections.Counter[bytes] = collections.Counter()
        #: Samples published while a subscriber to their topic was known, in order.
        self.sent: list[GazeSample] = []
        #: Samples that fell due with no subscriber (or while stopped), in order.
        self.unsent: list[GazeSample] = []
        #: Raw messages published (see :meth:`publish_raw`).
        self.raw_sent = 0
        self.requests: list[str] = []

    @property
    def port(self) -> int:
        """Pupil Remote's port (0 until the first start when it was asked to pick one)."""
        return self._port

    @property
    def pub_port(self) -> int:
        return self._pub_port

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    # -- lifecycle --------------------------------------------------------------------------

    def start(self, timeout_s: float = 2.0) -> StandInPupilCapture:
        if self.running:
            raise RuntimeError("StandInPupilCapture: already running")
        with self._lock:  # what fell due while stopped was never sent
            now = time.monotonic()
            while self._queue and self._queue[0].due <= now:
                entry = self._queue.popleft()
                if entry.sample is not None:
                    self.unsent.append(entry.sample)
        self._stop.clear()
        self._ready.clear()
        self._subscribed.clear()
        self._error = None
        self._thread = threading.Thread(target=self._run, name="StandInPupilCapture",
                                        daemon=True)
        self._thread.start()
        if not self._ready.wait(timeout_s):
            self.stop()
            raise RuntimeError("StandInPupilCapture: the sockets did not bind in time")
        if self._error is not None:
            self._thread.join(timeout_s)
            raise RuntimeError(f"StandInPupilCapture: cannot bind: {self._error}")
        return self

    def stop(self, timeout_s: float = 2.0, flush: bool = True) -> None:
        """Closes the sockets (the ports are free when this returns); queued entries stay.

        With ``flush``, the messages already published get up to 0.5 s to leave (so every
        one in :attr:`sent` reaches a connected subscriber); without, they are discarded as
        in a crash.
        """
        self._flush = bool(flush)
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout_s)
            if self._thread.is_alive():
                raise RuntimeError("StandInPupilCapture: the thread did not stop")
        self._thread = None

    def __enter__(self) -> StandInPupilCapture:
        return self.start() if not self.running else self

    def __exit__(self, *exc) -> None:
        self.stop()

    # -- what to publish --------------------------------------------------------------------

    def publish(self, samples: Iterable[GazeSample]) -> None:
        """Publishes ``samples`` now, in order, as fast as the thread can."""
        now = time.monotonic()
        self._enqueue([_Entry(now, encode_gaze(s), s) for s in samples])

    def stream(self, samples: Sequence[GazeSample], speed: float = 1.0,
               rate_hz: float | None = None, start_delay_s: float = 0.0) -> float:
        """Schedules ``samples`` from now + ``start_delay_s``: at the spacing of their
        timestamps divided by ``speed`` (math.inf: as fast as possible), or every
        1 / ``rate_hz`` s when that is given. Returns the wall-clock time the stream lasts."""
        samples = list(samples)
        if not samples:
            return 0.0
        t0 = time.monotonic() + float(start_delay_s)
        if rate_hz is not None:
            if not rate_hz > 0:
                raise ValueError(f"stream: rate_hz must be positive, got {rate_hz}")
            offsets = [i / rate_hz for i in range(len(samples))]
        elif math.isinf(speed):
            offsets = [0.0] * len(samples)
        elif speed > 0:
            offsets = [(s.timestamp - samples[0].timestamp) / speed for s in samples]
        else:
            raise ValueError(f"stream: speed must be positive, got {speed}")
        self._enqueue([_Entry(t0 + dt, encode_gaze(s), s) for s, dt in zip(samples, offsets)])
        return offsets[-1] + float(start_delay_s)

    def publish_raw(self, frames: Sequence[bytes]) -> None:
        """Publishes arbitrary frames now (for garbage), whether or not anyone listens."""
        self._enqueue([_Entry(time.monotonic(), [bytes(f) for f in frames], None)])

    def _enqueue(self, entries: list[_Entry]) -> None:
        with self._lock:
            self._queue.extend(entries)

    def pending(self) -> int:
        with self._lock:
            return len(self._queue)

    def clear(self) -> None:
        """Forgets the entries not yet due."""
        with self._lock:
            self._queue.clear()

    def wait_until_sent(self, timeout_s: float = 5.0) -> bool:
        """Waits (bounded) until every entry queued so far has fallen due and been settled."""
        deadline = time.monotonic() + timeout_s
        while self.pending() and time.monotonic() < deadline:
            time.sleep(0.002)
        return self.pending() == 0

    def wait_for_subscriber(self, timeout_s: float = 5.0) -> bool:
        """Waits (bounded) until a subscriber has subscribed to these sockets (since the last
        start); messages published after that reach it."""
        return self._subscribed.wait(timeout_s)

    # -- the thread -------------------------------------------------------------------------

    def _bind(self, socket: zmq.Socket, port: int) -> int:
        if port == 0:
            return socket.bind_to_random_port(f"tcp://{LOOPBACK}")
        deadline = time.monotonic() + 1.0
        while True:  # a port just released by stop() can take a moment to come free
            try:
                socket.bind(f"tcp://{LOOPBACK}:{port}")
                return port
            except zmq.ZMQError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.01)

    def _listening(self, topic: bytes) -> bool:
        return any(count > 0 and topic.startswith(prefix)
                   for prefix, count in self._subscriptions.items())

    def _run(self) -> None:
        context = zmq.Context()
        rep = context.socket(zmq.REP)
        pub = context.socket(zmq.XPUB)
        for socket in (rep, pub):
            socket.setsockopt(zmq.LINGER, 0)
        pub.setsockopt(zmq.XPUB_VERBOSE, 1)
        pub.setsockopt(zmq.XPUB_VERBOSER, 1)
        pub.setsockopt(zmq.SNDHWM, 100000)
        self._subscriptions = collections.Counter()
        try:
            self._port = self._bind(rep, self._port)
            self._pub_port = self._bind(pub, self._pub_port)
        except zmq.ZMQError as error:
            self._error = error
            rep.close(0)
            pub.close(0)
            context.term()
            self._ready.set()
            return
        self._ready.set()
        poller = zmq.Poller()
        poller.register(rep, zmq.POLLIN)
        poller.register(pub, zmq.POLLIN)
        end = time.monotonic() + self._max_lifetime_s
        try:
            while not self._stop.is_set() and time.monotonic() < end:
                with self._lock:
                    next_due = self._queue[0].due if self._queue else None
                wait_ms = 10 if next_due is None else max(0, min(
                    10, int((next_due - time.monotonic()) * 1000)))
                events = dict(poller.poll(wait_ms))
                if rep in events:
                    self._answer(rep)
                if pub in events:
                    self._track_subscriptions(pub)
                self._publish_due(pub)
        finally:
            rep.close(0)
            pub.close(500 if self._flush else 0)
            context.term()

    def _answer(self, rep: zmq.Socket) -> None:
        try:
            request = rep.recv(zmq.NOBLOCK).decode("utf-8", "replace")
        except zmq.Again:
            return
        self.requests.append(request)
        if request == "SUB_PORT":
            reply = str(self._pub_port)
        elif request == "PUB_PORT":
            reply = "0"  # nothing listens for notifications here
        elif request == "t":
            reply = repr(time.monotonic())
        elif request == "v":
            reply = "stand-in"
        else:
            reply = "Unknown command."
        rep.send_string(reply)

    def _track_subscriptions(self, pub: zmq.Socket) -> None:
        while True:
            try:
                message = pub.recv(zmq.NOBLOCK)
            except zmq.Again:
                return
            if not message:
                continue
            if message[0] == 1:
                self._subscriptions[message[1:]] += 1
                self._subscribed.set()
            elif message[0] == 0:
                self._subscriptions[message[1:]] -= 1

    def _publish_due(self, pub: zmq.Socket) -> None:
        while True:
            now = time.monotonic()
            with self._lock:
                if not self._queue or self._queue[0].due > now:
                    return
                entry = self._queue.popleft()
            # Logged before sending: a subscriber may read the message before this thread
            # runs again, and the log must not lag what it has received.
            if entry.sample is None:
                self.raw_sent += 1
                pub.send_multipart(entry.frames)
            elif self._listening(entry.frames[0]):
                self.sent.append(entry.sample)
                pub.send_multipart(entry.frames)
            else:
                self.unsent.append(entry.sample)
