"""A rendered depth and segmentation frame turned into map cells (numba), in one pass over its pixels.

Per pixel: the depth from the buffer, the world point on the pixel's ray, its cell and class; per cell the highest
point of the frame wins (docs/behaviour.md#camera-and-maps). The arithmetic follows the numpy expressions it replaced
operation by operation (float32 depth, float64 points rounded to float32), so the cells and values are the same bit
for bit; a frame of 43 000 pixels takes a fraction of a millisecond instead of about 1.5 ms.
"""

from __future__ import annotations

from typing import NamedTuple, Protocol

import numpy as np

from sim_env.geometry.grid import MapGrid, cell_index
from sim_env.jit import kernel


class CameraRays(NamedTuple):
    """The rays of a frame's pixels: the camera frame (world, float64) and each pixel's tangent offsets."""

    eye: np.ndarray  # (3,)
    forward: np.ndarray  # (3,) unit vectors
    right: np.ndarray
    up: np.ndarray
    tangent_u: np.ndarray  # (N,) float32, row-major as PyBullet returns images
    tangent_v: np.ndarray
    near: float
    far: float


class ClassValues(Protocol):
    """Body id + 1 -> the overhead class value and whether it is obstacle evidence (entry 0: unknown)."""

    values: np.ndarray  # (B,) float32
    obstacle: np.ndarray  # (B,) bool


def frame_cells(buffer: np.ndarray, seg: np.ndarray, rays: CameraRays, classes: ClassValues, grid: MapGrid
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
    """(cells, values, obstacle) of the highest point per map cell of a rendered frame (see ``_frame_cells``)."""
    rows, cols = grid.shape
    return _frame_cells(buffer, seg, rays.tangent_u, rays.tangent_v, rays.eye, rays.forward, rays.right, rays.up,
                        rays.near, rays.far, classes.values, classes.obstacle, rows, cols,
                        float(grid.pixels_per_metre))  # fmt: skip


@kernel()
def _frame_cells(buffer, seg, tu, tv, eye, forward, right, up, near, far, class_values, class_obstacle, rows, cols,
                ppm):  # fmt: skip
    """(cells, values, obstacle) of the highest point per map cell of a rendered frame.

    buffer (N,) float32 depth buffer in [0, 1]; seg (N,) int32 body ids (-1: background); tu, tv (N,) float32
    tangent offsets of the pixel rays; eye, forward, right, up (3,) float64 camera frame; class_values (B,) float32
    and class_obstacle (B,) bool indexed by body id + 1 (ids past the table read as unknown, entry 0). Rays that hit
    nothing within the far plane are written as unknown (0) at their far point and are no obstacle evidence. On
    equal heights the later pixel wins; cells come out in increasing order.
    """
    n = len(buffer)
    f32_far = np.float32(far)
    f32_span = np.float32(far - near)
    f32_product = np.float32(far * near)
    f32_far_limit = np.float32(far * 0.9999)
    num_cells = rows * cols
    best = np.full(num_cells, -np.inf)
    winner = np.full(num_cells, -1, np.int64)
    pixel_value = np.empty(n, np.float32)
    pixel_obstacle = np.empty(n, np.bool_)
    size = len(class_values)
    for k in range(n):
        depth = f32_product / (f32_far - f32_span * buffer[k])  # float32 throughout
        d = np.float64(depth)
        t_u = np.float64(tu[k])
        t_v = np.float64(tv[k])
        x = np.float32(eye[0] + d * (forward[0] + t_u * right[0] + t_v * up[0]))
        y = np.float32(eye[1] + d * (forward[1] + t_u * right[1] + t_v * up[1]))
        z = np.float32(eye[2] + d * (forward[2] + t_u * right[2] + t_v * up[2]))
        index = seg[k] + 1
        if index < 0:
            index = 0
        if index >= size:
            index = 0
        if seg[k] < 0 or depth >= f32_far_limit:
            pixel_value[k] = 0.0
            pixel_obstacle[k] = False
        else:
            pixel_value[k] = class_values[index]
            pixel_obstacle[k] = class_obstacle[index]
        i, j = cell_index(np.float64(x), np.float64(y), rows, cols, ppm)
        c = i * cols + j
        if z >= best[c]:
            best[c] = z
            winner[c] = k
    count = 0
    for c in range(num_cells):
        if winner[c] >= 0:
            count += 1
    cells = np.empty(count, np.int64)
    values = np.empty(count, np.float32)
    obstacle = np.empty(count, np.bool_)
    m = 0
    for c in range(num_cells):
        k = winner[c]
        if k >= 0:
            cells[m] = c
            values[m] = pixel_value[k]
            obstacle[m] = pixel_obstacle[k]
            m += 1
    return cells, values, obstacle


@kernel()
def points_to_cells(points, rows, cols, ppm):
    """Flat map cells (N,) of world points (N, 2): ``MapGrid.world_to_pixel`` (float64 arithmetic, clipped to
    the array) in one pass, without its numpy temporaries."""
    out = np.empty(len(points), np.int64)
    for n in range(len(points)):
        i, j = cell_index(np.float64(points[n, 0]), np.float64(points[n, 1]), rows, cols, ppm)
        out[n] = i * cols + j
    return out
