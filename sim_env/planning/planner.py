"""Configuration space and 8-connected shortest paths on one robot's occupancy map.

A `PathPlanner` is rebuilt at every map update, so construction only does two small dilations;
the nearest-free-cell transform and the per-source distance images are computed on first use
and cached for the planner's lifetime.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from functools import lru_cache
from itertools import pairwise

import cv2
import numpy as np
from scipy.ndimage import distance_transform_edt

from sim_env.errors import InvalidArgumentError, NoFreeSpaceError
from sim_env.geometry.grid import XY, MapGrid, disk
from sim_env.planning.grid_search import grid_shortest_paths, line_is_free, predecessor_path
from sim_env.profiling import Profiler

# Douglas-Peucker tolerance in pixels for simplifying the dense pixel path.
SIMPLIFY_TOLERANCE_PX = 1.0
# Distance images kept per planner (each is rows x cols float32).
SEARCH_CACHE_SIZE = 8
# Snapping a blocked cell first searches a window of this half-size (cells) around it; batches with more blocked
# cells than WINDOWED_SNAPS use one transform of the whole region instead.
SNAP_WINDOW = 8
WINDOWED_SNAPS = 8
_NOT_RECORDING = Profiler()  # for planners made outside an env: never records


@lru_cache(maxsize=16)
def disk_kernel(radius_px: int) -> np.ndarray:
    """Euclidean disk structuring element (``disk``) as a read-only uint8 array for cv2."""
    kernel = disk(radius_px)
    kernel.setflags(write=False)
    return kernel


def dilate(occupancy: np.ndarray, radius_px: int) -> np.ndarray:
    """Bool mask of the cells within `radius_px` (Euclidean disk) of an occupied cell."""
    return cv2.dilate(occupancy, disk_kernel(radius_px)).astype(bool)


def segment_is_free(free: np.ndarray, start: tuple[int, int], end: tuple[int, int]) -> bool:
    """Whether every cell of the Bresenham lines between pixels `start` and `end` is free.

    Bresenham picks different cells at ties depending on the direction, so both directions are
    checked: a segment judged free then stays free whichever way it is rasterised later.
    """
    r0, c0, r1, c1 = int(start[0]), int(start[1]), int(end[0]), int(end[1])
    rows, cols = free.shape
    if not (0 <= r0 < rows and 0 <= r1 < rows and 0 <= c0 < cols and 0 <= c1 < cols):
        raise InvalidArgumentError(f"segment ends {(r0, c0)} and {(r1, c1)} must lie inside the {rows} x {cols} grid")
    return line_is_free(free, r0, c0, r1, c1) and line_is_free(free, r1, c1, r0, c0)


def drop_redundant_vertices(vertices: np.ndarray, free: np.ndarray) -> np.ndarray:
    """Greedily drop polyline vertices (K, 2 pixel indices) whose neighbours see each other in `free`.

    Walks from the target end: a vertex is kept only when the line from the last kept vertex to
    the vertex after it crosses a non-free cell. Returns the kept vertices in source -> target order.
    """
    reverse = vertices[::-1]
    kept = [reverse[0]]
    for k in range(1, len(reverse) - 1):
        if not segment_is_free(free, kept[-1], reverse[k + 1]):
            kept.append(reverse[k])
    kept.append(reverse[-1])
    return np.array(kept[::-1])


def simplify_pixel_path(dense: np.ndarray, free: np.ndarray) -> np.ndarray:
    """Douglas-Peucker simplification of a dense 8-connected path, keeping every segment free.

    Douglas-Peucker may cut a corner by up to the tolerance and so clip a blocked cell; such a
    segment is replaced by the dense sub-path it stands for, which is free cell by cell.
    """
    if len(dense) < 3:
        return dense
    # OpenCV's Douglas-Peucker (the same algorithm as skimage's approximate_polygon, hundreds of times faster).
    simplified = cv2.approxPolyDP(dense.reshape(-1, 1, 2).astype(np.int32), SIMPLIFY_TOLERANCE_PX, False)
    simplified = simplified.reshape(-1, 2)
    # The simplified vertices are a subsequence of the (self-avoiding) dense path: recover their indices.
    cols = free.shape[1]
    position = {cell: k for k, cell in enumerate((dense[:, 0] * cols + dense[:, 1]).tolist())}
    kept_idx = sorted({position[cell] for cell in (simplified[:, 0] * cols + simplified[:, 1]).tolist()})
    pieces = [dense[kept_idx[:1]]]
    for a, b in pairwise(kept_idx):
        if segment_is_free(free, dense[a], dense[b]):
            pieces.append(dense[b : b + 1])
        else:
            pieces.append(dense[a + 1 : b + 1])
    return drop_redundant_vertices(np.concatenate(pieces), free)


def nearest_free_in_window(free: np.ndarray, i: int, j: int, bounds: tuple[int, int, int, int],
                           half: int = SNAP_WINDOW) -> tuple[int, int] | None:  # fmt: skip
    """The nearest free cell of cell (i, j) as scipy's distance transform of ``~free[bounds]`` picks it, or None
    when ``free`` has no free cell within ``bounds`` (row start, row stop, column start, column stop).

    Transforms windows of half-size ``half``, 2 x ``half``, ... around the cell: a window holds every cell within
    its half-size of (i, j), so once its nearest free cell lies that close, no cell outside is nearer or as near,
    and the transform's choice among equally near cells depends on those cells alone.
    """
    while True:
        r0, r1 = max(i - half, bounds[0]), min(i + half + 1, bounds[1])
        c0, c1 = max(j - half, bounds[2]), min(j + half + 1, bounds[3])
        whole = (r0, r1, c0, c1) == tuple(bounds)
        window = free[r0:r1, c0:c1]
        if window.any():
            nearest = distance_transform_edt(~window, return_distances=False, return_indices=True)
            ni, nj = int(nearest[0, i - r0, j - c0]) + r0, int(nearest[1, i - r0, j - c0]) + c0
            if whole or (ni - i) ** 2 + (nj - j) ** 2 <= half * half:
                return ni, nj
        elif whole:
            return None
        half *= 2


class PathPlanner:
    """Configuration spaces, nearest-free snapping, distance images and shortest paths for one map.

    Args:
        grid: the global map grid.
        occupancy: (rows, cols) uint8/bool, 1 where an obstacle was observed; unobserved cells count as free.
        robot_radius: metres; obstacles are inflated by floor(radius * ppm) pixels.
        half_width: metres; the room is shrunk by it and the thin c-space inflates obstacles by
            ceil(half_width * ppm) pixels.
        profiler: the env's, which times the searches as the ``paths`` stage while recording.
    """

    def __init__(self, grid: MapGrid, occupancy: np.ndarray, robot_radius: float, half_width: float = 0.03,
                 profiler: Profiler | None = None):  # fmt: skip
        if occupancy.shape != grid.shape:
            raise InvalidArgumentError(f"occupancy shape {occupancy.shape} does not match the grid shape {grid.shape}")
        self.grid = grid
        ppm = grid.pixels_per_metre
        occ = np.ascontiguousarray(occupancy, dtype=np.uint8)
        room = grid.room_mask(half_width)
        self._free = room & ~dilate(occ, math.floor(robot_radius * ppm))
        # Unlike the reference, the thin c-space keeps the room mask, so the shortcut never leaves the room.
        self._thin_free = room & ~dilate(occ, math.ceil(half_width * ppm))
        self._free.setflags(write=False)
        self._thin_free.setflags(write=False)
        self._region = grid.room_slice
        self._nearest: np.ndarray | None = None
        self._nearest_in_region: np.ndarray | None = None
        # Bounded LRU: a long episode asks for thousands of distinct sources (one per decision); frequently used
        # sources such as the receptacle stay, the rest are evicted so memory stays flat.
        self._cache: OrderedDict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = OrderedDict()
        self._region_free: np.ndarray | None = None  # contiguous, for the search kernel
        self._profiler = profiler or _NOT_RECORDING

    @property
    def free(self) -> np.ndarray:
        """Read-only bool c-space, True where the robot centre may be."""
        return self._free

    @property
    def thin_free(self) -> np.ndarray:
        """Read-only bool thin c-space (obstacles inflated by the half width), for the straight shortcut."""
        return self._thin_free

    def snap(self, xy: XY) -> tuple[int, int]:
        """Pixel (i, j) of the free c-space cell nearest to the cell holding xy."""
        # One point, several times a decision: Python ints throughout, as world_to_pixel converts them.
        i, j = self.grid.cell(xy if isinstance(xy, tuple) else (float(xy[0]), float(xy[1])))
        if self._free[i, j]:  # a free cell is its own nearest (the usual case)
            return i, j
        return self._nearest_of(i, j)

    def snap_many(self, xy: XY) -> tuple[np.ndarray, np.ndarray]:
        """Vectorised ``snap``: (i, j) index arrays of the nearest free cells of points (..., 2)."""
        i, j = self.grid.world_to_pixel(xy)
        if np.all(self._free[i, j]):  # no transform needed
            return i, j
        return self._nearest_of(i, j)

    def _nearest_of(self, i, j):
        """The nearest free cells of cells (i, j): those of scipy's Euclidean distance transform of ``~free``.

        A few blocked cells (the usual case: a selected point on an obstacle) are each answered from the transform
        of a small window around them, grown until it must hold the nearest free cell; the transform's choice among
        equally near cells depends only on them, so this gives the whole transform's answer (a test holds it to
        that) at a fraction of its cost. Larger batches use the transform, computed once per planner.
        """
        if not self._free.any():
            raise NoFreeSpaceError("the configuration space has no free cell")
        if np.ndim(i) == 0:
            return self._nearest_in_window(int(i), int(j))
        blocked = np.flatnonzero(~self._free[i, j])
        if len(blocked) > WINDOWED_SNAPS:
            return self._nearest_from_transform(i, j)
        ni, nj = np.array(i, dtype=np.intp), np.array(j, dtype=np.intp)  # a free cell is its own nearest
        flat_i, flat_j = ni.reshape(-1), nj.reshape(-1)
        for k in blocked.tolist():
            flat_i[k], flat_j[k] = self._nearest_in_window(int(flat_i[k]), int(flat_j[k]))
        return ni, nj

    def _nearest_in_window(self, i: int, j: int) -> tuple[int, int]:
        """The transform's nearest free cell of cell (i, j); cells in the room region search the region only."""
        if self._free[i, j]:
            return i, j
        rows, cols = self._region
        if rows.start <= i < rows.stop and cols.start <= j < cols.stop:
            bounds = (rows.start, rows.stop, cols.start, cols.stop)
            half = SNAP_WINDOW
        else:  # every free cell is in the region: the window starts out reaching past its border
            bounds = (0, self._free.shape[0], 0, self._free.shape[1])
            gap = max(rows.start - i, i - rows.stop + 1, cols.start - j, j - cols.stop + 1)
            half = gap + SNAP_WINDOW
        nearest = nearest_free_in_window(self._free, i, j, bounds, half)
        if nearest is None:  # no free cell where this cell's nearest could be: only the whole transform knows
            ni, nj = self._nearest_from_transform(np.intp(i), np.intp(j))
            return int(ni), int(nj)
        return nearest

    def _nearest_from_transform(self, i, j):
        """The nearest free cells of cells (i, j), from a Euclidean distance transform computed once per planner.

        Every free cell lies in the room region, so cells inside it take the transform of the region alone (about
        a quarter of the grid, and the same indices as over the whole grid); only cells outside need the whole.
        """
        rows, cols = self._region
        inside = (i >= rows.start) & (i < rows.stop) & (j >= cols.start) & (j < cols.stop)
        if np.all(inside):
            if self._nearest_in_region is None:
                # Indices of the nearest zero of ~free, i.e. of the nearest free cell, for every pixel.
                nearest = distance_transform_edt(~self._free[self._region], return_distances=False,
                                                 return_indices=True)  # fmt: skip
                self._nearest_in_region = nearest + np.array([rows.start, cols.start])[:, None, None]
            nearest, i, j = self._nearest_in_region, i - rows.start, j - cols.start
        else:
            if self._nearest is None:
                self._nearest = distance_transform_edt(~self._free, return_distances=False, return_indices=True)
            nearest = self._nearest
        return nearest[0, i, j], nearest[1, i, j]

    def distances_to(self, source_xy: XY, points: np.ndarray) -> np.ndarray:
        """Shortest-path metres from the snapped source to each snapped point (n, 2); inf when unreachable."""
        return self.distance_image(source_xy)[self.snap_many(np.asarray(points, dtype=np.float64))]

    def distance_image(self, source_xy: XY) -> np.ndarray:
        """Read-only float32 (rows, cols) shortest-path distances in metres from the snapped source.

        Non-free and unreachable cells are inf. Cached per snapped source cell.
        """
        return self._search(self.snap(source_xy))[0]

    def distance(self, source_xy: XY, target_xy: XY) -> float:
        """Shortest-path distance in metres between the snapped source and target; inf if unreachable."""
        return float(self.distance_image(source_xy)[self.snap(target_xy)])

    def shortest_path(self, source_xy: XY, target_xy: XY) -> np.ndarray:
        """World waypoints (K >= 2, 2) from exactly source_xy to exactly target_xy.

        A straight segment when its pixels are free in the thin c-space, otherwise the simplified
        8-connected shortest path between the snapped ends; [source, target] when none exists.
        """
        source = np.asarray(source_xy, dtype=np.float64)
        target = np.asarray(target_xy, dtype=np.float64)
        straight = np.stack([source, target])
        if segment_is_free(self._thin_free, self.grid.world_to_pixel(source), self.grid.world_to_pixel(target)):
            return straight
        pixels = self._pixel_path(self.snap(source), self.snap(target))
        if pixels is None or len(pixels) < 2:
            return straight
        path = self.grid.pixel_to_world(pixels[:, 0], pixels[:, 1])
        path[0], path[-1] = source, target
        return path

    def _pixel_path(self, source: tuple[int, int], target: tuple[int, int]) -> np.ndarray | None:
        """Simplified pixel waypoints (K, 2) from source to target cell, or None when unreachable."""
        distances, predecessors = self._search(source)
        if not np.isfinite(distances[target]):
            return None
        rows, cols = self._region
        width = cols.stop - cols.start
        node = (target[0] - rows.start) * width + (target[1] - cols.start)
        dense = predecessor_path(predecessors, node, width, rows.start, cols.start)
        return simplify_pixel_path(dense, self._free)

    def _search(self, source: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
        """Distance image (m) and predecessors (region-flat) from a free source cell, cached per planner."""
        with self._profiler.stage("paths"):
            return self._cached_search(source)

    def _cached_search(self, source: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
        cached = self._cache.get(source)
        if cached is not None:
            self._cache.move_to_end(source)
            return cached
        rows, cols = self._region
        if self._region_free is None:
            self._region_free = np.ascontiguousarray(self._free[self._region])
        # Only the room region can be free; searching it alone is much cheaper than the padded grid.
        dist, predecessors = grid_shortest_paths(self._region_free, source[0] - rows.start, source[1] - cols.start)
        distances = np.full(self.grid.shape, np.inf, dtype=np.float32)
        distances[self._region] = dist / self.grid.pixels_per_metre
        distances.setflags(write=False)
        self._cache[source] = (distances, predecessors)
        if len(self._cache) > SEARCH_CACHE_SIZE:
            self._cache.popitem(last=False)
        return distances, predecessors
