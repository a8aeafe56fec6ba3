"""Pure rasterisation helpers: world-frame shapes into global map grids with OpenCV (sub-pixel accurate)."""

from __future__ import annotations

from collections.abc import Iterable

import cv2
import numpy as np

from sim_env.geometry.fixed_point import cv_points, fill_points
from sim_env.geometry.grid import MapGrid

SHIFT = 4  # fixed-point bits for cv2 drawing: 1/16 px precision


def to_cv_points(grid: MapGrid, xy: np.ndarray) -> np.ndarray:
    """World xy (..., 2) -> fixed-point OpenCV (x=col, y=row) coordinates, pixel centres at integers."""
    xy = np.asarray(xy, dtype=np.float64)
    rows, cols = grid.shape
    flat = cv_points(np.ascontiguousarray(xy.reshape(-1, 2)), float(grid.pixels_per_metre), rows, cols, SHIFT)
    return flat.reshape(xy.shape)


def to_cv_fill_points(grid: MapGrid, polygons: np.ndarray) -> np.ndarray:
    """Fixed-point OpenCV points of world polygons (..., k, 2), each coordinate nudged one fixed-point step
    (1/16 px) toward its polygon's vertex mean, so a fill covers the cells whose centres lie inside."""
    polygons = np.asarray(polygons, dtype=np.float64)
    rows, cols = grid.shape
    k = polygons.shape[-2]
    flat = np.ascontiguousarray(polygons.reshape(-1, 2))
    points, _ = fill_points(flat, np.full(len(flat) // k, k), float(grid.pixels_per_metre), rows, cols, SHIFT)
    return points.reshape(polygons.shape)


def fill_polygons(image: np.ndarray, grid: MapGrid, polygons: Iterable[np.ndarray], value: float) -> np.ndarray:
    """Fill world-frame polygons into ``image`` in place: the cells whose centres lie inside get ``value``."""
    # One call per polygon: a single fillPoly over several polygons leaves their overlaps unfilled (even-odd rule).
    for poly in polygons:
        cv2.fillPoly(image, [to_cv_fill_points(grid, poly)], value, lineType=cv2.LINE_8, shift=SHIFT)
    return image


def rasterize_obstacles(grid: MapGrid, polygons: Iterable[np.ndarray]) -> np.ndarray:
    """Occupancy (uint8, 1 = obstacle) of walls, dividers and corners."""
    return fill_polygons(np.zeros(grid.shape, np.uint8), grid, polygons, 1)


def fill_convex(image: np.ndarray, grid: MapGrid, polygons: np.ndarray, value) -> np.ndarray:
    """Fill convex world-frame polygons (n, k, 2) in place (cells with centres inside), in one vectorised call."""
    for pts in to_cv_fill_points(grid, np.asarray(polygons).reshape(-1, *np.shape(polygons)[-2:])):
        cv2.fillConvexPoly(image, pts, value, lineType=cv2.LINE_8, shift=SHIFT)
    return image
