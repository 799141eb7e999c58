"""The simulation: the typed scenario, the station, the diagram of a trial, its displays, and
running it.
"""
