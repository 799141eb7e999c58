"""A trial's gaze exported as an episode (drake_sa.sim.trial.gaze_episode), read back by replay."""

from __future__ import annotations

import numpy as np

from drake_sa.sim.trial import gaze_episode
from drake_sa.trackers.episodes import read_episode, write_episode


class _Log:
    """The part of a VectorLog gaze_episode reads: data() (size × N) and sample_times() (N,)."""

    def __init__(self, t, rows):
        self._t, self._data = np.asarray(t, float), np.asarray(rows, float).T

    def data(self):
        return self._data

    def sample_times(self):
        return self._t


def test_frames_become_gaze_object_rows_and_one_event(tmp_path):
    t = [0.0, 1 / 30, 2 / 30, 3 / 30]
    logs = {"gaze_point": _Log(t, [[np.nan, np.nan, 0.0, 0], [10, 20, 0.9, 0], [11, 21, 0.8, 0],
                                   [12, 22, 0.7, 0]]),
            "object_centres": _Log(t, [[100, 200, 300, 400]] * 4),
            "object_visible": _Log(t, [[1, 0], [1, 1], [1, 1], [1, 1]])}
    ep = gaze_episode(logs, ["cup", "can"], goal=1, t_event=0.07, sigma_px=30.0, seed=4,
                      condition="shared_gaze")
    assert ep.gaze_t.size == 3 and ep.event_t.tolist() == [0.07]        # frames up to the event
    np.testing.assert_allclose(ep.gaze_xy[1], [10, 20])
    np.testing.assert_allclose(ep.positions_at(np.array([0.0, 0.05])),
                               [[[100, 200], [np.nan, np.nan]], [[100, 200], [300, 400]]])
    assert ep.event_object.tolist() == [1] and ep.event_candidates == ((0, 1),)
    back = read_episode(write_episode(ep, tmp_path / "ep"))
    assert back.units == "px" and back.sigma == 30.0 and back.participant == "seed4"
    assert back.metadata["source"] == "drake-sa simulate"
