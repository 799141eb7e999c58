"""The person: the simulated joystick user, eyes and head (numpy), and in
:mod:`drake_sa.humans.systems` their LeafSystems and the gate every joystick input passes.
"""
