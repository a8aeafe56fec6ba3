"""The robot's PyBullet bodies: the compound base, the invisible end-effector body and the world drive constraint."""

from __future__ import annotations

import functools
import math

import pybullet as p

from sim_env.robots.spec import (
    BACKPACK_OFFSET,
    BACKPACK_RADIUS,
    BASE_HEIGHT,
    CONSTRAINT_MAX_FORCE,
    HALF_WIDTH,
    HEIGHT,
    MASS,
    TOP_LENGTH,
    RobotSpec,
)
from sim_env.world.physics import World, yaw_of, yaw_quaternion

HOOKS_HALF = (0.0035, 0.009, 0.0035)
HOOKS_MASS = 0.001


class RobotBody:
    """Creates one robot's bodies and moves the target of its force-limited world constraint."""

    def __init__(self, world: World, spec: RobotSpec, xy: tuple[float, float], heading: float):
        self.world = world
        self.spec = spec
        cid = self._client = world.client
        bl = spec.base_length
        shapes = [
            (p.GEOM_CYLINDER, dict(radius=BACKPACK_RADIUS, height=HEIGHT), (BACKPACK_OFFSET, 0, HEIGHT / 2)),
            (p.GEOM_BOX, dict(halfExtents=(bl / 2, HALF_WIDTH, BASE_HEIGHT / 2)),
             (BACKPACK_OFFSET + bl / 2, 0, BASE_HEIGHT / 2)),
            (p.GEOM_BOX, dict(halfExtents=(TOP_LENGTH / 2, HALF_WIDTH, HEIGHT / 2)),
             (BACKPACK_OFFSET + TOP_LENGTH / 2, 0, HEIGHT / 2)),
        ]  # fmt: skip
        geometry = {
            "shapeTypes": [s[0] for s in shapes],
            "radii": [s[1].get("radius", 0) for s in shapes],
            "lengths": [s[1].get("height", 0) for s in shapes],
            "halfExtents": [s[1].get("halfExtents", (0, 0, 0)) for s in shapes],
            "physicsClientId": cid,
        }
        frames = [s[2] for s in shapes]
        col = p.createCollisionShapeArray(**geometry, collisionFramePositions=frames)
        vis = p.createVisualShapeArray(**geometry, visualFramePositions=frames, rgbaColors=[spec.color] * 3)
        orn = yaw_quaternion(heading)
        self.body_id = p.createMultiBody(MASS, col, vis, (xy[0], xy[1], 0.0), orn, physicsClientId=cid)
        self.constraint_id = p.createConstraint(
            self.body_id, -1, -1, -1, p.JOINT_FIXED, (0, 0, 0), (0, 0, 0), (xy[0], xy[1], 0.0),
            childFrameOrientation=orn, physicsClientId=cid,
        )  # fmt: skip
        p.changeConstraint(self.constraint_id, maxForce=CONSTRAINT_MAX_FORCE, physicsClientId=cid)
        # The two calls of the per-tick path as C callables, so calling them costs no Python frame: the raw base
        # pose ((x, y, z), quaternion) and the drive target update (pivot, orientation quaternion).
        self.read_base = functools.partial(p.getBasePositionAndOrientation, self.body_id, physicsClientId=cid)
        self.set_drive_target = functools.partial(p.changeConstraint, self.constraint_id,
                                                  maxForce=CONSTRAINT_MAX_FORCE, physicsClientId=cid)  # fmt: skip
        self.hooks_id: int | None = None
        if spec.has_hooks:
            self.hooks_offset = spec.end_effector_location + 0.001 + HOOKS_HALF[0]
            hcol = p.createCollisionShape(p.GEOM_BOX, halfExtents=HOOKS_HALF, physicsClientId=cid)
            hx, hy = xy[0] + self.hooks_offset * math.cos(heading), xy[1] + self.hooks_offset * math.sin(heading)
            self.hooks_id = p.createMultiBody(HOOKS_MASS, hcol, -1, (hx, hy, HOOKS_HALF[2] + 0.001), orn,
                                              physicsClientId=cid)  # fmt: skip
            p.createConstraint(
                self.body_id, -1, self.hooks_id, -1, p.JOINT_FIXED, (0, 0, 0),
                (self.hooks_offset, 0, HOOKS_HALF[2] + 0.001), (0, 0, 0), physicsClientId=cid,
            )  # fmt: skip
        self.bodies: tuple[int, ...] = (self.body_id,) if self.hooks_id is None else (self.body_id, self.hooks_id)
        """The robot's own bodies (base, and the end-effector body when it has one)."""

    def teleport(self, xy: tuple[float, float], heading: float) -> None:
        """Reset the pose of the base (and the end-effector body) and move the drive target along."""
        world = self.world
        world.teleport(self.body_id, (xy[0], xy[1], 0.0), heading)
        if self.hooks_id is not None:
            hx = xy[0] + self.hooks_offset * math.cos(heading)
            hy = xy[1] + self.hooks_offset * math.sin(heading)
            world.teleport(self.hooks_id, (hx, hy, HOOKS_HALF[2] + 0.001), heading)
        self.drive_to(xy[0], xy[1], heading)

    def pose(self) -> tuple[float, float, float]:
        """(x, y, heading)."""
        (x, y, _), quaternion = self.read_base()
        return x, y, yaw_of(quaternion)

    def drive_to(self, x: float, y: float, heading: float) -> None:
        """Move the constraint target; the body follows under the 10 N force limit."""
        half = 0.5 * heading
        self.set_drive_target((x, y, 0.0), (0.0, 0.0, math.sin(half), math.cos(half)))
