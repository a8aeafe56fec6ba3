"""The PyBullet world: one client per env, body construction from layout data, and named physics queries.

Hot-path queries call the pybullet module directly with ``physicsClientId`` (the BulletClient wrapper adds a Python
call per request, which matters at thousands of calls per decision).
"""

from __future__ import annotations

import functools
import math
import os
import tempfile

import numpy as np
import pybullet as p

from sim_env.layouts.base import RECEPTACLE_SIZE, WALL_HEIGHT, WALL_THICKNESS, LayoutGeometry
from sim_env.robots.spec import OBJECT_HALF, OBJECT_SIZE

OBJECT_MASS = 0.024
OBJECT_COLOR = (237 / 255, 201 / 255, 72 / 255, 1.0)
OBSTACLE_COLOR = (0.9, 0.9, 0.9, 1.0)
RECEPTACLE_COLOR = (1.0, 0.0, 0.0, 1.0)
FLOOR_COLOR = (0.95, 0.95, 0.95, 1.0)
REMOVED_POSITION = (0.0, 0.0, -1000.0)


def yaw_quaternion(yaw: float) -> tuple[float, float, float, float]:
    return (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))


class World:
    """Owns a PyBullet client in DIRECT mode (or GUI) with the reference's default physics settings."""

    def __init__(self, gui: bool = False):
        self.client = p.connect(p.GUI if gui else p.DIRECT)
        self.obstacle_ids: set[int] = set()
        self.floor_id = -1
        self.receptacle_id: int | None = None

    # -- lifecycle -------------------------------------------------------------------------------------------
    def reset(self) -> None:
        """Empty the world; 1/240 s ticks, 50 solver iterations and friction 0.5 are PyBullet's defaults."""
        cid = self.client
        p.resetSimulation(physicsClientId=cid)
        p.setRealTimeSimulation(0, physicsClientId=cid)
        p.setGravity(0, 0, -9.8, physicsClientId=cid)
        self.obstacle_ids = set()
        self.receptacle_id = None

    def close(self) -> None:
        if self.client >= 0 and p.isConnected(self.client):
            p.disconnect(self.client)
        self.client = -1

    def step(self) -> None:
        p.stepSimulation(physicsClientId=self.client)

    # -- construction ----------------------------------------------------------------------------------------
    def _box(self, center: tuple[float, float, float], half: tuple[float, float, float], color, mass: float = 0.0,
             yaw: float = 0.0, collision: bool = True) -> int:  # fmt: skip
        cid = self.client
        col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=cid) if collision else -1
        vis = p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=color, physicsClientId=cid)
        return p.createMultiBody(mass, col, vis, center, yaw_quaternion(yaw), physicsClientId=cid)

    def _floor(self, half: tuple[float, float, float]) -> int:
        """The floor: a deep box for contacts, drawn as its top face only.

        Cameras only ever see the top face, but TinyRenderer rasterises every triangle it is given; the box's
        other ten cost about 2 ms of a 16 ms render and never change a depth or segmentation pixel.
        """
        cid = self.client
        hx, hy, hz = half
        top = [(-hx, -hy, hz), (hx, -hy, hz), (hx, hy, hz), (-hx, hy, hz)]  # counter-clockwise seen from above
        col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=cid)
        vis = p.createVisualShape(p.GEOM_MESH, fileName=mesh_file(top, (0, 1, 2, 0, 2, 3)), rgbaColor=FLOOR_COLOR,
                                  physicsClientId=cid)  # fmt: skip
        return p.createMultiBody(0, col, vis, (0.0, 0.0, -hz), physicsClientId=cid)

    def build_room(self, layout: LayoutGeometry) -> None:
        """Floor, walls, dividers, rounded corners and the (visual-only) receptacle."""
        cid = self.client
        length, width = layout.room_length, layout.room_width
        floor_half = ((length + 2 * WALL_THICKNESS) / 2, (width + 2 * WALL_THICKNESS) / 2, 5.0)
        self.floor_id = self._floor(floor_half)
        for box in (*layout.walls(), *layout.dividers):
            half = (box.size[0] / 2, box.size[1] / 2, WALL_HEIGHT / 2)
            self.obstacle_ids.add(self._box((*box.center, WALL_HEIGHT / 2), half, OBSTACLE_COLOR))
        for corner in layout.corners:
            for tri in corner.pieces():
                verts = [(x, y, z) for x, y in tri for z in (0.0, WALL_HEIGHT)]
                # The collision hull from the vertices, as the reference builds it (a hull loaded from a file
                # collides differently); the visual mesh from a file (see mesh_file).
                col = p.createCollisionShape(p.GEOM_MESH, vertices=verts, physicsClientId=cid)
                vis = p.createVisualShape(p.GEOM_MESH, fileName=mesh_file(verts, _prism_indices()),
                                          rgbaColor=OBSTACLE_COLOR, physicsClientId=cid)  # fmt: skip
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

    def positions(self, bodies: list[int]) -> np.ndarray:
        cid = self.client
        return np.array([p.getBasePositionAndOrientation(b, physicsClientId=cid)[0] for b in bodies]).reshape(-1, 3)


_MESH_DIR: tempfile.TemporaryDirectory | None = None


@functools.lru_cache(maxsize=256)
def _cached_mesh_file(vertices: tuple[tuple[float, float, float], ...], indices: tuple[int, ...]) -> str:
    global _MESH_DIR
    if _MESH_DIR is None:  # one folder per process, removed when the interpreter exits
        _MESH_DIR = tempfile.TemporaryDirectory(prefix="sim_env_meshes_")
    path = os.path.join(_MESH_DIR.name, f"mesh_{_cached_mesh_file.cache_info().currsize}.obj")
    lines = [f"v {x!r} {y!r} {z!r}" for x, y, z in vertices]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in zip(indices[::3], indices[1::3], indices[2::3], strict=True)]
    with open(path, "w") as f:
        f.write("\n".join(lines) + "\n")
    return path


def mesh_file(vertices, indices) -> str:
    """An OBJ file of a triangle mesh, written once per process and geometry.

    PyBullet keeps the memory of meshes given as vertex lists after ``resetSimulation`` (about 24 KB per reset for
    the 21 rounded-corner pieces of ``large_doors``: 10 KB of visual shapes, 14 KB of collision hulls), but not of
    meshes loaded from files. Only the visual shapes use files: a collision hull loaded from a file makes different
    contacts than the one the reference builds from the vertices.
    """
    return _cached_mesh_file(tuple(tuple(float(c) for c in v) for v in vertices), tuple(int(i) for i in indices))


def _prism_indices() -> list[int]:
    """Triangles of a triangular prism whose vertices alternate bottom/top per corner, in both windings.

    Both windings make the visual mesh two-sided, so renderers that cull back faces still draw every side.
    """
    # vertices: 0, 1 = corner a (bottom, top); 2, 3 = corner b; 4, 5 = corner c
    one_side = [0, 4, 2, 1, 3, 5, 0, 2, 3, 0, 3, 1, 2, 4, 5, 2, 5, 3, 4, 0, 1, 4, 1, 5]
    other_side = [v for k in range(0, len(one_side), 3) for v in reversed(one_side[k : k + 3])]
    return one_side + other_side


__all__ = ["OBJECT_MASS", "OBJECT_SIZE", "REMOVED_POSITION", "World", "yaw_quaternion"]
