"""The robot's side in a trial's diagram, wired from its typed configs (``controller:``,
``belief:``): :func:`add_goal_evaluator`, :func:`add_goal_belief`, :func:`add_assistance`."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import DiagramBuilder, OutputPort

from drake_sa.autonomy.assistance import AssistancePolicy, OverrideParams
from drake_sa.autonomy.config import BeliefConfig, ControllerConfig
from drake_sa.autonomy.goal_policy import TargetSet
from drake_sa.autonomy.huber import FIX_MAGNITUDE_PARAMS, REFERENCE_PARAMS, HuberParams
from drake_sa.autonomy.systems.assistance_controller import AssistanceController
from drake_sa.autonomy.systems.goal_belief_estimator import GoalBeliefEstimator
from drake_sa.autonomy.systems.goal_evaluator import GoalEvaluator


def add_goal_evaluator(builder: DiagramBuilder, name: str, config: ControllerConfig,
                       targets: TargetSet, X_WE: OutputPort, user_twist: OutputPort,
                       params: HuberParams = REFERENCE_PARAMS) -> OutputPort:
    """Adds a GoalEvaluator (every goal's value, Q and action per tick); its output port."""
    evaluator = builder.AddNamedSystem(name, GoalEvaluator(
        targets, params, config.aggregate, config.softmin_temperature))
    builder.Connect(X_WE, evaluator.GetInputPort("X_WE"))
    builder.Connect(user_twist, evaluator.GetInputPort("V_WE_user"))
    return evaluator.GetOutputPort("goal_evaluation")


def add_goal_belief(builder: DiagramBuilder, config: BeliefConfig, num_goals: int,
                    period: float, goal_evaluation: OutputPort, joystick_weight: float = 1.0,
                    log_gaze_belief: OutputPort | None = None,
                    gaze_weight: float = 1.0) -> OutputPort:
    """Adds the belief (system ``belief``): the joystick's evidence at ``joystick_weight``
    (0: it tells nothing) and, with ``log_gaze_belief``, the gaze's at ``gaze_weight``; the
    belief's output port."""
    estimator = builder.AddNamedSystem("belief", GoalBeliefEstimator(
        num_goals, period, beta=config.beta, cap=config.cap, floor=config.floor,
        hazard_rate=config.hazard_rate, living_reward=config.living_reward,
        dt_la=REFERENCE_PARAMS.dt_la,
        evidence={"gaze": gaze_weight} if log_gaze_belief is not None else None,
        joystick_weight=joystick_weight))
    builder.Connect(goal_evaluation, estimator.GetInputPort("goal_evaluation"))
    if log_gaze_belief is not None:
        builder.Connect(log_gaze_belief, estimator.GetInputPort("log_likelihood_gaze"))
    return estimator.GetOutputPort("belief")


def add_assistance(builder: DiagramBuilder, config: ControllerConfig, policy: AssistancePolicy,
                   targets: TargetSet, scaling: np.ndarray, period: float, true_goal: int,
                   X_WE: OutputPort, user_twist: OutputPort, belief: OutputPort,
                   goal_evaluation: OutputPort) -> AssistanceController:
    """Adds the assistance (system ``assistance``; with ``fix_magnitude`` also its own
    evaluator, ``assist_goal_evaluator``, whose Huber constants are that variant's)."""
    controller = builder.AddNamedSystem("assistance", AssistanceController(
        targets, scaling, policy, alpha=config.alpha, fix_magnitude=config.fix_magnitude,
        true_goal=true_goal, override=OverrideParams() if config.override else None,
        period=period))
    if config.fix_magnitude:
        goal_evaluation = add_goal_evaluator(builder, "assist_goal_evaluator", config, targets,
                                             X_WE, user_twist, FIX_MAGNITUDE_PARAMS)
    builder.Connect(X_WE, controller.GetInputPort("X_WE"))
    builder.Connect(user_twist, controller.GetInputPort("V_WE_user"))
    builder.Connect(belief, controller.GetInputPort("belief"))
    builder.Connect(goal_evaluation, controller.GetInputPort("goal_evaluation"))
    return controller
