"""Multi-robot planning scenarios: maps, global planners, robots, simulator, metrics."""
