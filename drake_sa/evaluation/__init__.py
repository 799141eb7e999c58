"""Scoring: trial metrics, statistics, plots, and replay of recorded gaze episodes (numpy +
OpenCV).
"""
