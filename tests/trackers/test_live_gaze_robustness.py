"""A live Pupil stream with bad messages: implausible timestamps and oversize messages are dropped,
counted and logged, and never anchor or jump LiveGaze's clock (nor, in a burst, take it over);
a blink passes as no gaze.

Every socket is on 127.0.0.1; every wait is bounded.
"""

from __future__ import annotations

import logging
import math
import time

import msgpack
import numpy as np
import pytest

from drake_sa.trackers.pupil_network import (
    CLOCK_RESYNC_SAMPLES,
    CLOCK_SILENCE_S,
    MAX_CLOCK_STEP_S,
    MAX_MESSAGE_BYTES,
    MAX_WIRE_MESSAGE_BYTES,
    GazeClock,
    GazeSample,
    PupilGazeClient,
    decode_gaze,
    encode_gaze,
)
from drake_sa.trackers.pupil_standin import StandInPupilCapture
from drake_sa.trackers.systems.live_gaze import LiveGaze
from tests.trackers.test_live_gaze import Sim, drain, receive, subscribe, wait_for

W, H = 640, 480
BAD_TIMES = [1e18, 2.0**64 - 1, 1e308, -5.0]


@pytest.fixture
def capture():
    stand_in = StandInPupilCapture(max_lifetime_s=30.0).start()
    yield stand_in
    stand_in.stop()


@pytest.fixture
def client(capture):
    c = PupilGazeClient(port=capture.port, timeout_s=0.2, stall_s=1.0)
    yield c
    c.close()


def samples(t0: float, n: int, rate_hz: float = 120.0) -> list[GazeSample]:
    return [GazeSample(t0 + i / rate_hz, 0.5, 0.25, 0.9) for i in range(n)]


# -- the clock on its own ----------------------------------------------------------------------

def test_the_clock_refuses_implausible_timestamps_with_a_reason():
    clock = GazeClock()
    for t in BAD_TIMES + [math.inf, math.nan]:                 # none may anchor the clock
        assert "is not a Pupil time (0 to 1e+10 s)" in clock.check(t, now=0.0)
    assert clock.last is None
    assert clock.check(5000.0, now=0.0) is None and clock.last == 5000.0
    assert clock.check(5000.0 + 1 / 120, now=0.01) is None
    assert clock.check(4995.0, now=0.02) is None                        # 5 s back: out of order
    assert clock.check(5000.02, now=0.03) is None
    why = clock.check(1.2e5, now=0.04)                                 # a jump, not a reset
    assert why == ("timestamp 120000.000000 jumps +114999.980 s from the running clock "
                   "(5000.020000; at most 10 s, plus the wall-clock time since, is plausible)")
    assert clock.check(5000.03, now=0.05) is None and clock.resets == 0
    # a tracker silent for a minute comes back 60 s on: the wall clock went on too
    assert clock.check(5060.0, now=60.05) is None
    assert clock.check(5060.0 + MAX_CLOCK_STEP_S + 1, now=60.06) is not None


def test_another_clock_takes_over_after_agreeing_samples():
    clock = GazeClock()
    assert clock.check(7000.0, now=0.0) is None
    new = [3.0 + k / 120 for k in range(CLOCK_RESYNC_SAMPLES)]          # Capture restarted
    verdicts = [clock.check(t, now=1.0 + k / 120) for k, t in enumerate(new)]
    assert all(v is not None for v in verdicts[:-1]) and verdicts[-1] is None
    assert clock.resets == 1 and clock.last == new[-1]
    # one stray value among them would have started the count again
    clock = GazeClock()
    clock.check(7000.0, now=0.0)
    for k, t in enumerate(new[:5] + [7000.1] + new[5:]):
        clock.check(t, now=1.0 + k / 120)
    assert clock.resets == 0 and clock.last == 7000.1


def test_a_burst_of_agreeing_bad_timestamps_inside_a_good_stream_takes_nothing_over():
    # 30 in range and agreeing with one another, while the running clock is not silent: they
    # once became the clock after 10, and the good samples after them were dropped.
    clock = GazeClock()
    good = [5000.0 + k / 120 for k in range(40)]
    burst = [9000.0 + k / 120 for k in range(30)]
    stream = good[:20] + burst + good[20:]
    verdicts = [clock.check(t, now=k / 120) for k, t in enumerate(stream)]
    assert [v is None for v in verdicts] == [True] * 20 + [False] * 30 + [True] * 20
    assert clock.resets == 0 and clock.last == good[-1]
    # The same samples after CLOCK_SILENCE_S of silence are a restarted Capture's: taken over.
    clock = GazeClock()
    clock.check(good[0], now=0.0)
    verdicts = [clock.check(t, now=CLOCK_SILENCE_S + k / 120) for k, t in enumerate(burst)]
    assert verdicts.index(None) == CLOCK_RESYNC_SAMPLES - 1 and clock.resets == 1


def test_a_blink_decodes_as_no_gaze_only_with_confidence_zero():
    blink = encode_gaze(GazeSample(12.0, math.nan, math.nan, 0.0))
    sample = decode_gaze(blink)
    assert sample.timestamp == 12.0 and math.isnan(sample.norm_x) and sample.confidence == 0.0
    payload = msgpack.packb({"norm_pos": [math.nan, math.nan], "confidence": 0.5,
                             "timestamp": 12.0}, use_bin_type=True)
    with pytest.raises(ValueError, match="'norm_pos' is nan"):
        decode_gaze([b"gaze.3d.0.", payload])


# -- the client --------------------------------------------------------------------------------

def test_implausible_timestamps_are_dropped_counted_and_logged_once(capture, client, caplog):
    good = samples(5000.0, 4)
    stream = [GazeSample(1e18, 0.5, 0.5, 0.9)] + good[:2] + [
        GazeSample(t, 0.5, 0.5, 0.9) for t in BAD_TIMES[1:]] + [
        GazeSample(1.2e5, 0.5, 0.5, 0.9)] + good[2:]
    subscribe(client, capture)
    with caplog.at_level(logging.WARNING, logger="drake_sa.trackers.pupil_network"):
        capture.publish(stream)
        got = receive(client, len(good)) + drain(client)
    assert got == good
    assert client.bad_time_count == 5 and client.dropped_count == 5
    assert client.garbage_count == 0 and client.received_count == 4
    logged = [r.getMessage() for r in caplog.records if "implausible timestamp" in r.getMessage()]
    assert len(logged) == 1 and "timestamp 1e+18 is not a Pupil time" in logged[0]


def test_a_burst_of_bad_timestamps_inside_a_good_stream_loses_no_good_sample(capture, client):
    good, burst = samples(5000.0, 40), samples(9000.0, 30)
    subscribe(client, capture)
    capture.publish(good[:20] + burst + good[20:])
    got = receive(client, len(good)) + drain(client)
    assert got == good
    assert client.bad_time_count == 30 and client.clock_resets == 0


def test_a_restarted_capture_s_clock_is_followed_in_one_clock_batches(capture, client, caplog):
    subscribe(client, capture)
    capture.publish(samples(7000.0, 3))
    assert receive(client, 3) == samples(7000.0, 3)
    time.sleep(CLOCK_SILENCE_S)                                # a restart takes seconds
    with caplog.at_level(logging.WARNING, logger="drake_sa.trackers.pupil_network"):
        capture.publish(samples(2.0, CLOCK_RESYNC_SAMPLES + 5))
        got = receive(client, 6) + drain(client)
    new = samples(2.0, CLOCK_RESYNC_SAMPLES + 5)
    assert got == new[CLOCK_RESYNC_SAMPLES - 1:]               # from the one that settled it
    assert client.clock_resets == 1 and client.bad_time_count == CLOCK_RESYNC_SAMPLES - 1
    assert "the tracker's clock jumped to 2.075000" in caplog.text


def test_an_oversize_message_is_dropped_and_counted_and_the_samples_beside_it_kept(capture,
                                                                                client, caplog):
    """A 120 Hz stream with a 4 MiB message in it: dropped as it is read, no sample lost (ZMQ
    used to cut the connection at 1 MiB, losing the samples sent beside it)."""
    before, after = samples(100.0, 60), samples(100.5, 60)
    subscribe(client, capture)
    got: list[GazeSample] = []

    def pump() -> None:
        got.extend(client.poll(wait_s=0.005))

    with caplog.at_level(logging.WARNING, logger="drake_sa.trackers.pupil_network"):
        capture.publish(before)
        assert wait_for(lambda: len(got) >= 60, 3.0, step=pump)
        capture.publish_raw([b"gaze.3d.0.", b"\x00" * (4 * MAX_MESSAGE_BYTES)])
        capture.publish(after)
        assert wait_for(lambda: len(got) >= 120, 5.0, step=pump)
        got += drain(client)
    assert got == before + after
    assert client.oversize_count == 1 and client.dropped_count == 1
    assert client.connection_count == 1 and not client.in_outage
    messages = [r.getMessage() for r in caplog.records]
    assert sum(f"a message of {4 * MAX_MESSAGE_BYTES + 10} bytes (over {MAX_MESSAGE_BYTES}" in m
               for m in messages) == 1


def test_a_message_over_the_wire_bound_costs_one_reconnection(capture, client, caplog):
    """Beyond MAX_WIRE_MESSAGE_BYTES ZMQ refuses a message at its header (no memory filled):
    the connection is cut, the client subscribes again at once, and only the samples of that
    moment are lost (one short block)."""
    before, after = samples(100.0, 60), samples(100.5, 240)
    subscribe(client, capture)
    got: list[GazeSample] = []

    def pump() -> None:
        got.extend(client.poll(wait_s=0.005))

    with caplog.at_level(logging.WARNING, logger="drake_sa.trackers.pupil_network"):
        capture.publish(before)
        assert wait_for(lambda: len(got) >= 60, 3.0, step=pump)
        capture.publish_raw([b"gaze.3d.0.", b"\x00" * (2 * MAX_WIRE_MESSAGE_BYTES)])
        duration = capture.stream(after, speed=1.0)
        wait_for(lambda: capture.pending() == 0, duration + 2.0, step=pump)
        got += drain(client)
    assert got[:60] == before
    arrived = [after.index(s) for s in got[60:]]
    lost = sorted(set(range(len(after))) - set(arrived))
    assert arrived == sorted(arrived) and lost == list(range(len(lost)))   # one block, at first
    assert len(lost) < 120                                     # under a second of 120 Hz gaze
    assert client.oversize_count == 1 and client.dropped_count == 1
    assert client.connection_count == 2 and not client.in_outage
    messages = [r.getMessage() for r in caplog.records]
    assert sum(f"over {MAX_WIRE_MESSAGE_BYTES} bytes" in m for m in messages) == 1
    assert not any("no gaze for" in m for m in messages)       # not taken for an outage


# -- LiveGaze ----------------------------------------------------------------------------------

def test_live_gaze_is_never_anchored_or_jumped_by_a_bad_timestamp(capture, client):
    dut = LiveGaze(client, W, H, period=0.02, max_age_s=1.0)
    sim = Sim(dut)
    assert sim.until(lambda: capture.wait_for_subscriber(0.0))
    capture.publish([GazeSample(1e18, 0.5, 0.5, 0.9), GazeSample(7000.0, 0.5, 0.5, 0.6)])
    assert sim.until(lambda: sim.port("received_count")[0] == 1)
    x, y, confidence, sim_t0 = sim.port("gaze_point")
    assert (x, y, confidence) == (320.0, 240.0, 0.6)
    assert 0 < sim_t0 <= sim.context.get_time()                # 1e18 anchored nothing
    capture.publish([GazeSample(t, 0.5, 0.5, 0.9) for t in BAD_TIMES[1:]]
                    + [GazeSample(7000.25, 0.25, 0.75, 0.95)])
    assert sim.until(lambda: sim.port("received_count")[0] == 2)
    np.testing.assert_allclose(sim.port("gaze_point"), [160.0, 120.0, 0.95, sim_t0 + 0.25],
                               rtol=0, atol=1e-9)
    assert sim.port("dropped_count")[0] == 4
    # Capture restarts with its clock at 3 s: LiveGaze anchors again instead of going to -6997 s
    sim.until(lambda: False, timeout_s=CLOCK_SILENCE_S)         # a restart takes seconds
    capture.publish(samples(3.0, CLOCK_RESYNC_SAMPLES + 2))
    assert sim.until(lambda: client.clock_resets == 1 and sim.port("received_count")[0] >= 4)
    t = sim.port("gaze_point")[3]
    assert sim_t0 < t <= sim.context.get_time()
