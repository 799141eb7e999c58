"""Real eye trackers, without Drake: Pupil Core exports, the generic gaze episode, Pupil Capture's
network API.
"""
