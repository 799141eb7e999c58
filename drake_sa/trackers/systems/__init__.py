"""LeafSystems of the real trackers: RecordedPupilGaze (a Pupil Core recording's gaze) and
LiveGaze (Pupil Capture's stream), gaze sources beside the simulated head's camera.
"""
