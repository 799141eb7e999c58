"""The single gate through which a user's joystick deflections become twists."""

from __future__ import annotations

import logging

import numpy as np
from pydrake.systems.framework import Context, DiscreteValues, LeafSystem

from drake_sa.humans.joystick import deflection_to_twist, is_valid_deflection

_log = logging.getLogger(__name__)


class JoystickInput(LeafSystem):
    """Samples the joystick every control period, rejects bad values, and scales to a twist.

    A deflection with a NaN or infinite axis, or one outside [-1, 1], is replaced by zero (the
    arm holds still), counted, and reported once in the log: bad data from a device must never
    reach the plant.

    .. pydrake_system::

        name: JoystickInput
        input_ports:
        - deflection
        output_ports:
        - V_WE_user
        - rejected_count

    ``deflection`` is [ω, v] order in [-1, 1]; ``V_WE_user`` is the user's commanded twist
    (zero until the first sample); ``rejected_count`` counts the rejected samples.
    """

    def __init__(self, scaling: np.ndarray, period: float):
        super().__init__()
        self._scaling = np.asarray(scaling, dtype=float)
        self._warned = False
        self._deflection_input = self.DeclareVectorInputPort("deflection", 6)
        twist = self.DeclareDiscreteState(6)
        rejected = self.DeclareDiscreteState(1)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._sample)
        self.DeclareStateOutputPort("V_WE_user", twist)
        self.DeclareStateOutputPort("rejected_count", rejected)

    def _sample(self, context: Context, state: DiscreteValues) -> None:
        deflection = self._deflection_input.Eval(context)
        if is_valid_deflection(deflection):
            state.set_value(0, deflection_to_twist(deflection, self._scaling))
            return
        state.set_value(0, np.zeros(6))
        state.set_value(1, context.get_discrete_state(1).value() + 1)
        if not self._warned:
            self._warned = True
            _log.warning("joystick: rejected a bad deflection %s at t=%.3f s (NaN, infinite or "
                         "outside [-1, 1]); holding zero. Further rejections are only counted.",
                         np.array2string(np.asarray(deflection), precision=3), context.get_time())
