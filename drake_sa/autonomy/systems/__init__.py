"""LeafSystems of the robot's side: GoalEvaluator, GoalBeliefEstimator, AssistanceController."""
