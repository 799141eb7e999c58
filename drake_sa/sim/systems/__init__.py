"""LeafSystems of the station and its displays: EndEffectorPose, TwistToPoseTarget, BeliefDisplay,
GazeDisplay, GazeHeatmapRecorder.
"""
