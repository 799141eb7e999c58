"""``gaze.source: live`` in a scenario: its checks, and a short trial against the loopback
stand-in for Pupil Capture on 127.0.0.1 (every wait bounded)."""

from __future__ import annotations

import logging
import threading

import msgpack
import pytest

from drake_sa.sim.scenario import load_scenario
from drake_sa.trackers.pupil_network import (
    GazeSample,
    PupilGazeClient,
    encode_surface_gaze,
)
from drake_sa.trackers.pupil_standin import StandInPupilCapture
from tests.sim.test_scenario import edited, line_of, load_error
from tests.trackers.test_live_gaze import receive, subscribe, synthetic_samples


@pytest.mark.parametrize("yaml_text, key, expected", [
    ("gaze: {source: live, live: {host: 'tcp://127.0.0.1'}}", "gaze.live.host",
     "a host name or IP address, without tcp:// or a port (that is gaze.live.port), got "
     "'tcp://127.0.0.1'"),
    ("gaze: {source: live, live: {host: 'capture:50020'}}", "gaze.live.host",
     "a host name or IP address"),
    ("gaze: {source: live, live: {port: 70000}}", "gaze.live.port",
     "must be an integer in [1, 65535] (a TCP port), got 70000"),
    ("gaze: {source: live, live: {stall_s: 0}}", "gaze.live.stall_s",
     "must be in (0, 60] s, got 0.0"),
    ("gaze: {source: live, live: {surface: 'my.table'}}", "gaze.live.surface",
     "a surface name as Capture shows it (no dots"),
    ("gaze: {source: alive}", "gaze.source", "'alive'"),
])
def test_a_bad_live_setting_names_its_key_and_line(tmp_path, yaml_text, key, expected):
    path, text = edited(tmp_path, "duration: 30.0\n", f"{yaml_text}\nduration: 30.0\n")
    error = load_error(path)
    assert error.startswith(f"{path}:{line_of(text, yaml_text)}: {key}: "), error
    assert expected in error, error


def test_an_unknown_live_key_is_named_with_the_known_ones(tmp_path):
    path, text = edited(tmp_path, "duration: 30.0\n", "gaze: {source: live, live: {hots: x}}\n"
                        "duration: 30.0\n")
    assert load_error(path) == (f"{path}:{line_of(text, 'hots')}: unknown key 'gaze.live.hots' "
                                "(known: host, max_age_s, port, stall_s, surface, timeout_s)")


def test_good_live_settings_load(tmp_path):
    path, _ = edited(tmp_path, "duration: 30.0\n", "gaze: {source: live, live: {host: "
                     "capture.local, port: 50021, surface: screen 1}}\nduration: 30.0\n")
    live = load_scenario(path).gaze.live
    assert (live.host, live.port, live.surface, live.stall_s) == ("capture.local", 50021,
                                                                  "screen 1", 1.0)


def test_a_surface_client_takes_the_gaze_mapped_onto_its_surface():
    samples = synthetic_samples(5)
    with StandInPupilCapture(max_lifetime_s=10.0) as capture:
        client = PupilGazeClient(port=capture.port, timeout_s=0.2, stall_s=0.5,
                                 surface="screen")
        try:
            subscribe(client, capture)
            assert client.topic == "surfaces.screen"
            capture.publish_raw(encode_surface_gaze("screen2", samples[:2]))   # another one
            capture.publish_raw(encode_surface_gaze("screen", samples[:3]))
            capture.publish_raw(encode_surface_gaze("screen", samples[3:]))
            assert receive(client, 5) == [s._replace(topic=f"{s.topic}_on_surface")
                                          for s in samples]
            assert client.garbage_count == 0
        finally:
            client.close()


def test_a_trial_runs_on_live_gaze_from_the_stand_in_and_counts_its_degradation(tmp_path):
    """A 0.6 s shared_gaze trial in real time, gaze from the stand-in: 40 samples and one
    message that is not gaze; metrics.json's live counts are exactly those."""
    from drake_sa.sim.trial import run_trial

    samples = [GazeSample(s.timestamp, s.norm_x, s.norm_y, 1.0) for s in synthetic_samples(40)]
    with StandInPupilCapture(max_lifetime_s=30.0) as capture:
        def feed() -> None:        # once the trial's client has subscribed (nothing is lost)
            if capture.wait_for_subscriber(10.0):
                capture.publish_raw([b"gaze.3d.0.", msgpack.packb([1, 2])])
                capture.stream(samples, rate_hz=400.0)
        feeder = threading.Thread(target=feed, daemon=True)
        feeder.start()
        # Limits far above the trial's length: a loaded machine that slows the trial (or the
        # stand-in) must not turn the quiet after the 40 samples into a stall.
        path, _ = edited(tmp_path, "duration: 30.0\n",
                         f"gaze: {{source: live, localization: projected, live: {{host: "
                         f"127.0.0.1, port: {capture.port}, timeout_s: 30, stall_s: 30}}}}\n"
                         "duration: 0.6\n")
        scenario = load_scenario(path)
        logging.disable(logging.WARNING)
        try:
            result = run_trial(scenario, "shared_gaze")
        finally:
            logging.disable(logging.NOTSET)
        feeder.join(5.0)
        assert len(capture.sent) == 40 and capture.raw_sent == 1
    m = result.metrics
    assert (m["live_gaze_received"], m["live_gaze_dropped"], m["live_gaze_garbage"]) == (40, 1, 1)
    assert (m["live_gaze_stalls"], m["live_gaze_clock_resets"], m["live_gaze_bad_time"],
            m["live_gaze_oversize"], m["live_gaze_connections"]) == (0, 0, 0, 0, 1)
    assert "goal_fixation_share" not in m        # the simulated eyes' labels are not the gaze
