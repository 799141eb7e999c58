"""The simulated eyes' state: one flat vector, as a LeafSystem keeps it, and what steps it.

:class:`GazeState` packs to and from the discrete state vector; :class:`GazeContext` is what the
rest of the diagram tells the eyes each step (the user's goal, its first input, the hand's time to
arrival). The process that advances the state is :mod:`drake_sa.humans.eyes`.
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import numpy as np

from drake_sa.humans.eye_params import GazeLabel


class GazeState(NamedTuple):
    """The eyes at time ``t``, an immutable record (a NamedTuple: cheap to copy with
    ``_replace``). :meth:`to_vector` / :meth:`from_vector` give the flat float layout
    (:data:`STATE_SIZE` values, in the order of the fields, tuples expanded) that a LeafSystem
    keeps as discrete state; every int is exact in a float, end times may be inf.

    A fixation target is (``kind``, ``index``, ``offset``, ``u``): ``kind`` a :class:`GazeLabel`
    0–4; ``index`` the object for GOAL / OTHER_OBJECT (−1 otherwise); ``offset`` three standard
    normals, scaled by the spread parameters into the landing offset [m] for objects, the gripper
    and the arm; ``u`` three uniforms in [0, 1): the table point (u0, u1 over the table region)
    and the arm point (u2 picks one of the arm points). The ``prev_*`` fields are the previous
    fixation's target, where its saccade starts.
    """

    t: float
    goal: int
    num_objects: int
    no_goal_trial: bool
    bias_x: float  # tracker offset [rad], rotation about the head's x axis (vertical error)
    bias_y: float  # about the head's y axis (horizontal error)
    fixation_index: int  # k: the current fixation is the k-th since t0 (from 0)
    # What a free fixation's goal probability is set from (eyes.py, "What goal_fixation_share
    # means"): the fixations seen in the frames up to t, counted as the trial's counter counts
    # them (runs of one target label, blinks bridged); how many of them were on the goal, each
    # free one counted as its goal probability (1 if forced); the current fixation's such
    # weight; and the label of the last frame that was not a blink (−1: none yet).
    fixations_seen: int
    expected_goal_fixations: float
    current_goal_expectation: float
    last_label: int
    kind: int
    index: int
    offset: tuple[float, float, float]
    u: tuple[float, float, float]
    prev_kind: int
    prev_index: int
    prev_offset: tuple[float, float, float]
    prev_u: tuple[float, float, float]
    saccade_start: float  # the fixation's saccade starts here ...
    saccade_end: float    # ... and the fixation proper (the eyes on the target) here
    fixation_end: float   # inf while the grasp lead holds the goal
    forced: int           # a Forced
    glance_done: bool
    in_saccade: bool      # at t
    blink_index: int      # j: the current or next blink
    blink_start: float
    blink_end: float
    blinking: bool        # at t

    @property
    def fixation_start(self) -> float:
        """When the eyes landed on the current target (the end of its saccade)."""
        return self.saccade_end

    def label(self) -> GazeLabel:
        """BLINK, else SACCADE, else the fixation target."""
        if self.blinking:
            return GazeLabel.BLINK
        if self.in_saccade:
            return GazeLabel.SACCADE
        return GazeLabel(self.kind)

    def to_vector(self) -> np.ndarray:
        out = []
        for value in self:
            out.extend(value if isinstance(value, tuple) else (value,))
        return np.array(out, dtype=float)

    @classmethod
    def from_vector(cls, vector: np.ndarray) -> GazeState:
        vector = np.asarray(vector, dtype=float)
        if vector.shape != (STATE_SIZE,):
            raise ValueError(f"GazeState: expected {STATE_SIZE} values, got {vector.shape}")
        values, i = [], 0
        for name in cls._fields:
            if name in _TRIPLES:
                values.append(tuple(float(x) for x in vector[i:i + 3]))
                i += 3
                continue
            value = float(vector[i])
            values.append(bool(value) if name in _BOOLS else int(value) if name in _INTS
                          else value)
            i += 1
        return cls(*values)


_TRIPLES = frozenset({"offset", "u", "prev_offset", "prev_u"})
_BOOLS = frozenset({"no_goal_trial", "glance_done", "in_saccade", "blinking"})
_INTS = frozenset({"goal", "num_objects", "fixation_index", "fixations_seen", "last_label",
                   "kind", "index", "prev_kind", "prev_index", "forced", "blink_index"})
#: Length of :meth:`GazeState.to_vector`.
STATE_SIZE = sum(3 if name in _TRIPLES else 1 for name in GazeState._fields)


@dataclasses.dataclass(frozen=True)
class GazeContext:
    """What the eyes react to at a step.

    Attributes:
        goal: the user's current goal (object index).
        first_input_time: when the user's first joystick input happens [s] (planned: the
            simulated user's start is known in advance), or None = unknown, in which case the
            glance happens at once.
        time_to_arrival: the estimated time [s] until the hand reaches the goal (inf = not
            approaching; :meth:`from_targets`).
        arrived: the hand has reached the goal.
    """

    goal: int
    first_input_time: float | None = None
    time_to_arrival: float = math.inf
    arrived: bool = False

    @classmethod
    def from_targets(cls, goal: int, distances: np.ndarray, angles: np.ndarray, speed: float,
                     angular_speed: float, first_input_time: float | None = None,
                     arrival_distance: float = 0.0, arrival_angle: float = math.pi
                     ) -> GazeContext:
        """The context of a hand approaching the goal's targets (:func:`time_to_arrival`)."""
        tta, arrived = time_to_arrival(distances, angles, speed, angular_speed,
                                       arrival_distance, arrival_angle)
        return cls(goal, first_input_time, tta, arrived)


def time_to_arrival(distances: np.ndarray, angles: np.ndarray, speed: float,
                    angular_speed: float, arrival_distance: float = 0.0,
                    arrival_angle: float = math.pi) -> tuple[float, bool]:
    """The time [s] the hand needs to arrive at the nearest of a goal's grasp targets, and
    whether it has arrived.

    Per target (arrays (T,)): the hand's distance d [m] and angle θ [rad] to it. The hand has
    arrived at the target when d ≤ ``arrival_distance`` and θ ≤ ``arrival_angle`` (the trial's
    success test; the default angle π ignores orientation). Otherwise it needs to translate
    d − arrival_distance at ``speed`` [m/s] and to turn θ − arrival_angle at ``angular_speed``
    [rad/s] (a part already within its tolerance needs no time; one with a speed ≤ 0, not yet
    known, needs inf), one after the other, as on a modal joystick that translates and turns in
    different modes: the target's time is the sum. The estimate is the smallest over the targets
    (0 and arrived if any target is reached).
    """
    d = np.atleast_1d(np.asarray(distances, dtype=float))
    theta = np.atleast_1d(np.asarray(angles, dtype=float))
    if d.size == 0:
        return math.inf, False

    def part(remaining: np.ndarray, rate: float) -> np.ndarray:
        return np.where(remaining <= 0.0, 0.0,
                        remaining / rate if rate > 0.0 else math.inf)

    times = part(d - arrival_distance, speed) + part(theta - arrival_angle, angular_speed)
    arrived = bool(np.any((d <= arrival_distance) & (theta <= arrival_angle)))
    return (0.0 if arrived else float(np.min(times))), arrived


def hand_speeds(p_before: np.ndarray, R_before: np.ndarray, p: np.ndarray, R: np.ndarray,
                dt: float) -> tuple[float, float]:
    """The hand's speed [m/s] and angular speed [rad/s] between two poses ``dt`` apart: the
    distance between the positions and the angle of the rotation R_beforeᵀ·R, over dt."""
    R_rel = np.asarray(R_before, dtype=float).reshape(3, 3).T @ np.asarray(R, dtype=float)
    angle = math.acos(min(max(0.5 * (float(np.trace(R_rel)) - 1.0), -1.0), 1.0))
    distance = float(np.linalg.norm(np.asarray(p, dtype=float) - np.asarray(p_before,
                                                                             dtype=float)))
    return distance / dt, angle / dt
