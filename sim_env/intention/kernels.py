"""Compiled path rasterisation for the intention encodings (numba): one call draws a whole path.

Per segment it walks the same Bresenham line as ``skimage.draw.line`` and writes the same values as
``np.linspace`` would, max-combined into the image; a test holds it against the numpy/skimage formulation.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from sim_env.mapping.bresenham import line_cell, line_start, line_step


@njit(cache=True, nogil=True)
def _write(image, r, c, value):
    v = min(max(value, 0.0), 1.0)
    v32 = np.float32(v)
    if v32 > image[r, c]:
        image[r, c] = v32


@njit(cache=True, nogil=True)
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
