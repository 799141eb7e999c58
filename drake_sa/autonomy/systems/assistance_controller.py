"""The assistance controller: turns the belief and the user's twist into the arm's command."""

from __future__ import annotations

import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import Context, DiscreteValues, LeafSystem, ValueProducer

from drake_sa.autonomy.approach import approach_aim, best_target, desired_deflection
from drake_sa.autonomy.assistance import (
    AssistancePolicy,
    OverrideParams,
    assistance_share,
    clip_to_scaling,
    combine,
    held_push,
    kept_share,
    match_user_speed,
    override_clock,
    predict_then_act_belief,
    qmdp_assistance,
)
from drake_sa.autonomy.goal_policy import GoalEvaluation, TargetSet


class AssistanceController(LeafSystem):
    """Shared-autonomy assistance over all goals at once (hindsight optimisation / QMDP).

    ``policy`` (an :class:`~drake_sa.autonomy.assistance.AssistancePolicy` or its spelling):

    - ``"qmdp"``: the reference's u + Σ_g b_g a_g (or the α-blend (1 − α)u + α·Σ b_g a_g),
      optionally rescaled to the user's speed (``fix_magnitude``; feed it a GoalEvaluator with
      that variant's constants, ``drake_sa.autonomy.huber.FIX_MAGNITUDE_PARAMS``);
    - ``"predict_then_act"``: the same with the belief replaced by one-hot on the top goal when it
      leads the second by more than 0.4, else pure teleoperation (Fagg et al. 2004);
    - ``"oracle"``: full autonomy toward the true goal's best target (lining up at its
      pre-grasp first) at the joystick's full speed, ignoring the user: the physical limit of
      the study. Its gains saturate each axis of the command until 2.5 cm / 0.1 rad from the
      target, and stay stable at the 40 Hz control rate (loop gain 40·0.2·0.025 = 0.2 per tick).

    The command is clipped per axis to the joystick scaling.

    The user can always override (``override``, :class:`~drake_sa.autonomy.assistance.
    OverrideParams`; None turns it off): every ``period`` the controller checks whether the
    policy's command keeps less than half of the user's push along it
    (:func:`~drake_sa.autonomy.assistance.kept_share`; the push is the user's latest on every
    axis, :func:`~drake_sa.autonomy.assistance.held_push`) and runs its override clock up or
    down (held while the user is idle); the command is the user's twist plus
    ``assistance_share`` of what the policy would add, so a user who keeps pushing against the
    assistance for 0.8 s drives the arm alone, resting included, until they have pushed with it
    for a second. The oracle ignores the user by definition and never yields.

    .. pydrake_system::

        name: AssistanceController
        input_ports:
        - X_WE
        - V_WE_user
        - belief
        - goal_evaluation
        output_ports:
        - V_WE_command
        - V_WE_assist
        - assistance_share

    ``goal_evaluation`` is the :class:`~drake_sa.autonomy.systems.goal_evaluator.GoalEvaluator`'s
    output (unused by the oracle); ``V_WE_assist`` is what the controller adds to the user's
    twist (command − user); ``assistance_share`` (1) the share of the policy's effect kept, 1
    before the first update.
    """

    def __init__(self, targets: TargetSet, scaling: np.ndarray,
                 policy: AssistancePolicy | str = AssistancePolicy.QMDP, *,
                 alpha: float | None = None, fix_magnitude: bool = False, true_goal: int = -1,
                 oracle_gains: tuple[float, float] = (40.0, 10.0),
                 override: OverrideParams | None = OverrideParams(), period: float = 0.025):
        super().__init__()
        policy = AssistancePolicy.parse(policy, "AssistanceController: policy")
        if policy == AssistancePolicy.ORACLE and not 0 <= true_goal < targets.num_goals:
            raise ValueError("the oracle needs the true goal's index")
        self._targets, self._scaling, self._policy = targets, np.asarray(scaling), policy
        self._override = None if policy == AssistancePolicy.ORACLE else override
        self._period = float(period)
        self._alpha, self._fix_magnitude = alpha, fix_magnitude
        self._oracle_gains = oracle_gains
        mine = targets.goal_of_target == true_goal
        self._true_p_WT, self._true_R_WT = targets.p_WT[mine], targets.R_WT[mine]
        self._X_WE_input = self.DeclareAbstractInputPort(
            "X_WE", AbstractValue.Make(RigidTransform()))
        self._V_WE_user_input = self.DeclareVectorInputPort("V_WE_user", 6)
        G = targets.num_goals
        self._belief_input = self.DeclareVectorInputPort("belief", G)
        self._goal_evaluation_input = self.DeclareAbstractInputPort(
            "goal_evaluation", AbstractValue.Make(GoalEvaluation(
            *[np.zeros(G)] * 3, np.zeros((G, 6)))))
        self._clock = self.DeclareDiscreteState(1)
        # The user's latest push per axis and its age [s] (held_push); never pushed: age ∞.
        self._push = self.DeclareDiscreteState(np.zeros(6))
        self._push_age = self.DeclareDiscreteState(np.full(6, np.inf))
        if self._override is not None:
            self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._update_clock)
        # The policy's command, computed once per input change, serves the clock and the outputs.
        self._policy_command = self.DeclareCacheEntry(
            "policy_command", ValueProducer(allocate=AbstractValue.Make(np.zeros(6)).Clone,
                                            calc=self._calc_policy_command),
            {self.all_input_ports_ticket()})
        command = self.DeclareCacheEntry(
            "command", ValueProducer(allocate=AbstractValue.Make(np.zeros(6)).Clone,
                                     calc=self._calc_command),
            {self._policy_command.ticket(), self.xd_ticket()})
        self.DeclareVectorOutputPort(
            "V_WE_command", 6, lambda c, out: out.SetFromVector(command.Eval(c)),
            prerequisites_of_calc={command.ticket()})
        self.DeclareVectorOutputPort(
            "V_WE_assist", 6,
            lambda c, out: out.SetFromVector(command.Eval(c) - self._V_WE_user_input.Eval(c)),
            prerequisites_of_calc={command.ticket()})
        self.DeclareVectorOutputPort(
            "assistance_share", 1, lambda c, out: out.SetFromVector([self._share(c)]),
            prerequisites_of_calc={self.xd_ticket()})

    def _share(self, context: Context) -> float:
        return assistance_share(context.get_discrete_state(self._clock).value()[0],
                                self._override)

    def _update_clock(self, context: Context, state: DiscreteValues) -> None:
        user = self._V_WE_user_input.Eval(context)
        push, age = held_push(context.get_discrete_state(self._push).value(),
                              context.get_discrete_state(self._push_age).value(), user,
                              self._period, self._override.push_hold_s)
        state.set_value(self._push, push)
        state.set_value(self._push_age, age)
        # Without a push now, the clock holds; with one, the held pushes of the other axes count.
        kept = (math.nan if not np.any(user != 0.0)
                else kept_share(push, self._policy_command.Eval(context), self._scaling))
        opposed = None if math.isnan(kept) else bool(kept < self._override.kept_below)
        clock = context.get_discrete_state(self._clock).value()[0]
        state.set_value(self._clock, [override_clock(clock, opposed, self._period,
                                                     self._override)])

    def _calc_command(self, context: Context, cache: AbstractValue) -> None:
        policy = self._policy_command.Eval(context)
        share = self._share(context)
        if share == 1.0:
            cache.set_value(policy)
            return
        user = self._V_WE_user_input.Eval(context)
        # Both ends are within the scaling, so their blend is.
        cache.set_value(user + share * (policy - user))

    def _calc_policy_command(self, context: Context, cache: AbstractValue) -> None:
        X_WE = self._X_WE_input.Eval(context)
        p, R = X_WE.translation(), X_WE.rotation().matrix()
        user = self._V_WE_user_input.Eval(context)
        if self._policy == AssistancePolicy.ORACLE:
            i = best_target(p, R, self._true_p_WT, self._true_R_WT)
            aim = approach_aim(p, R, self._true_p_WT[i], self._true_R_WT[i])
            # Saturated per axis, not by norm: the joystick's limits are per axis, and the
            # oracle is the fastest motion they allow.
            deflection = desired_deflection(p, R, aim, self._true_R_WT[i], *self._oracle_gains)
            cache.set_value(clip_to_scaling(self._scaling * deflection, self._scaling))
            return
        belief = self._belief_input.Eval(context)
        if self._policy == AssistancePolicy.PREDICT_THEN_ACT:
            belief = predict_then_act_belief(belief)
        actions = self._goal_evaluation_input.Eval(context).action
        twist = combine(user, qmdp_assistance(belief, actions), self._alpha)
        if self._fix_magnitude:
            twist = match_user_speed(twist, user)
        cache.set_value(clip_to_scaling(twist, self._scaling))
