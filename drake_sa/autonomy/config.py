"""The robot's side of shared autonomy: its typed configs (a scenario's ``controller:`` and
``belief:`` blocks), the command pipeline and the goal predictor.
"""

# No `from __future__ import annotations` here: Drake's YAML loader reads the field types.
import dataclasses
import typing


@dataclasses.dataclass
class ControllerConfig:
    """The command pipeline from joystick to differential IK, and the assistance."""

    #: Period of the joystick, the assistance and the differential IK [s] (the reference: 40 Hz).
    control_period: float = 0.025
    #: Joystick scaling: full deflection commands this speed per axis (the reference's).
    max_linear_speed: float = 0.2
    max_angular_speed: float = 0.4
    #: None: the reference's u + Σ b·a. A number α: the blend (1 − α)·u + α·Σ b·a.
    alpha: typing.Optional[float] = None
    #: Rescale the command to the user's speed, with that variant's Huber constants (§2.5).
    fix_magnitude: bool = False
    #: The assistance yields to a sustained opposing push (within 0.8 s; the timing is
    #: drake_sa.autonomy.assistance.OverrideParams). False: it never yields, as the reference.
    override: bool = True
    #: How a goal's targets combine: "min" (the reference) or "softmin" (log-sum-exp).
    aggregate: str = "min"
    #: The softmin's temperature, in cost units (1 is about 40 cm of hand travel).
    softmin_temperature: float = 1.0


@dataclasses.dataclass
class BeliefConfig:
    """The goal predictor (MaxEnt inverse optimal control; docs/model.md)."""

    #: Rationality of the MaxEnt-IOC user model, per look-ahead of evidence. The reference has
    #: β = 1 but applies a full 0.1 s look-ahead of evidence at every 40 Hz tick; our update is
    #: scaled by Δt/Δt_la to be rate independent, so β = 0.1/0.025 = 4 gives the reference's
    #: evidence per second.
    beta: float = 4.0
    #: The reference caps the top probability here...
    cap: float = 0.99
    #: ...and we keep every goal at least this likely (our choice), so a change of mind can
    #: still be noticed.
    floor: float = 1e-3
    #: Rate [1/s] at which the belief relaxes toward uniform (0: none), a goal-switch hazard.
    hazard_rate: float = 0.0
    #: False: the "no living reward" variant, under which an idle user moves no probability.
    living_reward: bool = True
