"""GRiD: the per-frame pipeline (program per EOI, run in the sandbox) -> typed observations for the world model."""

from .observations import FrameObservations, Observation, summed_seconds
from .pipeline import EOIProgram, Grid

__all__ = ["EOIProgram", "FrameObservations", "Grid", "Observation", "summed_seconds"]
