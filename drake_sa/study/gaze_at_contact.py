"""Gaze before the contact, for ``drake-sa calibrate``: the simulated eyes beside GAIPAT's people.

Both sides become episodes in cm on the table plane with object outlines and one event per
contact with the target (:mod:`drake_sa.trackers.episodes`), and :func:`contact_figures` scores
both with :func:`drake_sa.evaluation.contact_gaze.episode_contact_gaze`:

* a simulated eye trial that arrives (:func:`drake_sa.study.calibrate.run_labelled_trial`) gives
  :func:`trial_table_episode`: its logged gaze points turned back into rays from the head
  (the pose the eyes reported them from) and cut with the table top, its objects' top faces seen
  from the head, its one event the hand's arrival at the goal;
* GAIPAT's recordings (:func:`drake_sa.trackers.gaipat.load_dataset`, or folders that
  ``drake-sa import gaipat`` wrote) are already so, one event per grasp from the stock.

GAIPAT is not what the eyes are calibrated to (eye_params' published figures are): this only
says how far they are from it.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from drake_sa.errors import DrakeSaError
from drake_sa.evaluation.contact_gaze import (
    episode_contact_gaze,
    pixel_rays,
    summarize_by_person,
    table_episode,
    top_face_corners,
)
from drake_sa.trackers.episodes import Episode, read_episode
from drake_sa.trackers.gaipat import HEAD_MOUNTED, load_dataset

_log = logging.getLogger(__name__)

#: GAIPAT's participants.csv quality column, and the value reported without.
QUALITY_COLUMN = "pupil"
SEVERE = "severe_issues"


def contact_figures(episodes: Sequence[Episode], persons: Sequence[str]) -> dict:
    """Every event of every episode scored by the one contact scorer, summarised per person
    (:func:`drake_sa.evaluation.contact_gaze.summarize_by_person`)."""
    return summarize_by_person(persons, [episode_contact_gaze(e) for e in episodes])


def trial_table_episode(trial, root_context, goal: int, arrival: float, name: str,
                        metadata: dict[str, str] | None = None) -> Episode:
    """A simulated trial's gaze up to ``arrival`` as a table-plane episode (module docstring).

    ``trial`` is the built :class:`drake_sa.sim.diagram.TrialDiagram` after its simulation, with
    simulated eyes (its system ``eyes``) and the gaze-point log; ``goal`` the index of the goal
    the hand reached.
    """
    log = trial.logs["gaze_point"].FindLog(root_context)
    rows = log.data().T                                       # (N, 4): u, v, confidence, t
    rows = rows[np.isfinite(rows[:, 3])]                      # the camera's first sample is at 0
    _, first = np.unique(rows[:, 3], return_index=True)       # one row per sample time
    rows = rows[np.sort(first)]
    eyes = trial.diagram.GetSubsystemByName("eyes")
    X_WH = np.array([eyes.head_pose_at(t) for t in rows[:, 3]]).reshape(-1, 4, 4)
    origins, directions = pixel_rays(rows[:, :2], trial.station.camera_K, X_WH)
    goals = trial.station.goals
    tops = np.array([top_face_corners(g.geometry.kind, g.geometry.size, g.geometry.p_WG,
                                      g.geometry.R_WG) for g in goals])
    return table_episode(rows[:, 3], origins, directions, rows[:, 2], [g.name for g in goals],
                         tops, goal, arrival, name=name, metadata=metadata)


def read_gaipat(folder: Path) -> list[Episode]:
    """GAIPAT's episodes from the dataset's folder (``participants/``, ``setup/``) or from a
    folder of episode folders that ``drake-sa import gaipat`` wrote."""
    folder = Path(folder)
    if (folder / "participants").is_dir():
        # The simulated eyes are head-mounted glasses: they are set from the glasses' people.
        return load_dataset(folder, setup=HEAD_MOUNTED)
    episodes = [read_episode(p) for p in sorted(folder.iterdir())
                if p.is_dir() and (p / "events.csv").is_file()]
    if not episodes:
        raise DrakeSaError(f"--gaipat {folder}: neither a GAIPAT dataset (no participants/) nor "
                           "a folder of episodes (drake-sa import gaipat --out)")
    return episodes


def participant_quality(folder: Path) -> dict[str, str]:
    """participant id → GAIPAT's calibration quality (setup/participants.csv), or {}."""
    path = Path(folder) / "setup" / "participants.csv"
    if not path.is_file():
        return {}
    from drake_sa.trackers.csv_table import read_csv_table

    table = read_csv_table(path)
    return dict(zip(table.texts("id"), table.texts(QUALITY_COLUMN)))


def gaipat_contact_figures(folder: Path) -> dict:
    """GAIPAT's figures over every participant, and (with the dataset's participants.csv)
    without those whose calibration had severe issues, as the dataset asks results to be
    reported both ways."""
    episodes = read_gaipat(folder)
    persons = [e.participant for e in episodes]
    _log.info("GAIPAT: %d recordings of %d participants, %d grasps", len(episodes),
              len(set(persons)), sum(e.num_events for e in episodes))
    figures = contact_figures(episodes, persons)
    figures["source"] = str(folder)
    quality = participant_quality(folder)
    if quality:
        keep = [k for k, p in enumerate(persons) if quality.get(p) != SEVERE]
        without = contact_figures([episodes[k] for k in keep], [persons[k] for k in keep])
        figures["without_severe_issues"] = {k: without[k] for k in ("persons", "events",
                                                                     "share", "lead_s",
                                                                     "pooled")}
    return figures
