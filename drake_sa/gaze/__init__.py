"""Gaze as evidence about the goal: the fixation likelihood, filters, fiducial localisation and the
heat map (numpy + OpenCV), with the gaze sources and their consumers in
:mod:`drake_sa.gaze.systems`.
"""
