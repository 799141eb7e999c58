"""Shared by every domain: rotations and twists, pinhole camera geometry, seeded random streams,
paths (numpy only).
"""
