"""The assistance policies: how the belief and the per-goal actions become one twist (numpy).

Twists are [ω, v] (see :mod:`drake_sa.common.rotations`). Every policy's output is finally clipped to
the joystick scaling per axis, so assistance never commands the arm faster than the user could.
"""

from __future__ import annotations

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
