"""LeafSystems of the station and the trial: EndEffectorPose, TwistToPoseTarget, ServoReference,
FollowingErrorGuard, JointLimitMonitor, AssistanceGate, TrialClock.
"""
