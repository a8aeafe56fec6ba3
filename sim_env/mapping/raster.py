"""Pure rasterisation helpers: world-frame shapes into global map grids with OpenCV (sub-pixel accurate)."""

from __future__ import annotations

import math
from collections.abc import Iterable

import cv2
import numpy as np

from sim_env.mapping.grid import MapGrid
from sim_env.robots.spec import BACKPACK_OFFSET, BACKPACK_RADIUS, HALF_WIDTH, OBJECT_HALF, RobotSpec

SHIFT = 4  # fixed-point bits for cv2 drawing: 1/16 px precision
_SCALE = 1 << SHIFT


def to_cv_points(grid: MapGrid, xy: np.ndarray) -> np.ndarray:
    """World xy (..., 2) -> fixed-point OpenCV (x=col, y=row) coordinates, pixel centres at integers."""
    rows, cols = grid.shape
    ppm = grid.pixels_per_metre
    xy = np.asarray(xy, dtype=np.float64)
    u = cols / 2 + xy[..., 0] * ppm - 0.5
    v = rows / 2 - xy[..., 1] * ppm - 0.5
    return np.round(np.stack([u, v], axis=-1) * _SCALE).astype(np.int32)


def fill_polygons(image: np.ndarray, grid: MapGrid, polygons: Iterable[np.ndarray], value: float) -> np.ndarray:
    """Fill world-frame polygons into ``image`` in place with ``value``."""
    # One call per polygon: a single fillPoly over several polygons leaves their overlaps unfilled (even-odd rule).
    for poly in polygons:
        cv2.fillPoly(image, [to_cv_points(grid, poly)], value, lineType=cv2.LINE_8, shift=SHIFT)
    return image


def rasterize_obstacles(grid: MapGrid, polygons: Iterable[np.ndarray]) -> np.ndarray:
    """Occupancy (uint8, 1 = obstacle) of walls, dividers and corners."""
    return fill_polygons(np.zeros(grid.shape, np.uint8), grid, polygons, 1)


def object_polygons(poses: np.ndarray) -> np.ndarray:
    """(n, 4, 2) footprints of objects from (n, >=4) poses x, y, z, yaw."""
    poses = np.asarray(poses).reshape(-1, poses.shape[-1] if np.ndim(poses) > 1 else 4)
    corners = np.array([(-1, -1), (1, -1), (1, 1), (-1, 1)], dtype=float) * OBJECT_HALF
    c, s = np.cos(poses[:, 3]), np.sin(poses[:, 3])
    rot = np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)  # (n, 2, 2)
    return poses[:, None, :2] + np.einsum("nij,kj->nki", rot, corners)


def robot_footprint(spec: RobotSpec, pose: tuple[float, float, float], carrying: bool) -> list[np.ndarray]:
    """Polygons covering a robot (base rectangle, backpack disk as a polygon, and a carried object)."""
    x, y, h = pose
    fwd = np.array([math.cos(h), math.sin(h)])
    left = np.array([-math.sin(h), math.cos(h)])
    origin = np.array([x, y])

    def frame(points: np.ndarray) -> np.ndarray:
        return origin + points[:, :1] * fwd + points[:, 1:] * left

    rect = np.array([(BACKPACK_OFFSET, -HALF_WIDTH), (BACKPACK_OFFSET + spec.base_length, -HALF_WIDTH),
                     (BACKPACK_OFFSET + spec.base_length, HALF_WIDTH), (BACKPACK_OFFSET, HALF_WIDTH)])  # fmt: skip
    angles = np.linspace(0, 2 * math.pi, 24, endpoint=False)
    disk = np.stack([BACKPACK_OFFSET + BACKPACK_RADIUS * np.cos(angles), BACKPACK_RADIUS * np.sin(angles)], axis=1)
    polys = [frame(rect), frame(disk)]
    if carrying:
        cf = spec.carry_forward
        cube = np.array([(cf - OBJECT_HALF, -OBJECT_HALF), (cf + OBJECT_HALF, -OBJECT_HALF),
                         (cf + OBJECT_HALF, OBJECT_HALF), (cf - OBJECT_HALF, OBJECT_HALF)])  # fmt: skip
        polys.append(frame(cube))
    return polys


def draw_polyline(image: np.ndarray, grid: MapGrid, path: np.ndarray, color, thickness: int = 1) -> None:
    """Draw a world-frame polyline (for pictures, not for observations)."""
    pts = to_cv_points(grid, np.asarray(path)[~np.isnan(np.asarray(path)).any(axis=1)])
    if len(pts) >= 2:
        cv2.polylines(image, [pts], False, color, thickness, lineType=cv2.LINE_AA, shift=SHIFT)
