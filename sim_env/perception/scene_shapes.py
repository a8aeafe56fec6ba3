"""The scene's shapes on the map grid: objects, robot footprints and the static ground-truth overhead.

These know the scene's dimensions (objects, robot bodies, the receptacle); the drawing itself is
``sim_env.geometry.raster``'s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from sim_env.geometry.classes import FLOOR, OBSTACLE, RECEPTACLE
from sim_env.geometry.grid import MapGrid
from sim_env.geometry.raster import SHIFT, fill_polygons, to_cv_fill_points, to_cv_points
from sim_env.layouts.base import OBJECT_HALF
from sim_env.robots.spec import BACKPACK_OFFSET, BACKPACK_RADIUS, HALF_WIDTH, RobotSpec


def object_polygons(poses: np.ndarray) -> np.ndarray:
    """(n, 4, 2) footprints of objects from (n, >=4) poses x, y, z, yaw."""
    poses = np.asarray(poses).reshape(-1, np.shape(poses)[-1])
    corners = np.array([(-1, -1), (1, -1), (1, 1), (-1, 1)], dtype=float) * OBJECT_HALF
    c, s = np.cos(poses[:, 3]), np.sin(poses[:, 3])
    rot = np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)  # (n, 2, 2)
    return poses[:, None, :2] + np.einsum("nij,kj->nki", rot, corners)


@dataclass(frozen=True)
class Footprint:
    """A robot's footprint: convex quadrilaterals (base, and a carried object) plus the backpack disk."""

    quads: np.ndarray  # (m, 4, 2) world xy
    disk_center: tuple[float, float]
    disk_radius: float

    def polygons(self, disk_vertices: int = 24) -> list[np.ndarray]:
        """The footprint as plain polygons (the disk approximated), for drawing at other scales."""
        a = np.linspace(0, 2 * math.pi, disk_vertices, endpoint=False)
        disk = np.stack([self.disk_center[0] + self.disk_radius * np.cos(a),
                         self.disk_center[1] + self.disk_radius * np.sin(a)], axis=1)  # fmt: skip
        return [*self.quads, disk]


def robot_footprint(spec: RobotSpec, pose: tuple[float, float, float], carrying: bool) -> Footprint:
    """The region a robot covers: base rectangle, backpack disk, and a carried object.

    See docs/behaviour.md#observation-channels.
    """
    x, y, h = pose
    c, s = math.cos(h), math.sin(h)
    back, front = BACKPACK_OFFSET, BACKPACK_OFFSET + spec.base_length
    local = [(back, -HALF_WIDTH), (front, -HALF_WIDTH), (front, HALF_WIDTH), (back, HALF_WIDTH)]
    if carrying:
        near, far = spec.carry_forward - OBJECT_HALF, spec.carry_forward + OBJECT_HALF
        local += [(near, -OBJECT_HALF), (far, -OBJECT_HALF), (far, OBJECT_HALF), (near, OBJECT_HALF)]
    # Plain floats: a handful of points is cheaper without numpy until the final array.
    quads = np.array([(x + u * c - v * s, y + u * s + v * c) for u, v in local]).reshape(-1, 4, 2)
    return Footprint(quads, (x + back * c, y + back * s), BACKPACK_RADIUS)


def draw_footprints(grid: MapGrid, footprints: list[Footprint]):
    """Painters for several footprints, with every coordinate converted in two calls.

    Returns one callable per footprint, ``paint(image, value)``, that fills it in place.
    """
    if not footprints:
        return []
    quads = to_cv_fill_points(grid, np.concatenate([f.quads for f in footprints]))
    centers = to_cv_points(grid, np.array([f.disk_center for f in footprints])).tolist()
    counts = np.cumsum([0] + [len(f.quads) for f in footprints]).tolist()
    scale = grid.pixels_per_metre * (1 << SHIFT)
    fill, circle = cv2.fillConvexPoly, cv2.circle

    def painter(k: int):
        own_quads = quads[counts[k] : counts[k + 1]]
        center = tuple(centers[k])
        radius = round(footprints[k].disk_radius * scale)

        def paint(image: np.ndarray, value) -> np.ndarray:
            for pts in own_quads:
                fill(image, pts, value, cv2.LINE_8, SHIFT)
            circle(image, center, radius, value, -1, cv2.LINE_8, SHIFT)
            return image

        return paint

    return [painter(k) for k in range(len(footprints))]


def paint_layout(image: np.ndarray, grid: MapGrid, layout, floor, obstacle, receptacle,
                 include_walls: bool = True) -> np.ndarray:  # fmt: skip
    """In place: the room's floor, then its obstacles (the outer walls too when asked), then the receptacle."""
    fill_polygons(image, grid, [layout.room.polygon()], floor)
    fill_polygons(image, grid, layout.obstacle_polygons(include_walls=include_walls), obstacle)
    if layout.receptacle is not None:
        fill_polygons(image, grid, [layout.receptacle_polygon()], receptacle)
    return image


def rasterize_overhead(grid: MapGrid, layout) -> np.ndarray:
    """The static ground-truth overhead classes: floor in the room, obstacles, and the receptacle.

    See docs/behaviour.md#camera-and-maps.
    """
    return paint_layout(np.zeros(grid.shape, np.float32), grid, layout, FLOOR, OBSTACLE, RECEPTACLE)
