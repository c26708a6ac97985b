"""Closed-loop runs: the horizon, trajectories and joint references, engines, metrics."""
