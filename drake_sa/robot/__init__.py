"""The arm: its typed config, the joint servo's reference, the guards that keep it within its
limits and above the table, and the command's pose target. The station (sim/) builds the plant
and wires these.
"""
