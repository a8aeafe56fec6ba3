"""The PyBullet world: one client per env, body construction from layout data, and named physics queries.

Hot-path queries call the pybullet module directly with ``physicsClientId`` (the BulletClient wrapper adds a Python
call per request, which matters at thousands of calls per decision).
"""

from __future__ import annotations

import functools
import math

import numpy as np
import pybullet as p

from sim_env.layouts.base import OBJECT_HALF, OBJECT_SIZE, RECEPTACLE_SIZE, WALL_HEIGHT, WALL_THICKNESS, LayoutGeometry
from sim_env.world.meshes import mesh_file, prism_indices, tiled_box_visual, tiled_square_visual

OBJECT_MASS = 0.024
OBJECT_COLOR = (237 / 255, 201 / 255, 72 / 255, 1.0)
OBSTACLE_COLOR = (0.9, 0.9, 0.9, 1.0)
RECEPTACLE_COLOR = (1.0, 0.0, 0.0, 1.0)
FLOOR_COLOR = (0.95, 0.95, 0.95, 1.0)
REMOVED_POSITION = (0.0, 0.0, -1000.0)
FLOOR_VISUAL_MARGIN = 0.02  # how far the floor is drawn under the walls
WALL_VISUAL_DEPTH = 0.02  # how deep behind their inner faces the outer walls are drawn


def yaw_quaternion(yaw: float) -> tuple[float, float, float, float]:
    return (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))


def yaw_of(quaternion: tuple[float, float, float, float]) -> float:
    """The heading (rotation about z) of an (x, y, z, w) quaternion."""
    qx, qy, qz, qw = quaternion
    return math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


@functools.lru_cache(maxsize=1024)
def hull_vertices(triangle: tuple[tuple[float, float], ...]) -> tuple[tuple[float, float, float], ...]:
    """A corner piece's prism vertices (its triangle at the floor and at wall height), built once per triangle.

    ``createCollisionShape(vertices=...)`` keeps two references to every vertex tuple it is given and never drops
    them: new tuples at each reset leaked about 7.6 KB per reset of a room with rounded corners. Handing it the same
    tuples every time leaks nothing (a room has at most a few distinct corner triangles).
    """
    return tuple((x, y, z) for x, y in triangle for z in (0.0, WALL_HEIGHT))


class World:
    """Owns a PyBullet client in DIRECT mode (or GUI) with the reference's default physics settings."""

    def __init__(self, gui: bool = False):
        self.client = p.connect(p.GUI if gui else p.DIRECT)
        self.obstacle_ids: set[int] = set()
        self.floor_id = -1
        self.receptacle_id: int | None = None
        self.version = 0
        """Advances whenever a body may have moved (every tick, teleport and reset): a key for caching poses."""

    # -- lifecycle -------------------------------------------------------------------------------------------
    def reset(self) -> None:
        """Empty the world; 1/240 s ticks, 50 solver iterations and friction 0.5 are PyBullet's defaults."""
        cid = self.client
        p.resetSimulation(physicsClientId=cid)
        p.setRealTimeSimulation(0, physicsClientId=cid)
        p.setGravity(0, 0, -9.8, physicsClientId=cid)
        self.obstacle_ids = set()
        self.receptacle_id = None
        self.version += 1

    def close(self) -> None:
        if self.client >= 0 and p.isConnected(self.client):
            p.disconnect(self.client)
        self.client = -1

    def step(self) -> None:
        p.stepSimulation(physicsClientId=self.client)
        self.version += 1

    # -- construction ----------------------------------------------------------------------------------------
    def _box(self, center: tuple[float, float, float], half: tuple[float, float, float], color, mass: float = 0.0,
             yaw: float = 0.0, collision: bool = True, tiled: bool = False, visual_half=None,
             visual_offset=(0.0, 0.0, 0.0)) -> int:  # fmt: skip
        """A box body; ``tiled`` draws it as a tiled mesh (cheaper to render when it is large), of the box's faces or
        of a box of ``visual_half`` at ``visual_offset`` from its centre."""
        cid = self.client
        col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=cid) if collision else -1
        if tiled:
            path, scale = tiled_box_visual(half if visual_half is None else visual_half)
            vis = p.createVisualShape(p.GEOM_MESH, fileName=path, meshScale=scale, visualFramePosition=visual_offset,
                                      rgbaColor=color, physicsClientId=cid)  # fmt: skip
        else:
            vis = p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=color, physicsClientId=cid)
        return p.createMultiBody(mass, col, vis, center, yaw_quaternion(yaw), physicsClientId=cid)

    def _floor(self, half: tuple[float, float, float], visible_half: tuple[float, float]) -> int:
        """The floor: a deep box for contacts, drawn as its top face only, in tiles (see ``.meshes``).

        Cameras only ever see the top face, but TinyRenderer rasterises every triangle it is given; the box's
        other ten cost about 2 ms of a 16 ms render and never change a depth or segmentation pixel.
        """
        cid = self.client
        hx, hy, hz = half
        path, scale = tiled_square_visual(*visible_half)
        col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=cid)
        vis = p.createVisualShape(p.GEOM_MESH, fileName=path, meshScale=scale, rgbaColor=FLOOR_COLOR,
                                  visualFramePosition=(0.0, 0.0, hz), physicsClientId=cid)  # fmt: skip
        return p.createMultiBody(0, col, vis, (0.0, 0.0, -hz), physicsClientId=cid)

    def _wall(self, box, room_half: tuple[float, float]) -> int:
        """An outer wall: its whole box for contacts, drawn as a thin slab behind its inner face.

        Cameras inside the room see only the inner face; the 1.4 m of wall behind it would still be rasterised.
        """
        (cx, cy), (sx, sy) = box.center, box.size
        axis = 0 if abs(cx) > abs(cy) else 1  # the wall's thickness runs along the axis pointing out of the room
        other = 1 - axis
        visual_half = [sx / 2, sy / 2, WALL_HEIGHT / 2]
        visual_half[axis] = WALL_VISUAL_DEPTH / 2
        visual_half[other] = min(visual_half[other], room_half[other] + WALL_VISUAL_DEPTH)
        offset = [0.0, 0.0, 0.0]
        # The slab's inner face on the wall's.
        offset[axis] = math.copysign(1.0, (cx, cy)[axis]) * (WALL_VISUAL_DEPTH - (sx, sy)[axis]) / 2
        return self._box((cx, cy, WALL_HEIGHT / 2), (sx / 2, sy / 2, WALL_HEIGHT / 2), OBSTACLE_COLOR, tiled=True,
                         visual_half=visual_half, visual_offset=offset)  # fmt: skip

    def build_room(self, layout: LayoutGeometry) -> None:
        """Floor, walls, dividers, rounded corners and the (visual-only) receptacle."""
        cid = self.client
        length, width = layout.room_length, layout.room_width
        floor_half = ((length + 2 * WALL_THICKNESS) / 2, (width + 2 * WALL_THICKNESS) / 2, 5.0)
        self.floor_id = self._floor(floor_half, (length / 2 + FLOOR_VISUAL_MARGIN, width / 2 + FLOOR_VISUAL_MARGIN))
        for box in layout.walls():
            self.obstacle_ids.add(self._wall(box, (length / 2, width / 2)))
        for box in layout.dividers:
            half = (box.size[0] / 2, box.size[1] / 2, WALL_HEIGHT / 2)
            self.obstacle_ids.add(self._box((*box.center, WALL_HEIGHT / 2), half, OBSTACLE_COLOR, tiled=True))
        for corner in layout.corners:
            for tri, local in zip(corner.pieces(), corner.local_pieces(), strict=True):
                # The collision hull from the vertices, as the reference builds it (a hull loaded from a file
                # collides differently); the visual mesh from a file (see mesh_file) of the shape relative to the
                # apex, so every room shares the same twelve files.
                verts = hull_vertices(tuple(map(tuple, np.asarray(tri, dtype=float).tolist())))
                col = p.createCollisionShape(p.GEOM_MESH, vertices=verts, physicsClientId=cid)
                local_verts = [(x, y, z) for x, y in local for z in (0.0, WALL_HEIGHT)]
                vis = p.createVisualShape(p.GEOM_MESH, fileName=mesh_file(local_verts, prism_indices()),
                                          visualFramePosition=(*corner.apex, 0.0), rgbaColor=OBSTACLE_COLOR,
                                          physicsClientId=cid)  # fmt: skip
                self.obstacle_ids.add(p.createMultiBody(0, col, vis, (0, 0, 0), physicsClientId=cid))
        if layout.receptacle is not None:
            half = (RECEPTACLE_SIZE / 2, RECEPTACLE_SIZE / 2, 0.0001)
            self.receptacle_id = self._box((*layout.receptacle, 0.0001), half, RECEPTACLE_COLOR, collision=False)

    def add_object(self, xy: tuple[float, float], yaw: float) -> int:
        half = (OBJECT_HALF,) * 3
        return self._box((xy[0], xy[1], OBJECT_HALF), half, OBJECT_COLOR, mass=OBJECT_MASS, yaw=yaw)

    # -- queries ---------------------------------------------------------------------------------------------
    def teleport(self, body: int, xyz: tuple[float, float, float], yaw: float = 0.0) -> None:
        p.resetBasePositionAndOrientation(body, xyz, yaw_quaternion(yaw), physicsClientId=self.client)
        p.resetBaseVelocity(body, (0, 0, 0), (0, 0, 0), physicsClientId=self.client)
        self.version += 1

    def attach(self, parent: int, child: int, offset: tuple[float, float, float]) -> int:
        """Fix ``child`` to ``parent`` at ``offset`` in the parent's frame (a carried object); the constraint id."""
        return p.createConstraint(parent, -1, child, -1, p.JOINT_FIXED, (0, 0, 0), offset, (0, 0, 0),
                                  physicsClientId=self.client)  # fmt: skip

    def detach(self, constraint: int) -> None:
        p.removeConstraint(constraint, physicsClientId=self.client)

    def push(self, body: int, force: tuple[float, float, float], torque: tuple[float, float, float]) -> None:
        """A one-tick push: ``force`` in the body's own frame at its centre, ``torque`` in the world frame."""
        p.applyExternalForce(body, -1, force, (0, 0, 0), p.LINK_FRAME, physicsClientId=self.client)
        p.applyExternalTorque(body, -1, torque, p.WORLD_FRAME, physicsClientId=self.client)

    def positions(self, bodies: list[int]) -> np.ndarray:
        cid = self.client
        return np.array([p.getBasePositionAndOrientation(b, physicsClientId=cid)[0] for b in bodies]).reshape(-1, 3)


__all__ = ["OBJECT_MASS", "OBJECT_SIZE", "REMOVED_POSITION", "World", "yaw_of", "yaw_quaternion"]
