"""CarNet: the small simulator-trained network behind the default (neural) perception backends."""

from .model import IN_CHANNELS, CarNet
from .runtime import CarNetRuntime, Instance, WeightsError, load_runtime, network_input

__all__ = ["CarNet", "CarNetRuntime", "IN_CHANNELS", "Instance", "WeightsError", "load_runtime", "network_input"]
