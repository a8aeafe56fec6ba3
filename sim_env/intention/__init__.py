"""Intention broadcasts and their encodings into maps aligned with the observation."""

from sim_env.intention.broadcast import Broadcast, remaining_path, travelled_path
from sim_env.intention.channel import Channel, Message, Received, line_of_sight, simplify_path
from sim_env.intention.communication import DROP_MODELS, CommunicationConfig, DropModel, read_trace
from sim_env.intention.encodings import (
    PATH_ENCODINGS,
    age_map,
    binary_map,
    circle_map,
    line_map,
    nonspatial_values,
    ramp_map,
    spatial_channels,
)

__all__ = [
    "DROP_MODELS",
    "PATH_ENCODINGS",
    "Broadcast",
    "Channel",
    "CommunicationConfig",
    "DropModel",
    "Message",
    "Received",
    "age_map",
    "binary_map",
    "circle_map",
    "line_map",
    "line_of_sight",
    "nonspatial_values",
    "ramp_map",
    "read_trace",
    "remaining_path",
    "simplify_path",
    "spatial_channels",
    "travelled_path",
]
