"""LeafSystems of the person: JoystickUserModel, SimulatedEyes, HeadPoseSource, MeshcatJoystick,
JoystickInput.
"""
