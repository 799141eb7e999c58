"""Holds the arm still until the person at the joystick first moves it."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, Context, DiscreteValues, LeafSystem


def engaged(was_engaged: bool, V_user: np.ndarray) -> bool:
    """Latched: true from the first tick on which the user's twist is finite and not zero."""
    V_user = np.asarray(V_user, dtype=float)
    return bool(was_engaged or (np.all(np.isfinite(V_user)) and np.any(V_user != 0.0)))


class AssistanceGate(LeafSystem):
    """Passes the shared command on only once the user has given an input.

    Shared autonomy assists toward every goal at once, so with no input at all it still moves the
    hand (toward the objects, by the belief's prior). A simulated user starts with their reaction
    time, but a person at the Meshcat page may not have opened it yet, and a simulated user with
    a decision time looks the objects over first; this gate keeps the arm still until their
    first deflection, then stays open for the rest of the trial.

    .. pydrake_system::

        name: AssistanceGate
        input_ports:
        - V_WE_user
        - V_WE_command
        output_ports:
        - V_WE_gated
        - engaged

    ``V_WE_user`` and ``V_WE_command`` are twists [ω, v] (6); ``V_WE_gated`` is zero until the
    latch closes, then ``V_WE_command``; ``engaged`` (1) is the latch, updated every ``period``.
    """

    def __init__(self, period: float):
        super().__init__()
        self._user = self.DeclareVectorInputPort("V_WE_user", 6)
        self._command = self.DeclareVectorInputPort("V_WE_command", 6)
        self._engaged = self.DeclareDiscreteState(1)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self.DeclareVectorOutputPort("V_WE_gated", 6, self._calc_gated,
                                     prerequisites_of_calc={self.xd_ticket(),
                                                            self._command.ticket()})
        self.DeclareStateOutputPort("engaged", self._engaged)

    def _update(self, context: Context, state: DiscreteValues) -> None:
        was = context.get_discrete_state(self._engaged).value()[0] > 0.5
        state.set_value(self._engaged, [float(engaged(was, self._user.Eval(context)))])

    def _calc_gated(self, context: Context, output: BasicVector) -> None:
        if context.get_discrete_state(self._engaged).value()[0] > 0.5:
            output.SetFromVector(self._command.Eval(context))
        else:
            output.SetZero()
