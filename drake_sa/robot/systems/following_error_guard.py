"""Re-seeds differential IK from the measured arm when the arm falls behind its command."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, Context, DiscreteValues, LeafSystem


def following_error_exceeded(q_commanded: np.ndarray, q_measured: np.ndarray,
                             max_error: float) -> bool:
    """True when any joint's commanded position is more than ``max_error`` [rad] from where the
    joint is (NaN counts as exceeded)."""
    return not bool(np.all(np.abs(np.asarray(q_commanded) - np.asarray(q_measured)) <= max_error))


def restart_configuration(q_commanded: np.ndarray, q_measured: np.ndarray, lower: np.ndarray,
                          upper: np.ndarray, held: np.ndarray) -> np.ndarray:
    """Where differential IK starts again: the measured joints, inside the limits it keeps
    (contact can push a joint a little past them, and a start outside would leave its QP with
    no solution), and the joints it holds (``held``) where it holds them."""
    return np.where(held, q_commanded, np.clip(q_measured, lower, upper))


class FollowingErrorGuard(LeafSystem):
    """Tells differential IK to integrate from the measured configuration when the arm lags.

    Differential IK integrates its own commanded configuration, so that the servo's ordinary lag
    does not feed back into the command. When the arm is held back (pressed against the table
    or an object) that command runs on without it, and once the arm slips free the servo snaps it
    toward a configuration the user left long ago, many times faster than the joints' limits.
    Kinova's controller faults on a large following error; this guard instead starts the
    integration again from where the arm is, as soon as any joint lags more than
    ``max_error``.

    .. pydrake_system::

        name: FollowingErrorGuard
        input_ports:
        - q_commanded
        - robot_state
        output_ports:
        - use_robot_state
        - restart_state
        - resets

    ``q_commanded`` (n) is differential IK's configuration, ``robot_state`` (2n) the arm's
    measured [q, v]; ``use_robot_state`` (bool) and ``restart_state`` (2n) feed the integrator's
    inputs ``use_robot_state`` and ``robot_state``: False until the error exceeds
    ``max_error``, then the configuration to start from (:func:`restart_configuration`, at zero
    velocity). ``resets`` (1) counts the control periods at which it was True (sampled every
    ``period`` from t = 0; 0 before the first sample).
    """

    def __init__(self, max_error: float, period: float, lower: np.ndarray, upper: np.ndarray,
                 held: np.ndarray):
        """
        Args:
            max_error: the largest following error tolerated on any joint [rad].
            period: the control period [s], at which ``resets`` counts.
            lower, upper: (n,) the joint limits differential IK keeps.
            held: (n,) bool, the joints differential IK holds still (the fingers).
        """
        super().__init__()
        if not 0 < max_error < np.inf:
            raise ValueError(f"FollowingErrorGuard: max_error must be positive, got {max_error}")
        self._lower, self._upper = np.asarray(lower, float), np.asarray(upper, float)
        self._held = np.asarray(held, bool)
        self._n, self._max_error = self._lower.size, float(max_error)
        self._q_commanded_input = self.DeclareVectorInputPort("q_commanded", self._n)
        self._robot_state_input = self.DeclareVectorInputPort("robot_state", 2 * self._n)
        self.DeclareAbstractOutputPort("use_robot_state", lambda: AbstractValue.Make(False),
                                       self._calc_use_robot_state)
        self.DeclareVectorOutputPort("restart_state", 2 * self._n, self._calc_restart_state)
        self._resets = self.DeclareDiscreteState(1)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._count)
        self.DeclareStateOutputPort("resets", self._resets)

    def _exceeded(self, context: Context) -> bool:
        q = self._robot_state_input.Eval(context)[:self._n]
        return following_error_exceeded(self._q_commanded_input.Eval(context), q, self._max_error)

    def _calc_use_robot_state(self, context: Context, output: AbstractValue) -> None:
        output.set_value(self._exceeded(context))

    def _calc_restart_state(self, context: Context, output: BasicVector) -> None:
        q = restart_configuration(self._q_commanded_input.Eval(context),
                                  self._robot_state_input.Eval(context)[:self._n], self._lower,
                                  self._upper, self._held)
        output.SetFromVector(np.concatenate([q, np.zeros(self._n)]))

    def _count(self, context: Context, state: DiscreteValues) -> None:
        if self._exceeded(context):
            state.set_value(self._resets, context.get_discrete_state(self._resets).value() + 1.0)
