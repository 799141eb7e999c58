"""LeafSystems of the gaze pipeline: the gaze sources (GazeCamera, RecordedPupilGaze, LiveGaze),
FiducialLocalizer, FixationGoalLikelihood, GripperGazeWeight.
"""
