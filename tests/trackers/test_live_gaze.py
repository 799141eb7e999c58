"""Live Pupil gaze: the network client, the loopback stand-in for Pupil Capture, and LiveGaze.

Every socket here is on 127.0.0.1; every wait is bounded.
"""

import logging
import math
import time
from pathlib import Path

import msgpack
import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from drake_sa.errors import DataFileError
from drake_sa.gaze.systems.gaze_source import NO_GAZE
from drake_sa.trackers.pupil_network import (
    BadGazeMessage,
    GazeSample,
    PupilGazeClient,
    decode_gaze,
    encode_gaze,
    load_gaze_csv,
    pupil_to_sim_time,
)
from drake_sa.trackers.pupil_standin import StandInPupilCapture
from drake_sa.trackers.systems.live_gaze import LiveGaze
from tests.support import SHARED_DATA

EXPORT_SAMPLE = (SHARED_DATA
                 / "pupil_core_export_sample" / "gaze_positions.csv")
W, H = 640, 480


def synthetic_samples(n: int, rate_hz: float = 120.0, t0: float = 5000.0) -> list[GazeSample]:
    """A smooth gaze path with distinct values in every field."""
    return [GazeSample(t0 + i / rate_hz, 0.5 + 0.3 * math.sin(0.05 * i),
                       0.5 + 0.2 * math.cos(0.07 * i), round(0.5 + 0.5 * ((i * 37) % 100) / 100, 4))
            for i in range(n)]


def write_gaze_file(path: Path, samples: list[GazeSample]) -> Path:
    """A recorded gaze file: rows of timestamp, norm_pos_x, norm_pos_y, confidence."""
    lines = ["timestamp,norm_pos_x,norm_pos_y,confidence"]
    lines += [f"{s.timestamp!r},{s.norm_x!r},{s.norm_y!r},{s.confidence!r}" for s in samples]
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.fixture
def capture():
    stand_in = StandInPupilCapture(max_lifetime_s=30.0).start()
    yield stand_in
    stand_in.stop()


@pytest.fixture
def client(capture):
    c = PupilGazeClient(port=capture.port, timeout_s=0.2, stall_s=0.5)
    yield c
    c.close()


def wait_for(predicate, timeout_s: float, step=lambda: time.sleep(0.005)) -> bool:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            return False
        step()
    return True


def subscribe(client: PupilGazeClient, capture: StandInPupilCapture, timeout_s=3.0) -> None:
    """Polls the client until the stand-in has seen its subscription (after that nothing
    published is lost to ZMQ's slow joiner)."""
    assert wait_for(lambda: capture.wait_for_subscriber(0.0), timeout_s,
                    step=lambda: client.poll(wait_s=0.01)), "the client never subscribed"


def receive(client: PupilGazeClient, n: int, timeout_s=5.0) -> list[GazeSample]:
    got: list[GazeSample] = []
    wait_for(lambda: len(got) >= n, timeout_s, step=lambda: got.extend(client.poll(wait_s=0.02)))
    return got


def drain(client: PupilGazeClient, quiet_s=0.1) -> list[GazeSample]:
    """Everything that arrives until nothing has for ``quiet_s``."""
    got: list[GazeSample] = []
    deadline = time.monotonic() + 5.0
    while time.monotonic() < deadline:
        batch = client.poll(wait_s=quiet_s)
        if not batch:
            break
        got += batch
    return got


# -- the message format ------------------------------------------------------------------------

def test_encode_decode_round_trip() -> None:
    sample = GazeSample(329367.897894, 0.501013401785833, 0.48943624382641693, 0.98, "gaze.3d.0.")
    frames = encode_gaze(sample)
    assert frames[0] == b"gaze.3d.0."
    payload = msgpack.unpackb(frames[1])
    assert payload["topic"] == "gaze.3d.0." and payload["norm_pos"] == [sample.norm_x,
                                                                         sample.norm_y]
    assert decode_gaze(frames) == sample


def test_decode_accepts_a_capture_style_payload() -> None:
    payload = {"topic": "gaze.3d.01.", "norm_pos": (0.2, 0.7), "confidence": 1,
               "timestamp": 12.5, "base_data": [{"id": 0}, {"id": 1}],
               "gaze_point_3d": [1.0, 2.0, 300.0], "eye_centers_3d": {"0": [0, 0, 0]}}
    frames = [b"gaze.3d.01.", msgpack.packb(payload, use_bin_type=True)]
    assert decode_gaze(frames) == GazeSample(12.5, 0.2, 0.7, 1.0, "gaze.3d.01.")


def good_payload(**changes) -> bytes:
    payload = {"topic": "gaze.3d.0.", "norm_pos": [0.5, 0.5], "confidence": 0.9,
               "timestamp": 1.0}
    payload.update(changes)
    return msgpack.packb({k: v for k, v in payload.items() if v is not ...}, use_bin_type=True)


GARBAGE = [
    [b"gaze.3d.0."],                                          # one frame
    [b"gaze.3d.0.", good_payload(), b"extra"],                # three frames
    [b"gaze.3d.0.", b"\xc1\xc1 not msgpack"],                 # msgpack error
    [b"gaze.3d.0.", msgpack.packb([1, 2, 3])],                # not a map
    [b"gaze.3d.0.", good_payload()[:-3]],                     # truncated
    [b"gaze.\xff", good_payload()],                           # topic not UTF-8
    [b"gaze.3d.0.", good_payload(timestamp=...)],             # missing field
    [b"gaze.3d.0.", good_payload(norm_pos=...)],
    [b"gaze.3d.0.", good_payload(confidence=float("nan"))],   # NaN
    [b"gaze.3d.0.", good_payload(norm_pos=[float("nan"), 0.5])],
    [b"gaze.3d.0.", good_payload(timestamp=float("inf"))],
    [b"gaze.3d.0.", good_payload(norm_pos=[0.5])],            # wrong shapes and types
    [b"gaze.3d.0.", good_payload(norm_pos="0.5,0.5")],
    [b"gaze.3d.0.", good_payload(timestamp="1.0")],
    [b"gaze.3d.0.", good_payload(confidence=True)],
    [b"gaze.3d.0.", good_payload(confidence=1.5)],            # outside [0, 1]
]


@pytest.mark.parametrize("frames", GARBAGE)
def test_decode_rejects_garbage(frames) -> None:
    with pytest.raises(BadGazeMessage):
        decode_gaze(frames)


def test_load_gaze_csv_reads_both_header_styles(tmp_path: Path) -> None:
    samples = synthetic_samples(5)
    assert load_gaze_csv(write_gaze_file(tmp_path / "gaze.csv", samples)) == samples
    export = tmp_path / "gaze_positions.csv"
    export.write_text("gaze_timestamp,world_index,confidence,norm_pos_x,norm_pos_y,base_data\n"
                      "10.5,3,0.75,0.25,0.125,10.4-0\n")
    assert load_gaze_csv(export, topic="gaze.3d.0.") == [
        GazeSample(10.5, 0.25, 0.125, 0.75, "gaze.3d.0.")]
    (tmp_path / "bad.csv").write_text("t,x\n1,2\n")
    with pytest.raises(DataFileError, match=r"bad\.csv:1: column 'gaze_timestamp': missing "
                       r"column \(or 'timestamp'\)"):
        load_gaze_csv(tmp_path / "bad.csv")


def test_pupil_to_sim_time() -> None:
    assert pupil_to_sim_time(1000.25, 1000.0, 2.0) == pytest.approx(2.25)


# -- streaming -------------------------------------------------------------------------------

def test_the_stand_in_answers_sub_port(capture: StandInPupilCapture,
                                       client: PupilGazeClient) -> None:
    subscribe(client, capture)
    assert client.connected and client.sub_port == capture.pub_port != capture.port
    assert capture.requests and set(capture.requests) == {"SUB_PORT"}


def test_a_recorded_file_arrives_in_order_with_its_values(
        tmp_path: Path, capture: StandInPupilCapture, client: PupilGazeClient) -> None:
    samples = load_gaze_csv(write_gaze_file(tmp_path / "gaze.csv", synthetic_samples(240)))
    subscribe(client, capture)
    start = time.monotonic()
    duration = capture.stream(samples, speed=4.0)  # 2 s of 120 Hz gaze in 0.5 s
    got = receive(client, len(samples), timeout_s=duration + 3.0)
    elapsed = time.monotonic() - start
    assert got == samples
    assert capture.sent == samples and capture.unsent == []
    assert duration == pytest.approx(239 / 120 / 4.0)
    assert elapsed >= duration - 0.01  # it kept the file's rate
    assert client.received_count == len(samples) and client.dropped_count == 0


def test_the_pupil_core_export_sample_arrives_whole(capture: StandInPupilCapture,
                                                    client: PupilGazeClient) -> None:
    if not EXPORT_SAMPLE.is_file():
        pytest.skip(f"the Pupil Core export sample is not at {EXPORT_SAMPLE}")
    samples = load_gaze_csv(EXPORT_SAMPLE)
    assert len(samples) > 1000
    subscribe(client, capture)
    capture.stream(samples, speed=math.inf)
    got = receive(client, len(samples))
    assert got == samples  # every row, in order, bit-for-bit (msgpack carries float64)


def test_restarting_the_publisher_loses_only_what_was_sent_while_down(
        capture: StandInPupilCapture, client: PupilGazeClient, caplog) -> None:
    samples = synthetic_samples(80)
    subscribe(client, capture)
    capture.publish(samples[:30])
    assert receive(client, 30) == samples[:30]

    with caplog.at_level(logging.INFO, logger="drake_sa.trackers.pupil_network"):
        capture.stop()
        assert wait_for(lambda: not client.connected, 3.0,
                        step=lambda: client.poll(wait_s=0.01)), "the stall went unnoticed"
        capture.publish(samples[30:50])  # while down: nobody sends these
        ports = capture.port, capture.pub_port
        capture.start()
        assert (capture.port, capture.pub_port) == ports
        subscribe(client, capture)
        capture.publish(samples[50:])
        got = receive(client, 30)
        assert drain(client) == []

    assert got == samples[50:]
    assert capture.unsent == samples[30:50]
    assert capture.sent == samples[:30] + samples[50:]
    assert client.connection_count == 2
    warnings = [r for r in caplog.records if r.levelno == logging.WARNING]
    infos = [r for r in caplog.records if r.levelno == logging.INFO]
    assert len(warnings) == 1 and "no gaze for" in warnings[0].getMessage()
    assert len(infos) == 1 and "gaze is back" in infos[0].getMessage()


def test_streaming_through_an_outage(capture: StandInPupilCapture,
                                     client: PupilGazeClient) -> None:
    """A 120 Hz stream goes on while the publisher is down for about half a second: exactly the
    samples due while it was down, or before the client had subscribed again, are lost."""
    samples = synthetic_samples(300)  # 2.5 s at 120 Hz
    subscribe(client, capture)
    got: list[GazeSample] = []

    def pump() -> None:
        got.extend(client.poll(wait_s=0.005))

    duration = capture.stream(samples, speed=1.0)
    wait_for(lambda: False, 0.6, step=pump)
    capture.stop()
    stopped = time.monotonic()
    assert wait_for(lambda: not client.connected, 3.0, step=pump)
    capture.start()
    restarted = time.monotonic()
    before = len(got)
    assert wait_for(lambda: len(got) > before, 3.0, step=pump), "no gaze after the restart"
    recovered = time.monotonic()
    wait_for(lambda: capture.pending() == 0, duration + 2.0, step=pump)
    got += drain(client)

    assert got == capture.sent
    assert sorted(capture.sent + capture.unsent) == samples  # each settled once
    lost = [samples.index(s) for s in capture.unsent]
    assert lost == list(range(lost[0], lost[0] + len(lost)))  # one block, the outage
    # the block spans the outage: at least the samples due while it was down
    assert len(lost) >= int((restarted - stopped) * 120) - 2
    print(f"\noutage {restarted - stopped:.3f} s: lost {len(lost)} of {len(samples)} samples "
          f"(#{lost[0]}-#{lost[-1]}); first sample {recovered - restarted:.3f} s after the "
          f"restart; {client.handshake_timeouts} handshake timeouts")


def test_garbage_is_dropped_and_counted(capture: StandInPupilCapture,
                                        client: PupilGazeClient, caplog) -> None:
    samples = synthetic_samples(len(GARBAGE) + 1)
    subscribe(client, capture)
    with caplog.at_level(logging.WARNING, logger="drake_sa.trackers.pupil_network"):
        for sample, frames in zip(samples, GARBAGE):
            capture.publish([sample])
            capture.publish_raw(frames)
        capture.publish(samples[-1:])
        capture.publish_raw([b"pupil.0.3d", good_payload()])  # another topic: filtered out
        got = receive(client, len(samples))
        got += drain(client)
    assert got == samples
    assert client.dropped_count == len(GARBAGE)
    assert capture.raw_sent == len(GARBAGE) + 1
    assert len([r for r in caplog.records if "not gaze" in r.getMessage()]) == 1


def test_a_dead_capture_never_blocks_the_caller(caplog) -> None:
    stand_in = StandInPupilCapture().start()
    stand_in.stop()  # its port is free now: nothing answers there
    client = PupilGazeClient(port=stand_in.port, timeout_s=0.1, stall_s=0.3)
    try:
        with caplog.at_level(logging.INFO, logger="drake_sa.trackers.pupil_network"):
            slowest = 0.0
            deadline = time.monotonic() + 0.55
            while time.monotonic() < deadline:
                start = time.monotonic()
                assert client.poll() == []
                slowest = max(slowest, time.monotonic() - start)
                time.sleep(0.01)
            assert slowest < 0.05
            assert client.handshake_timeouts >= 4 and not client.connected
            assert client.in_outage
            assert len([r for r in caplog.records if r.levelno == logging.WARNING]) == 1
            start = time.monotonic()
            assert client.poll(wait_s=0.2) == []  # a bounded wait is bounded
            assert time.monotonic() - start < 0.3

            stand_in.start()  # Capture comes up late: the client finds it
            subscribe(client, stand_in)
            stand_in.publish(synthetic_samples(3))
            assert receive(client, 3) == synthetic_samples(3)
            assert not client.in_outage
            assert len([r for r in caplog.records if "gaze is back" in r.getMessage()]) == 1
    finally:
        client.close()
        stand_in.stop()


def test_the_stand_in_only_binds_loopback(capture: StandInPupilCapture) -> None:
    import zmq
    context = zmq.Context()
    try:
        req = context.socket(zmq.REQ)
        req.setsockopt(zmq.LINGER, 0)
        req.setsockopt(zmq.RCVTIMEO, 1000)
        req.connect(f"tcp://127.0.0.1:{capture.port}")
        req.send(b"SUB_PORT")
        assert int(req.recv()) == capture.pub_port
        req.send(b"v")
        assert req.recv() == b"stand-in"
        req.close()
    finally:
        context.term()


# -- the LeafSystem ----------------------------------------------------------------------------

class Sim:
    def __init__(self, dut: LiveGaze):
        self.dut = dut
        self.simulator = Simulator(dut)
        self.simulator.set_target_realtime_rate(1.0)
        self.context = self.simulator.get_mutable_context()
        self.simulator.Initialize()

    def step(self) -> None:
        self.simulator.AdvanceTo(self.context.get_time() + self.dut.period)

    def until(self, predicate, timeout_s: float = 3.0) -> bool:
        return wait_for(predicate, timeout_s, step=self.step)

    def port(self, name: str) -> np.ndarray:
        return self.dut.GetOutputPort(name).Eval(self.context)


def test_live_gaze_outputs_the_newest_sample_and_nan_when_the_tracker_is_down(
        capture: StandInPupilCapture, client: PupilGazeClient) -> None:
    dut = LiveGaze(client, W, H, period=0.02, max_age_s=0.2)
    sim = Sim(dut)
    np.testing.assert_array_equal(sim.port("gaze_point"), NO_GAZE)
    assert sim.until(lambda: capture.wait_for_subscriber(0.0))
    np.testing.assert_array_equal(sim.port("gaze_point"), NO_GAZE)

    first = GazeSample(7000.0, 0.5, 0.5, 0.6)
    capture.publish([first])
    assert sim.until(lambda: sim.port("received_count")[0] == 1)
    x, y, confidence, sim_t0 = sim.port("gaze_point")
    assert (x, y, confidence) == (320.0, 240.0, 0.6)
    assert 0 < sim_t0 <= sim.context.get_time()
    assert sim_t0 / dut.period == pytest.approx(round(sim_t0 / dut.period))  # an update time

    later = [GazeSample(7000.1, 0.1, 0.9, 0.7), GazeSample(7000.25, 0.25, 0.8, 0.95)]
    capture.publish_raw([b"gaze.3d.0.", b"garbage"])
    capture.publish(later)
    assert sim.until(lambda: sim.port("received_count")[0] == 3)
    np.testing.assert_allclose(sim.port("gaze_point"), [160.0, 96.0, 0.95, sim_t0 + 0.25],
                               rtol=0, atol=1e-9)
    assert sim.port("dropped_count")[0] == 1

    # no new sample: held for max_age_s, then NaN
    held = sim.port("gaze_point").copy()
    sim.step()
    np.testing.assert_array_equal(sim.port("gaze_point"), held)
    capture.stop()
    start = time.monotonic()
    assert sim.until(lambda: np.isnan(sim.port("gaze_point")[0]))
    assert time.monotonic() - start < 1.0  # max_age_s = 0.2 after the last sample
    np.testing.assert_array_equal(sim.port("gaze_point"), NO_GAZE)
    assert sim.until(lambda: not client.connected)  # the stall is noticed too
    np.testing.assert_array_equal(sim.port("gaze_point"), NO_GAZE)

    # the tracker comes back: gaze again, on the same clock mapping
    capture.start()
    assert sim.until(lambda: capture.wait_for_subscriber(0.0))
    capture.publish([GazeSample(7001.0, 0.75, 0.25, 0.8)])
    assert sim.until(lambda: sim.port("received_count")[0] == 4)
    np.testing.assert_allclose(sim.port("gaze_point"), [480.0, 360.0, 0.8, sim_t0 + 1.0],
                               rtol=0, atol=1e-9)


def test_live_gaze_rejects_bad_arguments(client: PupilGazeClient) -> None:
    with pytest.raises(ValueError, match="image size"):
        LiveGaze(client, 0, H)
    with pytest.raises(ValueError, match="period"):
        LiveGaze(client, W, H, period=0.0)
    with pytest.raises(ValueError, match="max_age_s"):
        LiveGaze(client, W, H, max_age_s=-1.0)
    dut = LiveGaze(client, W, H)
    assert [dut.get_output_port(i).get_name() for i in range(dut.num_output_ports())] == [
        "gaze_point", "received_count", "dropped_count"]
    assert dut.num_input_ports() == 0


def test_poll_reads_at_most_max_messages(capture: StandInPupilCapture,
                                         client: PupilGazeClient) -> None:
    samples = synthetic_samples(10)
    subscribe(client, capture)
    capture.publish_raw([b"gaze.3d.0.", b"garbage"])
    capture.publish(samples)
    capture.wait_until_sent()
    time.sleep(0.1)  # let all eleven arrive (loopback)
    assert client.poll(max_messages=4) == samples[:3]  # the garbage was one of the four
    assert client.poll(max_messages=4) == samples[3:7]
    assert drain(client) == samples[7:]
    assert client.dropped_count == 1
