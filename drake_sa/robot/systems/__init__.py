"""LeafSystems of the arm: EndEffectorPose, TwistToPoseTarget, ServoReference,
FollowingErrorGuard, JointLimitMonitor.
"""
