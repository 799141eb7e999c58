"""Gaze at contact in drake-sa calibrate: the simulated trials and GAIPAT through one scorer."""

from __future__ import annotations

import math
import types

import numpy as np
import pytest

import drake_sa.evaluation.contact_gaze as contact_module
from drake_sa.evaluation.contact_gaze import table_episode, top_face_corners
from drake_sa.study.calibrate import _score_contacts, calibration_table
from drake_sa.study.gaze_at_contact import (
    gaipat_contact_figures,
    read_gaipat,
    trial_table_episode,
)
from drake_sa.trackers.episodes import write_episode
from tests.support import SHARED_DATA
from tests.trackers.test_gaipat import write_recording

GAIPAT = SHARED_DATA / "gaipat"
K = np.array([[800.0, 0.0, 640.0], [0.0, 800.0, 360.0], [0.0, 0.0, 1.0]])


def _looking_down(z: float = 0.5) -> np.ndarray:
    X = np.eye(4)
    X[:3, :3] = [[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]]  # camera +z is world -z
    X[:3, 3] = [0.0, 0.0, z]
    return X


def _simulated_episode(looks: np.ndarray, arrival: float = 0.2):
    """Two cylinders (3 cm radius, 10 cm tall) under a camera looking straight down from 0.5 m;
    one gaze sample at 0, 0.1, 0.2, ... s at each of ``looks`` (world points)."""
    tops = np.stack([top_face_corners("cylinder", [0.03, 0.1], [0.2, 0.0, 0.05], np.eye(3)),
                     top_face_corners("cylinder", [0.03, 0.1], [0.3, 0.1, 0.05], np.eye(3))])
    X = np.repeat(_looking_down()[None], len(looks), axis=0)
    d = looks - X[:, :3, 3]
    return table_episode(0.1 * np.arange(len(looks)), X[:, :3, 3], d, np.ones(len(looks)),
                         ["jar", "cup"], tops, goal=0, contact_t=arrival)


def _fake_trial(looks: np.ndarray):
    """What trial_table_episode reads of a simulated trial: the gaze-point log (a repeated
    first row, as the camera's log holds before its first sample), the eyes' head poses, the
    camera's intrinsics and the goals' geometry."""
    X_WH = _looking_down()
    p_C = (looks - X_WH[:3, 3]) @ X_WH[:3, :3]
    uv = (p_C @ K.T)[:, :2] / p_C[:, 2:]
    t = 0.1 * np.arange(len(looks))
    rows = np.column_stack([uv, np.full(len(t), 0.9), t])
    rows = np.vstack([[np.nan, np.nan, 0.0, np.nan], rows[:1], rows])
    log = types.SimpleNamespace(data=lambda: rows.T)
    geometry = [types.SimpleNamespace(kind="cylinder", size=np.array([0.03, 0.1]),
                                      p_WG=np.array(p), R_WG=np.eye(3))
                for p in ([0.2, 0.0, 0.05], [0.3, 0.1, 0.05])]
    eyes = types.SimpleNamespace(head_pose_at=lambda t: X_WH)
    return types.SimpleNamespace(
        logs={"gaze_point": types.SimpleNamespace(FindLog=lambda context: log)},
        diagram=types.SimpleNamespace(GetSubsystemByName=lambda name: eyes),
        station=types.SimpleNamespace(camera_K=K, goals=[
            types.SimpleNamespace(name=n, geometry=g) for n, g in zip(("jar", "cup"), geometry)]))


def test_a_simulated_trial_becomes_a_table_plane_episode():
    """Looks at the jar's top, beside it (2 cm off its 3 cm radius: off by a 1.5 cm margin) and at
    the cup; the arrival at the jar at 0.25 s."""
    looks = np.array([[0.2, 0.0, 0.1], [0.25, 0.0, 0.1], [0.3, 0.1, 0.1]])
    episode = trial_table_episode(_fake_trial(looks), None, 0, 0.25, name="t")
    assert episode.gaze_t.tolist() == pytest.approx([0.0, 0.1, 0.2])    # repeated rows dropped
    # The jar's top, 10 cm up, seen from 50 cm up: scaled by 0.5 / 0.4 about the eye's foot.
    assert episode.object_corners[0].mean(axis=0).tolist() == pytest.approx([25.0, 0.0])
    assert np.ptp(episode.object_corners[0][:, 0]) == pytest.approx(6.0 * 1.25)
    assert episode.gaze_xy[0].tolist() == pytest.approx([25.0, 0.0])
    assert episode.event_t.tolist() == [0.25] and episode.event_object.tolist() == [0]
    scores = contact_module.episode_contact_gaze(episode)
    assert scores.share.tolist() == pytest.approx([1 / 3])
    assert scores.lead[0] == pytest.approx(0.25)


def _gaipat_folder(tmp_path):
    root = tmp_path / "gaipat"
    for person in ("P1", "P2"):
        write_recording(root / "participants" / person / "car" / "table")
    (root / "setup").mkdir()
    (root / "setup" / "participants.csv").write_text(
        "id,setup,position,pupil\nP1,head_mounted,sitting,no_issue\n"
        "P2,head_mounted,sitting,severe_issues\n")
    return root


def test_both_sides_go_through_the_one_scorer(tmp_path, monkeypatch):
    calls = []
    scorer = contact_module.contact_gaze

    def spy(gaze_t, gaze_xy, counts, corners, contact_t, margin=contact_module.MARGIN_CM):
        calls.append((np.array(gaze_t), np.array(gaze_xy), np.array(contact_t)))
        return scorer(gaze_t, gaze_xy, counts, corners, contact_t, margin)

    monkeypatch.setattr(contact_module, "contact_gaze", spy)
    real = gaipat_contact_figures(_gaipat_folder(tmp_path))
    assert real["persons"] == 2 and real["events"] == 4
    assert real["without_severe_issues"]["persons"] == 1
    gaipat_calls = list(calls)   # both recordings, then P1's alone (without severe issues)
    assert len(gaipat_calls) == 3 and all(c[2].tolist() == [2.0, 5.0] for c in gaipat_calls)

    episode = _simulated_episode(np.array([[0.2, 0.0, 0.1], [0.3, 0.1, 0.1], [0.2, 0.0, 0.1]]))
    rows = [{"user": 0, "scene": 0, "episode": episode}, {"user": 1, "scene": 0, "episode": None}]
    simulated = _score_contacts(rows, tmp_path / "eye_episodes")
    sim_calls = calls[len(gaipat_calls):]
    assert sim_calls and all(np.array_equal(c[0], episode.gaze_t) for c in sim_calls)
    assert simulated["persons"] == 1 and simulated["share"]["median"] == pytest.approx(2 / 3)
    assert rows[0]["contact_share"] == pytest.approx(2 / 3) and "episode" not in rows[0]
    # One sample on the cup between the looks at the jar spans 0 s: one dwell, landing at 0 s.
    assert rows[0]["contact_lead_s"] == pytest.approx(0.2)
    assert (tmp_path / "eye_episodes" / "user0_scene0" / "gaze.csv").is_file()

    # The table puts both in their columns.
    report = {"scenario": "harmonic.yaml", "users": 2, "scenes": 1, "seed": 0,
              "joystick": {"condition": "shared", "trials": 1, "errors": 0,
                           "success_rate": 1.0,
                           "stabilization_fraction": {"n": 1, "median": 0.4, "q25": 0.4,
                                                      "q75": 0.4, "mean": 0.4},
                           "completion_time_s": {"n": 0}},
              "eyes": None, "gaipat_gaze_at_contact": real}
    table = calibration_table(report)
    share_row = next(line for line in table.splitlines() if "before contact, share" in line)
    cells = [c.strip() for c in share_row.strip("|").split("|")]
    assert cells[1] == "–" and cells[2].endswith("(n=2)")
    assert cells[3].startswith("GAIPAT: 2 participants, 4 grasps")
    report["gaipat_gaze_at_contact"] = None
    assert "GAIPAT not given (--gaipat DIR)" in calibration_table(report)


def test_imported_episodes_give_the_same_figures(tmp_path):
    root = _gaipat_folder(tmp_path)
    for episode in read_gaipat(root):
        write_episode(episode, tmp_path / "imported" / episode.name)
    direct, imported = gaipat_contact_figures(root), gaipat_contact_figures(tmp_path / "imported")
    assert imported["per_person"] == direct["per_person"]
    assert "without_severe_issues" not in imported        # no participants.csv there


@pytest.mark.skipif(not GAIPAT.is_dir(), reason=f"the GAIPAT dataset is not at {GAIPAT}")
def test_the_real_figures_are_sane():
    """Real people's gaze: a share of the 2 s before a grasp on the block, a lead of a fraction
    of a second to a second or so (Land & Hayhoe: ~0.6 s), for every participant."""
    figures = gaipat_contact_figures(GAIPAT)
    assert figures["persons"] == 21 and figures["events"] == 1087
    assert 0.02 < figures["share"]["median"] < 0.5
    assert 0.1 < figures["lead_s"]["median"] < 1.5
    assert figures["pooled"]["events_with_lead"] > figures["events"] / 2
    assert all(not math.isnan(p["lead_s"]) for p in figures["per_person"].values())
    assert figures["without_severe_issues"]["persons"] < 21
