"""Where the eyes are just before the hand reaches its target: one scorer for real and simulated gaze.

Real people look at what they are about to grasp shortly before the hand gets there (Land &
Hayhoe 2001). The simulated eyes are built to do so (:mod:`drake_sa.humans.eyes`); this module
measures it the same way on both, so that the numbers can be put side by side: GAIPAT's
recordings (:mod:`drake_sa.trackers.gaipat`, gaze and Lego blocks in cm on the table plane)
and the simulated trials, whose gaze rays are cut with the table plane
(:func:`table_plane_points`, :func:`table_episode`). Both become
:class:`~drake_sa.trackers.episodes.Episode` objects in cm with object outlines, and
:func:`episode_contact_gaze` scores every event of either with the one pure function
:func:`contact_gaze`.

The rules (the constants below):

* A *contact* is an event of the episode: the time the hand reaches (GAIPAT: grasps) the
  event's object, the *target*.
* A gaze sample *counts* when its confidence is at least ``MIN_CONFIDENCE`` (Pupil's usual
  threshold; blinks and bad pupil fits drop out). A counting sample without a position on the
  table (GAIPAT: the person looks at the instruction screen) counts as off the target.
* A counting sample is *on the target* when its point on the table plane is within
  ``MARGIN_CM`` of the target's outline (a rectangle; distance 0 inside it). 1.5 cm is about
  1.4° at a seated person's ~63 cm viewing distance, Pupil Core's accuracy in its 3D mode,
  so a fixation on the object's edge still counts; it is a measurement rule, fixed before any
  comparison, not fitted.
* **share** of an event: the share of counting samples in [t_c − ``WINDOW_S``, t_c] that are on
  the target (NaN without counting samples).
* **lead** of an event: how long before the contact gaze last lands on the target. Among the
  counting samples in [t_c − ``LEAD_SEARCH_S``, t_c], a *dwell* is a run of on-target samples,
  two runs joining into one when the off-target samples between them span less than
  ``GAP_S`` (first to last; one sample spans 0), so tracker noise flicking a sample off the
  object does not end a look. The lead is t_c minus the time of the first sample of the last
  dwell; NaN without a dwell. The dwell need not last until the contact: real people often look
  away to where the block goes just before grasping it, and requiring the eyes on the target at
  t_c would drop most of their grasps (``on_at_contact`` says how often they are).

Per event :func:`contact_gaze` returns these; :func:`summarize_by_person` gives each person's
mean share and median lead and their median and quartiles over persons (GAIPAT participants, or
simulated users).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np

from drake_sa.evaluation.statistics import describe
from drake_sa.trackers.episodes import Episode

#: A gaze sample counts from this confidence on.
MIN_CONFIDENCE = 0.6
#: A sample within this distance of the target's outline is on it [cm].
MARGIN_CM = 1.5
#: The share is over the samples of this window before the contact [s].
WINDOW_S = 2.0
#: The lead's dwell is searched for in this window before the contact [s].
LEAD_SEARCH_S = 5.0
#: Off-target runs shorter than this do not end a dwell [s].
GAP_S = 0.1
#: Objects are looked up just before a contact: at the contact the target is in the hand.
LOOKUP_EPS_S = 1e-6


@dataclasses.dataclass(frozen=True)
class ContactGaze:
    """Per event (E,): share of gaze on the target before the contact (NaN: no counting
    sample), lead [s] (NaN: no dwell), whether the last counting sample is on the target, and
    the number of counting samples in the share's window."""

    share: np.ndarray
    lead: np.ndarray
    on_at_contact: np.ndarray
    samples: np.ndarray


def distance_to_rectangle(points: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """Distance (N,) of points (N, 2) to the rectangle with ``corners`` (4, 2) in order around
    it: 0 inside, else to its nearest edge; +inf for a point that is not finite."""
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    corners = np.asarray(corners, dtype=float).reshape(4, 2)
    centre = corners.mean(axis=0)
    a, b = corners[1] - corners[0], corners[3] - corners[0]
    half_a, half_b = 0.5 * np.linalg.norm(a), 0.5 * np.linalg.norm(b)
    r = points - centre
    out_a = np.maximum(np.abs(r @ (a / (2.0 * half_a))) - half_a, 0.0)
    out_b = np.maximum(np.abs(r @ (b / (2.0 * half_b))) - half_b, 0.0)
    d = np.hypot(out_a, out_b)
    return np.where(np.all(np.isfinite(points), axis=1), d, np.inf)


def _last_dwell_start(t: np.ndarray, on: np.ndarray, gap_s: float) -> float:
    """Time of the first sample of the last dwell (module docstring) of samples at t (in order)
    with on-target flags ``on``; NaN without one."""
    hits = np.flatnonzero(on)
    if hits.size == 0:
        return math.nan
    # Between consecutive on-samples i < j, the off-samples i+1..j-1 span t[j-1] - t[i+1].
    i, j = hits[:-1], hits[1:]
    has_off = j > i + 1
    span = np.where(has_off, t[np.maximum(j - 1, 0)] - t[np.minimum(i + 1, t.size - 1)], 0.0)
    breaks = np.flatnonzero(has_off & (span >= gap_s))
    first = hits[breaks[-1] + 1] if breaks.size else hits[0]
    return float(t[first])


def contact_gaze(gaze_t: np.ndarray, gaze_xy: np.ndarray, gaze_counts: np.ndarray,
                 target_corners: np.ndarray, contact_t: np.ndarray,
                 margin: float = MARGIN_CM, window_s: float = WINDOW_S,
                 lead_search_s: float = LEAD_SEARCH_S, gap_s: float = GAP_S) -> ContactGaze:
    """Share of gaze on the target and lead per contact (the module docstring's rules).

    Args:
        gaze_t: (N,) sample times [s], increasing.
        gaze_xy: (N, 2) gaze on the table plane (NaN: none there), in the unit of ``margin``.
        gaze_counts: (N,) whether each sample counts (confident enough).
        target_corners: (E, 4, 2) each contact's target outline, corners in order around it.
        contact_t: (E,) contact times [s].
    """
    gaze_t = np.asarray(gaze_t, dtype=float)
    counts = np.asarray(gaze_counts, dtype=bool)
    t_all, xy_all = gaze_t[counts], np.asarray(gaze_xy, dtype=float).reshape(-1, 2)[counts]
    contact_t = np.atleast_1d(np.asarray(contact_t, dtype=float))
    corners = np.asarray(target_corners, dtype=float).reshape(contact_t.size, 4, 2)
    num = contact_t.size
    share, lead = np.full(num, math.nan), np.full(num, math.nan)
    on_at_contact, samples = np.zeros(num, dtype=bool), np.zeros(num, dtype=np.int64)
    for e, t_c in enumerate(contact_t):
        lo = int(np.searchsorted(t_all, t_c - max(window_s, lead_search_s), side="left"))
        hi = int(np.searchsorted(t_all, t_c, side="right"))
        t, on = t_all[lo:hi], distance_to_rectangle(xy_all[lo:hi], corners[e]) <= margin
        in_window = t >= t_c - window_s
        samples[e] = int(in_window.sum())
        if samples[e]:
            share[e] = float(on[in_window].mean())
        in_search = t >= t_c - lead_search_s
        lead[e] = t_c - _last_dwell_start(t[in_search], on[in_search], gap_s)
        on_at_contact[e] = bool(on.size and on[-1])
    return ContactGaze(share, lead, on_at_contact, samples)


def event_target_corners(episode: Episode) -> np.ndarray:
    """Each event's target outline (E, 4, 2) just before the event (NaN if unknown then)."""
    if episode.object_corners is None:
        raise ValueError(f"episode {episode.name!r} has no object outlines (objects.csv x0..y3)")
    out = np.full((episode.num_events, 4, 2), np.nan)
    for e, (t, g) in enumerate(zip(episode.event_t, episode.event_object)):
        rows = np.flatnonzero(episode.object_index == g)
        k = int(np.searchsorted(episode.object_t[rows], t - LOOKUP_EPS_S, side="right")) - 1
        if k >= 0:
            out[e] = episode.object_corners[rows[k]]
    return out


def episode_contact_gaze(episode: Episode, margin: float = MARGIN_CM,
                         min_confidence: float = MIN_CONFIDENCE) -> ContactGaze:
    """:func:`contact_gaze` of every event of an episode in cm with object outlines."""
    if episode.units != "cm":
        raise ValueError(f"episode {episode.name!r} is in {episode.units!r}; the contact "
                         "scorer's margin is in cm on the table plane")
    counts = np.nan_to_num(episode.gaze_confidence, nan=-1.0) >= min_confidence
    return contact_gaze(episode.gaze_t, episode.gaze_xy, counts, event_target_corners(episode),
                        episode.event_t, margin)


def summarize_by_person(persons: Sequence[str], scores: Sequence[ContactGaze]) -> dict:
    """Per person (one entry of ``persons`` per element of ``scores``): the mean share and the
    median lead over their events; then median, quartiles and mean of those over persons, and
    the pooled figures over all events."""
    by: dict[str, list[ContactGaze]] = {}
    for person, score in zip(persons, scores):
        by.setdefault(person, []).append(score)

    def cat(items: list[ContactGaze], field: str) -> np.ndarray:
        return np.concatenate([getattr(s, field) for s in items]) if items else np.empty(0)

    def finite(v: np.ndarray) -> np.ndarray:
        return v[np.isfinite(v)]

    per_person = {}
    for person, items in sorted(by.items()):
        share, lead = finite(cat(items, "share")), finite(cat(items, "lead"))
        per_person[person] = {
            "events": int(cat(items, "share").size),
            "share": float(share.mean()) if share.size else math.nan,
            "lead_s": float(np.median(lead)) if lead.size else math.nan,
            "events_with_lead": int(lead.size)}
    everything = list(scores)
    share_all, lead_all = cat(everything, "share"), cat(everything, "lead")
    on_all = cat(everything, "on_at_contact")
    return {
        "persons": len(per_person), "events": int(share_all.size),
        "share": describe([p["share"] for p in per_person.values()]),
        "lead_s": describe([p["lead_s"] for p in per_person.values()]),
        "pooled": {"share_mean": float(np.nanmean(share_all)) if finite(share_all).size
                   else math.nan,
                   "lead_s_median": float(np.median(finite(lead_all))) if finite(lead_all).size
                   else math.nan,
                   "events_with_lead": int(finite(lead_all).size),
                   "on_at_contact": float(on_all.mean()) if on_all.size else math.nan},
        "per_person": per_person,
        "rules": {"margin_cm": MARGIN_CM, "window_s": WINDOW_S,
                  "lead_search_s": LEAD_SEARCH_S, "gap_s": GAP_S,
                  "min_confidence": MIN_CONFIDENCE},
    }


# ---------------------------------------------------------------------------------------------
# Simulated gaze onto the table plane
# ---------------------------------------------------------------------------------------------

def table_plane_points(origins_W: np.ndarray, directions_W: np.ndarray) -> np.ndarray:
    """Where gaze rays (N, 3 origins and directions, world frame, z up) meet the table top
    z = 0: (N, 2) in the world's x, y [m]; NaN for a ray that does not point down at it."""
    o = np.asarray(origins_W, dtype=float).reshape(-1, 3)
    d = np.asarray(directions_W, dtype=float).reshape(-1, 3)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = -o[:, 2] / d[:, 2]
    hit = np.isfinite(s) & (d[:, 2] < 0.0) & (s > 0.0)
    return np.where(hit[:, None], o[:, :2] + np.where(hit, s, 0.0)[:, None] * d[:, :2], np.nan)


def top_outline_on_table(top_corners_W: np.ndarray, eye_W: np.ndarray) -> np.ndarray:
    """An object's top face (…, 4, 3 corners at its top height) as seen from ``eye_W`` (3,)
    on the table plane: (…, 4, 2) [m], the central projection from the eye onto z = 0.

    A surface tracker on the table maps a look at a raised top to where the line of sight meets
    the table, behind the object; projected so, the top face is the same rectangle scaled by
    h_eye / (h_eye − h_top) about the eye's foot point, and a gaze ray cut with z = 0
    (:func:`table_plane_points`) falls inside it exactly when it passes through the top face.
    """
    corners = np.asarray(top_corners_W, dtype=float)
    eye = np.asarray(eye_W, dtype=float).reshape(3)
    scale = eye[2] / (eye[2] - corners[..., 2:3])
    return eye[:2] + scale * (corners[..., :2] - eye[:2])


def table_episode(gaze_t: np.ndarray, origins_W: np.ndarray, directions_W: np.ndarray,
                  confidence: np.ndarray, names: Sequence[str], top_corners_W: np.ndarray,
                  goal: int, contact_t: float, name: str = "",
                  metadata: dict[str, str] | None = None) -> Episode:
    """A simulated trial's gaze as an episode in cm on the table plane (the form GAIPAT's
    recordings take): each sample's ray cut with z = 0, each object's top face seen from the
    mean eye position (:func:`top_outline_on_table`, fixed: the objects do not move before the
    contact), one event: ``goal`` at ``contact_t``, every object a candidate. Samples after the
    contact are left out."""
    gaze_t = np.asarray(gaze_t, dtype=float)
    keep = gaze_t <= contact_t
    origins = np.asarray(origins_W, dtype=float).reshape(-1, 3)[keep]
    xy = 100.0 * table_plane_points(origins, np.asarray(directions_W, dtype=float)
                                    .reshape(-1, 3)[keep])
    eye = origins.mean(axis=0) if origins.size else np.array([0.0, 0.0, 1.0])
    outlines = 100.0 * top_outline_on_table(top_corners_W, eye)     # (G, 4, 2) cm
    g = len(names)
    t0 = float(gaze_t[keep][0]) if keep.any() else 0.0
    return Episode(
        gaze_t=gaze_t[keep], gaze_xy=xy,
        gaze_confidence=np.asarray(confidence, dtype=float)[keep], objects=tuple(names),
        object_t=np.full(g, t0), object_index=np.arange(g, dtype=np.int64),
        object_xy=outlines.mean(axis=1), event_t=np.array([float(contact_t)]),
        event_object=np.array([int(goal)], dtype=np.int64),
        event_candidates=(tuple(range(g)),), units="cm", name=name,
        object_corners=outlines, metadata=dict(metadata or {}))


def top_face_corners(kind: str, size: np.ndarray, p_WG: np.ndarray, R_WG: np.ndarray
                     ) -> np.ndarray:
    """The top face (4, 3) of an upright object's main primitive, corners in order around it.

    ``kind``, ``size``, ``p_WG``, ``R_WG`` as :class:`drake_sa.autonomy.grasps.ObjectGeometry`
    holds them: a box's top is its x-y face turned by its yaw; a cylinder's is the square
    around its circle (the episode's outlines are rectangles; the corners add at most 0.41 r).
    """
    size = np.asarray(size, dtype=float)
    p = np.asarray(p_WG, dtype=float).reshape(3)
    if kind == "cylinder":
        half, top, axes = np.array([size[0], size[0]]), p[2] + 0.5 * size[1], np.eye(2)
    elif kind == "box":
        R = np.asarray(R_WG, dtype=float).reshape(3, 3)
        half, top, axes = 0.5 * size[:2], p[2] + 0.5 * size[2], R[:2, :2]
    else:
        raise ValueError(f"unknown primitive kind {kind!r}")
    signs = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])
    xy = p[:2] + (signs * half) @ axes.T
    return np.column_stack([xy, np.full(4, top)])


def pixel_rays(pixels: np.ndarray, K: np.ndarray, X_WC: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
    """Rays (origins (N, 3), unit directions (N, 3), world frame) of gaze points (N, 2) on a
    pinhole camera's image (OpenCV pixels of ``K``) at poses ``X_WC`` (N, 4, 4): the inverse of
    :func:`drake_sa.gaze.systems.gaze_camera.direction_to_pixel`. NaN pixels give NaN rays."""
    uv = np.asarray(pixels, dtype=float).reshape(-1, 2)
    X = np.asarray(X_WC, dtype=float).reshape(-1, 4, 4)
    d_C = np.column_stack([uv, np.ones(len(uv))]) @ np.linalg.inv(np.asarray(K, dtype=float)).T
    d_W = np.einsum("nij,nj->ni", X[:, :3, :3], d_C)
    d_W /= np.linalg.norm(d_W, axis=1, keepdims=True)
    return X[:, :3, 3].copy(), d_W
