"""The robot's belief over the user's goal, from their joystick input and other evidence."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, Context, DiscreteValues, LeafSystem

from drake_sa.autonomy.belief import (
    cap_and_floor,
    fuse_log_linear,
    maxent_update,
    switch_hazard,
    uniform_log,
)
from drake_sa.autonomy.goal_policy import GoalEvaluation


class GoalBeliefEstimator(LeafSystem):
    """MaxEnt-IOC goal prediction (Javdani et al. 2015), fused with optional extra evidence.

    Every ``period`` the joystick belief takes one step of log b_g ← log b_g − β·(Q_g(x, u) −
    V_g(x))·(Δt/Δt_la) (or, without a living reward, Q_g(x, 0) in place of V_g), then an optional
    goal-switch hazard, the reference's cap and a floor. The ``belief`` output fuses that state
    with each extra ``log_likelihood_<name>`` input (a per-goal log distribution, e.g. from
    gaze) as Σ_i w_i log p_i, capped and floored the same way; with no extra inputs it is the
    joystick belief. The belief starts uniform. ``goal_evaluation`` is the
    :class:`~drake_sa.autonomy.systems.goal_evaluator.GoalEvaluator`'s output at the user's twist.

    .. pydrake_system::

        name: GoalBeliefEstimator
        input_ports:
        - goal_evaluation
        - log_likelihood_<name> (one per extra evidence stream, optional)
        output_ports:
        - belief
        - log_belief
        - joystick_belief
    """

    def __init__(self, num_goals: int, period: float, *, beta: float = 1.0,
                 cap: float = 0.99, floor: float = 1e-3, hazard_rate: float = 0.0,
                 living_reward: bool = True, dt_la: float = 0.1,
                 evidence: dict[str, float] | None = None, joystick_weight: float = 1.0):
        super().__init__()
        self._period, self._dt_la = period, dt_la
        self._beta, self._cap, self._floor = beta, cap, floor
        self._hazard_rate, self._living_reward = hazard_rate, living_reward
        G = num_goals
        self._goal_evaluation_input = self.DeclareAbstractInputPort(
            "goal_evaluation", AbstractValue.Make(GoalEvaluation(
            *[np.zeros(G)] * 3, np.zeros((G, 6)))))
        evidence = evidence or {}
        self._evidence_ports = [self.DeclareVectorInputPort(f"log_likelihood_{name}", G)
                                for name in evidence]
        self._weights = np.array([joystick_weight, *evidence.values()])
        self._log_b = self.DeclareDiscreteState(uniform_log(G))
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self.DeclareVectorOutputPort("belief", G, self._calc_belief)
        self.DeclareVectorOutputPort("log_belief", G, self._calc_log_belief)
        self.DeclareVectorOutputPort(
            "joystick_belief", G,
            lambda context, out: out.SetFromVector(np.exp(context.get_discrete_state(0).value())))

    def _update(self, context: Context, state: DiscreteValues) -> None:
        goals = self._goal_evaluation_input.Eval(context)
        baseline = goals.V if self._living_reward else goals.Q_idle
        log_b = maxent_update(context.get_discrete_state(0).value(), goals.Q, baseline,
                              self._period, self._dt_la, self._beta)
        b = switch_hazard(np.exp(log_b), self._hazard_rate, self._period)
        state.set_value(0, np.log(cap_and_floor(b, self._cap, floor=self._floor)))

    def _fused(self, context: Context) -> np.ndarray:
        log_ps = [context.get_discrete_state(0).value()]
        log_ps += [port.Eval(context) for port in self._evidence_ports]
        if len(log_ps) == 1:
            return np.exp(log_ps[0])
        fused = np.exp(fuse_log_linear(np.array(log_ps), self._weights))
        return cap_and_floor(fused, self._cap, floor=self._floor)

    def _calc_belief(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._fused(context))

    def _calc_log_belief(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(np.log(self._fused(context)))
