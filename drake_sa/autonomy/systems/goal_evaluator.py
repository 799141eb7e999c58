"""Every goal's value, Q-value and assistance action, evaluated once per tick for all consumers."""

from __future__ import annotations

from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import Context, LeafSystem

from drake_sa.autonomy.goal_policy import Aggregate, GoalEvaluation, TargetSet, evaluate_goals
from drake_sa.autonomy.huber import REFERENCE_PARAMS, HuberParams


class GoalEvaluator(LeafSystem):
    """The per-goal layer of the policy (the reference's ``AssistancePolicyOneGoal``).

    The belief estimator and the assistance controller both need V, Q and the per-goal actions
    at the same pose and user twist; this system computes them once (its output is cached
    until an input changes) instead of once in each.

    .. pydrake_system::

        name: GoalEvaluator
        input_ports:
        - X_WE
        - V_WE_user
        output_ports:
        - goal_evaluation

    ``goal_evaluation`` is a :class:`drake_sa.autonomy.goal_policy.GoalEvaluation`.
    """

    def __init__(self, targets: TargetSet, params: HuberParams = REFERENCE_PARAMS,
                 aggregate: Aggregate | str = Aggregate.MIN, temperature: float = 1.0):
        super().__init__()
        self._targets, self._params = targets, params
        self._aggregate = Aggregate.parse(aggregate, "GoalEvaluator: aggregate")
        self._temperature = temperature
        self._X_WE_input = self.DeclareAbstractInputPort(
            "X_WE", AbstractValue.Make(RigidTransform()))
        self._V_WE_user_input = self.DeclareVectorInputPort("V_WE_user", 6)
        self.DeclareAbstractOutputPort(
            "goal_evaluation", lambda: AbstractValue.Make(evaluate_goals(
                targets.p_WT[0], targets.R_WT[0], [0.0] * 6, targets, params)),
            self._calc_evaluation)

    @property
    def params(self) -> HuberParams:
        return self._params

    def _calc_evaluation(self, context: Context, output: AbstractValue) -> None:
        X_WE = self._X_WE_input.Eval(context)
        output.set_value(evaluate_goals(X_WE.translation(), X_WE.rotation().matrix(),
                                        self._V_WE_user_input.Eval(context), self._targets,
                                        self._params, self._aggregate, self._temperature))


__all__ = ["GoalEvaluator", "GoalEvaluation"]
