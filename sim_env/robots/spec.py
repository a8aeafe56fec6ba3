"""Robot constants: the Anki-Vector-like body shared by all types and the per-type dimensions.

See docs/behaviour.md#robots.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sim_env.layouts.base import OBJECT_HALF

# The common body (docs/behaviour.md#robots). The robot origin is at floor level, x forward.
HALF_WIDTH = 0.03
BACKPACK_OFFSET = -0.0135
BACKPACK_RADIUS = 0.03
HEIGHT = 0.07
TOP_LENGTH = 0.057
BASE_HEIGHT = 0.035
MASS = 0.18
CONSTRAINT_MAX_FORCE = 10.0

# Heights of a carried object's centre and of a dropped object's centre at release (docs/behaviour.md#robots).
CARRY_HEIGHT = 0.04 + OBJECT_HALF
DROP_HEIGHT = HEIGHT + OBJECT_HALF


@dataclass(frozen=True)
class RobotSpec:
    """Dimensions and capabilities of one robot type.

    Attributes:
        name: the registry name, also the agent-name prefix (``lifting`` -> ``lifting_0``).
        base_length: length of the base box; its front face is the end-effector location.
        color: RGBA colour of the body.
        action_channels: 1 (move only) or 2 (move, or move then use the end effector).
        has_hooks: whether an invisible end-effector body sits in front of the base (lifting, throwing, rescue).
    """

    name: str
    base_length: float
    color: tuple[float, float, float, float]
    action_channels: int
    has_hooks: bool

    @property
    def end_effector_location(self) -> float:
        """Distance from the robot origin to the front face of the base (EEL)."""
        return BACKPACK_OFFSET + self.base_length

    @property
    def radius(self) -> float:
        """Bounding radius used for spawn padding, configuration space and the footprint mask."""
        return math.hypot(HALF_WIDTH, self.end_effector_location)

    @property
    def standoff(self) -> float:
        """Distance from the robot origin to the selected point when the robot has arrived (EEL + half an object)."""
        return self.end_effector_location + OBJECT_HALF

    @property
    def carry_forward(self) -> float:
        """Forward offset of a lifted object's centre: 1 mm clear of the body top, 7 mm over the base."""
        return self.end_effector_location - 0.007 + OBJECT_HALF

    @property
    def drop_forward(self) -> float:
        """Forward offset at which a dropped object is released (and judged for the receptacle)."""
        return self.end_effector_location + 0.008 + OBJECT_HALF
