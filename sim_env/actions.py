"""Spatial action maps: pure conversions between action indices, egocentric pixels and world targets.

The action map is 96 x 96 pixels covering 1 m x 1 m around the agent, which sits on the corner between the four
central pixels and faces up (row 0 is ahead); see docs/behaviour.md#action-maps.
"""

from __future__ import annotations

import math

from sim_env.errors import InvalidArgumentError

ACTION_MAP_SIZE = 96
PIXELS_PER_METRE = 96


def unravel_action(action: int, size: int = ACTION_MAP_SIZE) -> tuple[int, int, int]:
    """Flat index -> (channel, row, col)."""
    channel, rest = divmod(int(action), size * size)
    row, col = divmod(rest, size)
    return channel, row, col


def ravel_action(channel: int, row: int, col: int, size: int = ACTION_MAP_SIZE) -> int:
    return (channel * size + row) * size + col


def pixel_to_target(pose: tuple[float, float, float], row: int, col: int, size: int = ACTION_MAP_SIZE,
                    ppm: int = PIXELS_PER_METRE) -> tuple[float, float]:  # fmt: skip
    """World point selected by egocentric pixel (row, col) for an agent at ``pose`` = (x, y, heading)."""
    x, y, h = pose
    right = ((col + 0.5) - size / 2) / ppm
    ahead = (size / 2 - (row + 0.5)) / ppm
    dist = math.hypot(right, ahead)
    bearing = h + math.atan2(-right, ahead)
    return x + dist * math.cos(bearing), y + dist * math.sin(bearing)


def target_to_pixel(pose: tuple[float, float, float], target: tuple[float, float], size: int = ACTION_MAP_SIZE,
                    ppm: int = PIXELS_PER_METRE) -> tuple[int, int]:  # fmt: skip
    """Egocentric (row, col) of the pixel containing a world point; raises ValueError outside the map."""
    x, y, h = pose
    dx, dy = target[0] - x, target[1] - y
    ahead = dx * math.cos(h) + dy * math.sin(h)
    right = dx * math.sin(h) - dy * math.cos(h)
    row = math.floor(size / 2 - ahead * ppm)
    col = math.floor(size / 2 + right * ppm)
    if not (0 <= row < size and 0 <= col < size):
        raise InvalidArgumentError(
            f"target {target} is outside the agent's {size} x {size} px action map around {pose[:2]}"
        )
    return row, col


def action_for_target(pose: tuple[float, float, float], target: tuple[float, float], channel: int = 0) -> int:
    """The flat action index that selects ``target`` on ``channel`` for an agent at ``pose``."""
    row, col = target_to_pixel(pose, target)
    return ravel_action(channel, row, col)
