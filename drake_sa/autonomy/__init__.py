"""The robot's side of shared autonomy: Huber costs, per-goal policies, the goal belief and the
assistance (numpy), with their LeafSystems in :mod:`drake_sa.autonomy.systems`.
"""
