"""The study's conditions (who commands the arm) and the kinds of user (no Drake needed)."""

from __future__ import annotations

from drake_sa.autonomy.assistance import AssistancePolicy
from drake_sa.common.modes import Mode
from drake_sa.humans.user_config import USER_KINDS, UserKind


class Condition(Mode):
    """Who commands the arm in a trial."""

    #: The user alone.
    TELEOP = "teleop"
    #: Shared autonomy: the joystick belief and QMDP assistance.
    SHARED = "shared"
    #: The paper's system: the joystick and gaze belief and QMDP assistance.
    SHARED_GAZE = "shared_gaze"
    #: The gaze belief alone and QMDP assistance.
    GAZE_ONLY = "gaze_only"
    #: Predict-then-act: full assistance toward the top goal once it leads by 0.4.
    BLEND = "blend"
    #: Full autonomy toward the true goal (the physical limit).
    ORACLE = "oracle"

    @property
    def uses_gaze(self) -> bool:
        return self in (Condition.SHARED_GAZE, Condition.GAZE_ONLY)

    @property
    def policy(self) -> AssistancePolicy | None:
        """The assistance policy; None for teleoperation."""
        return _POLICY.get(self)


_POLICY = {Condition.SHARED: AssistancePolicy.QMDP, Condition.SHARED_GAZE: AssistancePolicy.QMDP,
           Condition.GAZE_ONLY: AssistancePolicy.QMDP,
           Condition.BLEND: AssistancePolicy.PREDICT_THEN_ACT,
           Condition.ORACLE: AssistancePolicy.ORACLE}

CONDITIONS = Condition.names()
GAZE_CONDITIONS = tuple(c.value for c in Condition if c.uses_gaze)
#: The paper's three conditions, the study's default.
PAPER_CONDITIONS = ("teleop", "shared", "shared_gaze")
#: The condition every other is compared with, pair by pair.
REFERENCE_CONDITION = "shared"




class GazeSourceKind(Mode):
    """Where a gaze condition's gaze comes from."""

    #: The simulated user's eyes on a simulated head, through a rendered or projected camera.
    SIMULATED = "simulated"
    #: A Pupil Core recording stands in for the head: its world video and gaze.
    RECORDING = "recording"
    #: A live tracker (Pupil Capture's network API) gives the gaze, in the world camera's image.
    LIVE = "live"

__all__ = ["Condition", "CONDITIONS", "GAZE_CONDITIONS", "PAPER_CONDITIONS",
           "REFERENCE_CONDITION", "UserKind", "USER_KINDS", "GazeSourceKind"]
