"""The gaze-at-contact scorer by hand: the share of gaze on the target, the lead, the table plane."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drake_sa.evaluation.contact_gaze import (
    GAP_S,
    MARGIN_CM,
    contact_gaze,
    distance_to_rectangle,
    episode_contact_gaze,
    pixel_rays,
    summarize_by_person,
    table_episode,
    table_plane_points,
    top_face_corners,
    top_outline_on_table,
)
from drake_sa.gaze.fiducials import project_points
from drake_sa.trackers.episodes import make_episode

#: Two 2 x 2 squares: A centred at (0, 0), B at (10, 0).
A = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])
B = A + [10.0, 0.0]


def test_distance_to_a_rectangle_by_hand():
    points = np.array([[0.0, 0.0], [1.5, 0.0], [0.0, 3.0], [4.0, 5.0], [np.nan, 0.0]])
    assert distance_to_rectangle(points, A).tolist() == [0.0, 0.5, 2.0, 5.0, math.inf]
    # Turned by 45°: the square's corner (√2, 0) is on the x axis, the nearest point to (3, 0).
    c, s = math.cos(math.pi / 4), math.sin(math.pi / 4)
    turned = A @ np.array([[c, s], [-s, c]])
    assert distance_to_rectangle([[math.sqrt(2), 0.0], [3.0, 0.0]], turned) == pytest.approx(
        [0.0, 3.0 - math.sqrt(2)])


def test_three_samples_two_objects_by_hand():
    """Samples at 0.5, 1.0, 1.5 s: on B, 0.5 from A (on A within a margin of 1), 2 from A.
    Contact with A at 2.0 s: 1 of 3 samples on A, the one dwell lands at 1.0 s (lead 1.0 s), and
    the last sample is off. Contact with B at 1.2 s: the window [-0.8, 1.2] holds the first two
    samples, one on B; the dwell lands at 0.5 s (lead 0.7 s)."""
    t = np.array([0.5, 1.0, 1.5])
    xy = np.array([[10.0, 0.0], [1.5, 0.0], [0.0, 3.0]])
    scores = contact_gaze(t, xy, np.ones(3, dtype=bool), np.stack([A, B]), [2.0, 1.2],
                          margin=1.0, window_s=2.0)
    assert scores.share.tolist() == pytest.approx([1 / 3, 1 / 2])
    assert scores.lead.tolist() == pytest.approx([1.0, 0.7])
    assert scores.on_at_contact.tolist() == [False, False]
    assert scores.samples.tolist() == [3, 2]
    # A sample that does not count (low confidence) is in neither the share nor the dwell.
    scores = contact_gaze(t, xy, np.array([True, False, True]), A[None], [2.0], margin=1.0)
    assert scores.share.tolist() == [0.0] and math.isnan(scores.lead[0])
    # Gaze without a point on the table (NaN) counts as off the target.
    scores = contact_gaze(t, [[np.nan, np.nan], [0.0, 0.0], [np.nan, np.nan]],
                          np.ones(3, dtype=bool), A[None], [2.0])
    assert scores.share.tolist() == pytest.approx([1 / 3])
    # No counting sample in the window: no share, no lead.
    scores = contact_gaze(t, xy, np.ones(3, dtype=bool), A[None], [30.0])
    assert math.isnan(scores.share[0]) and math.isnan(scores.lead[0]) and scores.samples[0] == 0


def test_the_lead_joins_looks_across_short_gaps_only():
    """On, off, on at 30 Hz: one off sample spans 0 s (joined: lead from the first look); an off
    run spanning GAP_S or more ends the look (lead from the second)."""
    dt = 1.0 / 30.0
    on, off = [0.0, 0.0], [5.0, 0.0]
    short = [on, off, on]
    t = np.arange(3) * dt
    lead = contact_gaze(t, short, np.ones(3, dtype=bool), A[None], [t[-1]]).lead[0]
    assert lead == pytest.approx(t[-1])
    n_off = int(math.ceil(GAP_S / dt)) + 1                     # spans (n_off - 1)·dt ≥ GAP_S
    long = [on] + [off] * n_off + [on]
    t = np.arange(len(long)) * dt
    scores = contact_gaze(t, long, np.ones(len(long), dtype=bool), A[None], [t[-1]])
    assert scores.lead[0] == pytest.approx(0.0) and scores.on_at_contact[0]


def test_an_episode_is_scored_at_its_targets_outline_just_before_the_contact():
    """The target is looked up just before the event (GAIPAT: at the grasp it is in the hand)."""
    episode = make_episode([0.5, 1.0, 1.5], [[10.0, 0.0], [1.5, 0.0], [0.0, 3.0]],
                           {"a": [0.0, 0.0], "b": [10.0, 0.0]}, [(2.0, "a")], units="cm")
    with pytest.raises(ValueError, match="no object outlines"):
        episode_contact_gaze(episode)
    import dataclasses
    outlined = dataclasses.replace(
        episode, object_t=np.array([0.5, 0.5, 2.0]), object_index=np.array([0, 1, 0]),
        object_xy=np.array([[0.0, 0.0], [10.0, 0.0], [np.nan, np.nan]]),
        object_corners=np.stack([A, B, np.full((4, 2), np.nan)]))
    by_hand = contact_gaze(outlined.gaze_t, outlined.gaze_xy, np.ones(3, dtype=bool), A[None],
                           [2.0], margin=MARGIN_CM)
    scored = episode_contact_gaze(outlined)
    assert scored.share.tolist() == by_hand.share.tolist() == pytest.approx([1 / 3])
    with pytest.raises(ValueError, match="in 'px'"):
        episode_contact_gaze(dataclasses.replace(outlined, units="px"))


def test_summaries_are_per_person_first():
    """Person p: shares 0 and 1 (mean 0.5), leads 0.2 and 0.4 (median 0.3); q: share 0.2, no
    lead. Over persons: share median 0.35; lead over the one person with one, 0.3."""
    from drake_sa.evaluation.contact_gaze import ContactGaze

    def score(share, lead):
        return ContactGaze(np.array(share), np.array(lead), np.zeros(len(share), dtype=bool),
                           np.ones(len(share), dtype=np.int64))

    summary = summarize_by_person(["p", "q", "p"], [score([0.0], [0.2]), score([0.2], [np.nan]),
                                                     score([1.0], [0.4])])
    assert summary["persons"] == 2 and summary["events"] == 3
    assert summary["per_person"]["p"]["share"] == 0.5
    assert summary["per_person"]["p"]["lead_s"] == pytest.approx(0.3)
    assert summary["share"]["median"] == pytest.approx(0.35)
    assert summary["lead_s"]["median"] == pytest.approx(0.3) and summary["lead_s"]["n"] == 1
    assert summary["pooled"]["events_with_lead"] == 2


def test_table_plane_geometry_by_hand():
    eye = np.array([0.0, 0.0, 1.0])
    assert table_plane_points([eye, eye], [[1.0, 0.0, -1.0], [1.0, 0.0, 0.5]]).tolist()[0] == [
        1.0, 0.0]
    assert np.all(np.isnan(table_plane_points([eye], [[1.0, 0.0, 0.5]])))
    # A corner 0.5 m up seen from 1 m up lands twice as far from the eye's foot.
    assert top_outline_on_table([[1.0, 0.5, 0.5]], eye).tolist() == [[2.0, 1.0]]
    top = top_face_corners("cylinder", [0.04, 0.1], [0.5, 0.2, 0.05], np.eye(3))
    assert top[:, 2].tolist() == [0.1] * 4
    assert np.allclose(top[:, :2], [[0.46, 0.16], [0.54, 0.16], [0.54, 0.24], [0.46, 0.24]])
    turned = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])   # 90° yaw
    box = top_face_corners("box", [0.2, 0.1, 0.02], [0.0, 0.0, 0.01], turned)
    assert np.ptp(box[:, 0]) == pytest.approx(0.1) and np.ptp(box[:, 1]) == pytest.approx(0.2)


def test_a_gaze_ray_through_a_top_face_lands_in_its_outline():
    """The simulated side's chain: a gaze pixel back to a ray (the inverse of the camera's
    projection), cut with the table, against the top face seen from the eye."""
    K = np.array([[800.0, 0.0, 640.0], [0.0, 800.0, 360.0], [0.0, 0.0, 1.0]])
    X_WC = np.eye(4)
    X_WC[:3, :3] = np.array([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])  # looks down
    X_WC[:3, 3] = [0.0, 0.0, 0.5]
    tops = np.stack([top_face_corners("cylinder", [0.03, 0.1], [0.2, 0.0, 0.05], np.eye(3)),
                     top_face_corners("cylinder", [0.03, 0.1], [0.3, 0.1, 0.05], np.eye(3))])
    looks = np.array([[0.2, 0.0, 0.1], [0.22, 0.01, 0.1], [0.3, 0.1, 0.1]])  # on 0, 0, then 1
    p_C = (looks - X_WC[:3, 3]) @ X_WC[:3, :3]
    pixels = project_points(np.eye(4), K, p_C)
    origins, directions = pixel_rays(pixels, K, np.repeat(X_WC[None], 3, axis=0))
    assert np.allclose(np.cross(directions, looks - origins), 0.0, atol=1e-9)
    episode = table_episode([0.0, 0.1, 0.2], origins, directions, [1.0, 1.0, 1.0], ["a", "b"],
                            tops, goal=0, contact_t=0.15)
    assert episode.gaze_t.tolist() == [0.0, 0.1] and episode.units == "cm"
    inside = distance_to_rectangle(episode.gaze_xy, episode.object_corners[0])
    assert inside.tolist() == [0.0, 0.0]
    scores = episode_contact_gaze(episode)
    assert scores.share.tolist() == [1.0] and scores.lead[0] == pytest.approx(0.15)
