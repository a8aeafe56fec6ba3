"""Compiled path kernels for the intentions (numba): one call draws a whole path, or splits it at the sender.

Per segment it walks the same Bresenham line as ``skimage.draw.line`` and writes the same values as
``np.linspace`` would, max-combined into the image; a test holds it against the numpy/skimage formulation.
"""

from __future__ import annotations

import math

import numpy as np

from sim_env.geometry.bresenham import line_cell, line_start, line_step
from sim_env.geometry.grid import cell_index
from sim_env.jit import kernel


@kernel()
def _write(image, r, c, value):
    v = min(max(value, 0.0), 1.0)
    v32 = np.float32(v)
    if v32 > image[r, c]:
        image[r, c] = v32


@kernel()
def draw_path(image, pixels, values_at_vertices, constant, use_constant):
    """Max-combine one path into ``image`` (float32, (rows, cols)).

    Args:
        pixels: (K, 2) int64 (row, col) vertices; values_at_vertices: (K,) float64 ramp values at the vertices.
        constant, use_constant: with ``use_constant`` every pixel gets ``constant`` instead of the ramp.

    Each segment's last pixel is left to the next segment (except on the last one); values are clipped to [0, 1].
    """
    last = len(pixels) - 2
    for k in range(len(pixels) - 1):
        r0, c0 = pixels[k, 0], pixels[k, 1]
        r1, c1 = pixels[k + 1, 0], pixels[k + 1, 1]
        dr, dc = abs(r1 - r0), abs(c1 - c0)
        count = max(dr, dc) + 1
        keep = count if k == last else count - 1
        start, stop = values_at_vertices[k], values_at_vertices[k + 1]
        step = (stop - start) / (count - 1) if count > 1 else 0.0
        # Bresenham as in skimage.draw.line: iterate along the major axis.
        r, c, d, dr, dc, sr, sc, steep = line_start(r0, c0, r1, c1)
        for i in range(dc):
            if i < keep:
                row, col = line_cell(r, c, steep)
                _write(image, row, col, constant if use_constant else i * step + start)
            r, c, d = line_step(r, c, d, dr, dc, sr, sc)
        if dc < keep:  # the segment's end pixel, exactly its end value (as linspace's endpoint)
            _write(image, r1, c1, constant if use_constant else stop)


@kernel()
def draw_ramp_path(image, path, scale, constant, use_constant, pixels_per_metre):
    """Max-combine one world path (K, 2) float64 into ``image``: ``draw_path`` of its cells and ramp values.

    A vertex's cell is ``MapGrid.world_to_pixel``'s (clipped to the image) and its value 1 minus ``scale`` times
    the path length up to it, with the same floating-point operations as the numpy formulation (norms as square
    roots of summed squares, lengths accumulated in order), so the values agree bit for bit.

    Returns the box (first row, last row, first column, last column) of the vertices' cells, which holds every
    pixel drawn; an empty box, (rows, -1, cols, -1), when nothing is drawn (fewer than two vertices).
    """
    count = len(path)
    rows, cols = image.shape
    if count < 2:
        return rows, -1, cols, -1
    pixels = np.empty((count, 2), np.int64)
    values = np.empty(count)
    travelled = 0.0
    for k in range(count):
        pixels[k, 0], pixels[k, 1] = cell_index(path[k, 0], path[k, 1], rows, cols, pixels_per_metre)
        if k > 0:
            dx, dy = path[k, 0] - path[k - 1, 0], path[k, 1] - path[k - 1, 1]
            travelled += math.sqrt(dx * dx + dy * dy) * scale
        values[k] = 1.0 - travelled
    draw_path(image, pixels, values, constant, use_constant)
    return pixels[:, 0].min(), pixels[:, 0].max(), pixels[:, 1].min(), pixels[:, 1].max()


@kernel()
def nearest_segment(path, px, py):
    """Index k of the segment (path[k], path[k + 1]) of a (K >= 2, 2) float64 path closest to (px, py); later
    segments win ties. The same floating-point operations as the numpy formulation of ``broadcast``."""
    best, best_k = np.inf, 0
    for k in range(len(path) - 1):
        ax, ay = path[k, 0], path[k, 1]
        abx, aby = path[k + 1, 0] - ax, path[k + 1, 1] - ay
        length2 = abx * abx + aby * aby
        t = ((px - ax) * abx + (py - ay) * aby) / (length2 if length2 > 0 else 1.0)
        t = min(max(t, 0.0), 1.0)
        dx, dy = ax + t * abx - px, ay + t * aby - py
        dist = math.sqrt(dx * dx + dy * dy)
        if dist <= best:
            best, best_k = dist, k
    return best_k
