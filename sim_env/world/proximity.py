"""Which static obstacles could touch a robot centred in a map cell: a lookup that replaces a broadphase query.

Every moving robot checks its contacts every tick. Asking PyBullet for the bodies overlapping its box and then for
contact points with each candidate costs about 6 us a robot and tick, mostly to learn that nothing is near. The
obstacles never move, so for each cell the obstacles whose footprint lies within ``reach + CONTACT_SLACK`` of it
are found once per room and reach. A contact needs the two shapes within Bullet's 0.02 m contact threshold, so an
obstacle left out of a cell's candidates cannot be in contact with a robot centred there.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import cv2
import numpy as np

from sim_env.mapping.grid import MapGrid
from sim_env.mapping.raster import SHIFT, to_cv_fill_points

# Beyond a robot's reach: Bullet's 0.02 m contact breaking threshold, a tick of motion since the contacts were
# computed, and room to spare.
CONTACT_SLACK = 0.04
_SQUARE = np.array([(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)])


def expanded_footprint(polygon: np.ndarray, distance: float) -> np.ndarray:
    """The convex hull of ``polygon`` grown by a square of half-size ``distance`` (it contains every point within
    ``distance`` of the polygon)."""
    points = (np.asarray(polygon, dtype=np.float64)[:, None, :] + distance * _SQUARE[None]).reshape(-1, 2)
    return cv2.convexHull(points.astype(np.float32))[:, 0, :].astype(np.float64)


class ObstacleNeighbourhoods:
    """Per map cell, the obstacle bodies that a robot of a given reach centred in it could touch."""

    def __init__(self, grid: MapGrid, footprints: Sequence[tuple[int, np.ndarray]]):
        self.grid = grid
        self.footprints = list(footprints)
        self._tables: dict[float, tuple[list[list[int]], list[tuple[int, ...]]]] = {}

    def _table(self, reach: float) -> tuple[list[list[int]], list[tuple[int, ...]]]:
        """(label per cell as nested lists, candidate bodies per label), built on first use of a reach."""
        grid = self.grid
        # A cell's centre lies within half a diagonal of any point in it; a whole diagonal also covers the fill rule.
        distance = reach + CONTACT_SLACK + math.sqrt(2) / grid.pixels_per_metre
        bits = np.zeros(grid.shape, np.uint64)
        scratch = np.zeros(grid.shape, np.uint8)
        bodies = [body for body, _ in self.footprints]
        for k, (_, polygon) in enumerate(self.footprints):
            scratch[:] = 0
            cv2.fillConvexPoly(scratch, to_cv_fill_points(grid, expanded_footprint(polygon, distance)), 1,
                               lineType=cv2.LINE_8, shift=SHIFT)  # fmt: skip
            bits[scratch.astype(bool)] |= np.uint64(1) << np.uint64(k)
        masks, labels = np.unique(bits, return_inverse=True)
        candidates = [tuple(b for k, b in enumerate(bodies) if int(mask) >> k & 1) for mask in masks]
        return labels.reshape(grid.shape).tolist(), candidates

    def candidates(self, x: float, y: float, reach: float) -> tuple[int, ...] | None:
        """The obstacle bodies that could touch a robot of ``reach`` centred at (x, y); None outside the grid."""
        table = self._tables.get(reach)
        if table is None:
            if len(self.footprints) > 64:
                return None  # more obstacles than bits: the caller falls back to the broadphase
            table = self._tables[reach] = self._table(reach)
        labels, sets = table
        rows, cols = self.grid.shape
        ppm = self.grid.pixels_per_metre
        i = math.floor(rows / 2 - y * ppm)
        j = math.floor(cols / 2 + x * ppm)
        if not (0 <= i < rows and 0 <= j < cols):
            return None
        return sets[labels[i][j]]
