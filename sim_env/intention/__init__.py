"""Intention broadcasts and their encodings into maps aligned with the observation."""

from sim_env.intention.broadcast import Broadcast, remaining_path, travelled_path
from sim_env.intention.encodings import (
    PATH_ENCODINGS,
    binary_map,
    circle_map,
    line_map,
    nonspatial_values,
    ramp_map,
    spatial_channels,
)

__all__ = [
    "PATH_ENCODINGS",
    "Broadcast",
    "binary_map",
    "circle_map",
    "line_map",
    "nonspatial_values",
    "ramp_map",
    "remaining_path",
    "spatial_channels",
    "travelled_path",
]
