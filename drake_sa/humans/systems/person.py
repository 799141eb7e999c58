"""The person at the joystick in a trial's diagram: :func:`add_person` wires them from their
typed config (``user:``), as the other domains' adders wire theirs."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np
from pydrake.geometry import Meshcat
from pydrake.systems.framework import DiagramBuilder, LeafSystem, OutputPort

from drake_sa.autonomy.goal_policy import TargetSet
from drake_sa.errors import ScenarioError
from drake_sa.humans.systems.joystick_input import JoystickInput
from drake_sa.humans.systems.joystick_user_model import JoystickUserModel
from drake_sa.humans.systems.meshcat_joystick import MeshcatJoystick
from drake_sa.humans.systems.trial_clock import TrialClock
from drake_sa.humans.user_config import UserConfig, UserKind


@dataclasses.dataclass
class Person:
    """What :func:`add_person` added: the user (a simulated one, or a person's keys), the
    joystick's twist command, the simulated user's current goal (None for a person: theirs is
    their own) and, for a person, the trial's clock."""

    user: LeafSystem
    user_twist: OutputPort
    goal: OutputPort | None
    clock: TrialClock | None

    @property
    def is_a_person(self) -> bool:
        return self.clock is not None


def add_person(builder: DiagramBuilder, config: UserConfig, X_WE: OutputPort,
               targets: TargetSet, goal_names: Sequence[str], true_goal: int,
               scaling: np.ndarray, period: float, seed: int, duration: float,
               meshcat: Meshcat | None = None, input_wait_s: float = 0.0) -> Person:
    """Adds the user and the joystick their deflections go through (systems ``user`` and
    ``joystick``; with a person at Meshcat also ``clock``, their time limit from their first
    input or ``input_wait_s`` without one). A simulated user watches the hand (``X_WE``) and
    pushes toward ``goal_names[true_goal]``'s grasps among ``targets``."""
    if config.kind == UserKind.MESHCAT:
        if meshcat is None:
            raise ScenarioError("user.kind: a Meshcat user needs Meshcat (drop --no-meshcat)")
        user = builder.AddNamedSystem("user", MeshcatJoystick(meshcat, period))
    else:
        user = builder.AddNamedSystem("user", JoystickUserModel(
            targets.p_WT, targets.R_WT, config, scripted=config.kind == UserKind.SCRIPTED,
            goal_of_target=targets.goal_of_target, true_goal=true_goal,
            goal_names=list(goal_names), period=period, scaling=scaling, seed=seed))
    joystick = builder.AddNamedSystem("joystick", JoystickInput(scaling, period))
    if user.num_input_ports():  # a simulated user watches the hand; a person watches Meshcat
        builder.Connect(X_WE, user.GetInputPort("X_WE"))
    builder.Connect(user.GetOutputPort("deflection"), joystick.GetInputPort("deflection"))
    user_twist = joystick.GetOutputPort("V_WE_user")
    clock = None
    if config.kind == UserKind.MESHCAT:
        clock = builder.AddNamedSystem("clock", TrialClock(duration, period, input_wait_s,
                                                           meshcat))
        builder.Connect(user_twist, clock.GetInputPort("V_WE_user"))
    goal = user.GetOutputPort("goal") if user.HasOutputPort("goal") else None
    return Person(user, user_twist, goal, clock)
