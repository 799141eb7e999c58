"""Tools around the simulation, not part of a trial: the speed bench and the hour-long soak."""
