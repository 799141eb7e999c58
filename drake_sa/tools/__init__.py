"""Tools around the simulation, not part of a trial: the speed bench, the hour-long soak and the
generated scenario reference.
"""
