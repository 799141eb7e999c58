"""What a person watching a trial sees: the Meshcat scene's helpers and the display systems
(the belief bars, the gaze ray, the gaze heat-map video). The simulation wires them; nothing
here decides anything.
"""
