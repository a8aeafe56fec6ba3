"""Who touches what: the per-tick contact check of a moving robot against the obstacles and the other robots.

Every body that can be touched has an owner: ``OBSTACLE_OWNER`` for walls, dividers and corners, a robot for its own
bodies and for the object it carries. A robot is only an opaque owner here (``Toucher``): this module knows bodies,
not robots.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Protocol

import pybullet as p


class _Obstacle:
    """The owner of every obstacle body."""

    def __repr__(self) -> str:
        return "OBSTACLE_OWNER"


OBSTACLE_OWNER = _Obstacle()


class _Bodies(Protocol):
    bodies: tuple[int, ...]


class Toucher(Protocol):
    """A robot as the contact check sees it: how far it reaches and which bodies are its own."""

    reach: float  # half-size of its broadphase box
    carry_reach: float  # the same while carrying
    carried_object: int | None
    body: _Bodies


class ContactIndex:
    """The owners of the touchable bodies of one episode and the contact query over them."""

    def __init__(self, client: int, obstacle_ids: Iterable[int], object_ids: list[int]):
        self.client = client
        self._object_ids = object_ids
        self._owner: dict[int, object] = dict.fromkeys(obstacle_ids, OBSTACLE_OWNER)

    def add(self, body: int, owner: Toucher) -> None:
        """Count ``body`` as part of ``owner`` (its own bodies, or an object it carries)."""
        self._owner[body] = owner

    def remove(self, body: int) -> None:
        self._owner.pop(body, None)

    def classify(self, robot: Toucher, x: float, y: float) -> tuple[bool, bool]:
        """(touches an obstacle, touches another robot or what it carries) for the robot at (x, y).

        A cheap broadphase query around the robot finds the obstacles and other robots' bodies that could touch
        it; only those pairs are asked for contact points (the floor's many contacts are never read). This runs
        every tick for every moving robot, hence the direct pybullet calls and the single dictionary lookup per
        nearby body (obstacles map to ``OBSTACLE_OWNER``, robots' bodies to their robot, the rest is absent).
        """
        reach = robot.carry_reach if robot.carried_object is not None else robot.reach
        cid = self.client
        near = p.getOverlappingObjects((x - reach, y - reach, 0.0), (x + reach, y + reach, 0.15), physicsClientId=cid)
        if not near:
            return False, False
        owner_of = self._owner
        obstacle = other = False
        own = None
        for body, _ in near:
            owner = owner_of.get(body)
            if owner is None or owner is robot or (obstacle if owner is OBSTACLE_OWNER else other):
                continue  # not touchable, its own, or a kind already found
            if own is None:  # the robot's bodies and what it carries
                carried = robot.carried_object
                own = robot.body.bodies if carried is None else (*robot.body.bodies, self._object_ids[carried])
            for b in own:
                if p.getContactPoints(b, body, physicsClientId=cid):
                    if owner is OBSTACLE_OWNER:
                        obstacle = True
                    else:
                        other = True
                    break
        return obstacle, other
