"""The errors of loading CarNet: weights missing or unreadable, an int8 form missing or made from other weights."""

from __future__ import annotations


class WeightsError(RuntimeError):
    """The CarNet weights file is missing or not one this code can read."""


class Int8Error(WeightsError):
    """The int8 file is missing, unreadable, or made from other weights."""
