"""Environments: the built-in ray-cast simulator (and, later, the AirSim adapter)."""
