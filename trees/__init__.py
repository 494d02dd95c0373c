"""trees: the mission tree (six stages, recovery, sim-clock timeouts) and its decorators."""
