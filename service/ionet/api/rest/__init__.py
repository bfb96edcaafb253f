"""The HTTP API: whole-recording trajectories, models, health and metrics."""
