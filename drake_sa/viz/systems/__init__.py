"""LeafSystems that draw a trial: BeliefDisplay, GazeDisplay, GazeHeatmapRecorder."""
