"""The simulation: the typed scenario, the station, the diagram of a trial and running it.
"""
