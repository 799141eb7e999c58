"""The assistance policies: how the belief and the per-goal actions become one twist (numpy).

Twists are [ω, v] (see :mod:`drake_sa.common.rotations`). Every policy's output is finally clipped to
the joystick scaling per axis, so assistance never commands the arm faster than the user could.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from drake_sa.common.modes import Mode


class AssistancePolicy(Mode):
    """How the assistance controller turns the belief into a command."""

    #: The reference's u + Σ_g b_g a_g (or its α-blend).
    QMDP = "qmdp"
    #: Full assistance toward the top goal once it leads by PREDICT_THEN_ACT_MARGIN, else none.
    PREDICT_THEN_ACT = "predict_then_act"
    #: Full autonomy toward the true goal.
    ORACLE = "oracle"

#: Predict-then-act assists only once the top goal leads the second by this much (Fagg et al. 2004; the reference's "blend").
PREDICT_THEN_ACT_MARGIN = 0.4


def qmdp_assistance(belief: np.ndarray, actions: np.ndarray) -> np.ndarray:
    """Hindsight-optimisation / QMDP assistance Σ_g b_g a_g, shape (6,)."""
    return np.asarray(belief) @ np.asarray(actions)


def combine(user_twist: np.ndarray, assistance: np.ndarray, alpha: float | None) -> np.ndarray:
    """The reference's u + a (``alpha`` None), or the α-blend (1 − α)·u + α·a."""
    if alpha is None:
        return user_twist + assistance
    return (1.0 - alpha) * user_twist + alpha * assistance


def match_user_speed(twist: np.ndarray, user_twist: np.ndarray) -> np.ndarray:
    """The fix-magnitude variant: rescale the rotation and the translation to the user's speeds."""
    out = np.zeros(6)
    for part in (slice(0, 3), slice(3, 6)):
        norm = np.linalg.norm(twist[part])
        if norm > 0.0:
            out[part] = twist[part] * (np.linalg.norm(user_twist[part]) / norm)
    return out


def predict_then_act_belief(belief: np.ndarray,
                            margin: float = PREDICT_THEN_ACT_MARGIN) -> np.ndarray:
    """The belief predict-then-act acts on: one-hot on the top goal when it leads the second by
    more than ``margin``, else all zeros (pure teleoperation)."""
    belief = np.asarray(belief, dtype=float)
    order = np.argsort(belief)[::-1]
    lead = belief[order[0]] - (belief[order[1]] if belief.size > 1 else 0.0)
    out = np.zeros_like(belief)
    if lead > margin:
        out[order[0]] = 1.0
    return out


def clip_to_scaling(twist: np.ndarray, scaling: np.ndarray) -> np.ndarray:
    """Each axis clipped to the joystick's full-deflection speed."""
    return np.clip(twist, -scaling, scaling)


# --- The user's override ---------------------------------------------------------------------
#
# A belief that has settled on the wrong goal makes the assistance pull toward it, and near that
# goal the pull can cancel the user's push (the hand then hovers between the two; the harmonic
# scenario's seed 5 did so for 25 s). A person expects shared control to give way when they keep
# pushing against it, so the assistance yields to a sustained opposing command.


@dataclasses.dataclass(frozen=True)
class OverrideParams:
    """When the assistance yields to the user (our choices, for "within about a second").

    The override clock s [s] runs up while the user's push is opposed, back down while the user
    pushes and the assistance goes along, and holds while the user is idle: an assistance the
    user has pushed away does not take the arm back in the pause of a mode switch or a rest;
    the assistance keeps the share :func:`assistance_share` of its effect: all of it until
    ``onset_s`` of opposition (a brief correction or a mode switch is no override), none from
    ``full_s`` on.
    """

    #: Opposition shorter than this leaves the assistance alone: about a corrective
    #: sub-movement's length (0.2-0.4 s).
    onset_s: float = 0.3
    #: By this much sustained opposition the assistance has yielded entirely.
    full_s: float = 0.8
    #: The clock runs back at this rate [s/s] while a push is not opposed, so the
    #: assistance returns over (full_s − onset_s)/rate = 1 s and a 0.1 s mode switch in the middle
    #: of a struggle does not hand the arm back.
    release_rate: float = 0.5
    #: A push is opposed when the command keeps less than this share of it (along the push).
    kept_below: float = 0.5
    #: The push the opposition is judged against is the user's latest on every axis, each held
    #: this long [s] after the user lets go of it: a modal joystick reaches two or three axes at
    #: a time, and a push on one mode's axes must not leave the assistance free to undo, on the
    #: others, what the user did in the mode before. Ours: the length of a mode's push and the
    #: switch after it (1-2 s).
    push_hold_s: float = 2.0

    def __post_init__(self) -> None:
        if not 0.0 <= self.onset_s < self.full_s:
            raise ValueError(f"need 0 <= onset_s < full_s, got {self.onset_s}, {self.full_s}")
        if not self.release_rate > 0.0:
            raise ValueError(f"release_rate must be positive, got {self.release_rate}")
        if not self.push_hold_s >= 0.0:
            raise ValueError(f"push_hold_s must be >= 0, got {self.push_hold_s}")


def kept_share(user_twist: np.ndarray, command: np.ndarray, scaling: np.ndarray) -> float:
    """How much of the user's push the command keeps, measured along the push:
    (c·u)/(u·u) in joystick units (each axis over its full-deflection speed), so 1 is the push
    untouched, 0 cancelled and below 0 reversed; NaN without a push."""
    u = np.asarray(user_twist, dtype=float) / scaling
    uu = float(u @ u)
    if not uu > 1e-12:
        return float("nan")
    return float((np.asarray(command, dtype=float) / scaling) @ u / uu)


def held_push(push: np.ndarray, age: np.ndarray, user_twist: np.ndarray, dt: float,
              hold_s: float) -> tuple[np.ndarray, np.ndarray]:
    """The user's latest push on each axis (6,) and how long ago it was let go [s] (6,), after
    one step of dt: an axis pushed now takes the push and age 0; another ages by dt and is
    dropped (0) once older than ``hold_s``."""
    user_twist = np.asarray(user_twist, dtype=float)
    pushed = user_twist != 0.0
    age = np.where(pushed, 0.0, np.asarray(age, dtype=float) + dt)
    push = np.where(pushed, user_twist, np.where(age <= hold_s, push, 0.0))
    return push, age


def override_clock(clock: float, opposed: bool | None, dt: float,
                   params: OverrideParams) -> float:
    """One step of the override clock: up by dt while opposed, down by release_rate·dt while
    a push is not opposed, unchanged without a push (``opposed`` None); within [0, full_s]."""
    if opposed is None:
        return float(clock)
    step = dt if opposed else -params.release_rate * dt
    return float(np.clip(clock + step, 0.0, params.full_s))


def assistance_share(clock: float, params: OverrideParams | None) -> float:
    """The share of its effect the assistance keeps at override clock ``clock``: 1 until onset_s,
    falling linearly to 0 at full_s (always 1 without override params)."""
    if params is None:
        return 1.0
    return float(np.clip((params.full_s - clock) / (params.full_s - params.onset_s), 0.0, 1.0))
