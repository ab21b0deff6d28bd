"""AirSim / Cosys-AirSim: the mission's `Environment` over AirSim's msgpack-rpc API (client imported on use)."""

from .environment import AirSimEnvironment, AirSimError, AirSimSettings, airsim_environment

__all__ = ["AirSimEnvironment", "AirSimError", "AirSimSettings", "airsim_environment"]
