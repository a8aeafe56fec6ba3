"""Reward terms: small pure functions, weighted from config, each reported by name in ``infos``."""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, fields

from sim_env.errors import InvalidConfigError

REWARD_TERMS = ("success", "partial", "obstacle_collision", "robot_collision", "pointless_drop")


@dataclass(frozen=True)
class RewardWeights:
    """Weights of the reward terms (the paper's values; docs/behaviour.md#rewards-and-termination).

    Attributes:
        success: per object removed (gathered or rescued) to the credited robot.
        partial: per metre of decrease in shortest-path distance from an object to the receptacle.
        obstacle_collision: penalty for touching a wall, divider or corner during a move (at most once per action).
        robot_collision: penalty for touching another robot or what it carries (at most once per action).
        pointless_drop: penalty for a lifting robot dropping an object outside the receptacle.
    """

    success: float = 1.0
    partial: float = 2.0
    obstacle_collision: float = 0.25
    robot_collision: float = 1.0
    pointless_drop: float = 0.25

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
                raise InvalidConfigError(f"reward weight {f.name} must be a finite number, got {value!r}")
            object.__setattr__(self, f.name, float(value))


def success_reward(num_objects: int, weights: RewardWeights) -> float:
    return weights.success * num_objects


def partial_reward(distance_decrease: float, weights: RewardWeights) -> float:
    """Positive when the object got closer to the receptacle (metres of shortest path), negative when farther."""
    return weights.partial * distance_decrease


def collision_penalty(term: str, weights: RewardWeights) -> float:
    return -getattr(weights, term)


def pointless_drop_penalty(weights: RewardWeights) -> float:
    return -weights.pointless_drop


class RewardAccumulator:
    """Sums one agent's reward terms between two of its decisions."""

    def __init__(self) -> None:
        self.values = dict.fromkeys(REWARD_TERMS, 0.0)

    def add(self, term: str, value: float) -> None:
        self.values[term] += value

    def pop(self) -> dict[str, float]:
        """Return the terms earned since the last pop and start again from zero."""
        out, self.values = self.values, dict.fromkeys(REWARD_TERMS, 0.0)
        return out


assert tuple(f.name for f in fields(RewardWeights)) == REWARD_TERMS
