"""Per-goal values, Q-values and assistance actions from the targets of every goal (pure numpy).

The goal-level layer of the reference (``AssistancePolicyOneGoal``): each goal has several grasp
targets; ``aggregate="min"`` follows the reference, which picks per goal the target of smallest
V(x) and uses that target's Q and action, while ``aggregate="softmin"`` is the MaxEnt
alternative, a log-sum-exp over the targets (actions weighted by the same soft-min weights).
All functions are vectorised over every target of every goal at once.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from drake_sa.autonomy.huber import (
    REFERENCE_PARAMS,
    HuberParams,
    evaluate_targets,
    goal_argmin,
    goal_softmin,
    softmin_target_weights,
)
from drake_sa.common.modes import Mode


class Aggregate(Mode):
    """How a goal's targets combine into the goal's value, Q and action."""

    #: The reference: the target of smallest V.
    MIN = "min"
    #: The MaxEnt alternative: a log-sum-exp over the targets.
    SOFTMIN = "softmin"


@dataclasses.dataclass(frozen=True)
class TargetSet:
    """The grasp targets of all goals, stacked: p_WT (T,3), R_WT (T,3,3), goal_of_target (T,)."""

    p_WT: np.ndarray
    R_WT: np.ndarray
    goal_of_target: np.ndarray
    num_goals: int

    @classmethod
    def stack(cls, per_goal: list[tuple[np.ndarray, np.ndarray]]) -> "TargetSet":
        """Stacks [(p_WT, R_WT) of goal 0, of goal 1, ...]."""
        return cls(np.concatenate([p for p, _ in per_goal]),
                   np.concatenate([R for _, R in per_goal]),
                   np.concatenate([np.full(len(p), g) for g, (p, _) in enumerate(per_goal)]),
                   len(per_goal))


@dataclasses.dataclass(frozen=True)
class GoalEvaluation:
    """One evaluation of every goal at the current pose and user twist."""

    V: np.ndarray        # (G,) cost-to-go V_g(x)
    Q: np.ndarray        # (G,) Q_g(x, u) of the user's twist
    Q_idle: np.ndarray   # (G,) Q_g(x, 0), the value of doing nothing
    action: np.ndarray   # (G, 6) assistance twist toward each goal, [ω, v]


def evaluate_goals(p: np.ndarray, R: np.ndarray, user_twist: np.ndarray, targets: TargetSet,
                   params: HuberParams = REFERENCE_PARAMS, aggregate: Aggregate | str = "min",
                   temperature: float = 1.0) -> GoalEvaluation:
    """Values, Q-values and actions of every goal (the reference's choices with "min")."""
    g, G = targets.goal_of_target, targets.num_goals
    # As the reference, the action is the gradient at the pose the user's twist leads to.
    V_t, Q_t, Q0_t, a_t = evaluate_targets(p, R, user_twist, targets.p_WT, targets.R_WT, params)
    aggregate = Aggregate.parse(aggregate, "aggregate")
    if aggregate == Aggregate.MIN:
        best = goal_argmin(V_t, g, G)
        return GoalEvaluation(V_t[best], Q_t[best], Q0_t[best], a_t[best])
    weights = softmin_target_weights(V_t, g, G, temperature)
    action = np.zeros((G, 6))
    np.add.at(action, g, weights[:, None] * a_t)
    return GoalEvaluation(goal_softmin(V_t, g, G, temperature),
                          goal_softmin(Q_t, g, G, temperature),
                          goal_softmin(Q0_t, g, G, temperature), action)
