"""Fixed-point OpenCV coordinates of world shapes, compiled (numba): the one implementation behind
``to_cv_points`` and ``to_cv_fill_points``, and the camera's
moving shapes. Many shapes cost one call, which matters on the per-step drawing paths; tests hold the kernels to the
numpy formulation, ``rint((xy * (ppm, -ppm) + centre offset) * 2**shift)`` nudged toward each vertex mean.
"""

from __future__ import annotations

import numpy as np

from sim_env.jit import kernel


@kernel()
def cv_point(x, y, pixels_per_metre, rows, cols, shift):
    """One world point in OpenCV fixed point: (col, row) in 1 / 2**shift pixels, pixel centres at integers."""
    scale = float(1 << shift)
    column = np.int32(np.rint((x * pixels_per_metre + (cols / 2 - 0.5)) * scale))
    row = np.int32(np.rint((y * -pixels_per_metre + (rows / 2 - 0.5)) * scale))
    return column, row


@kernel()
def cv_points(xy, pixels_per_metre, rows, cols, shift):
    """World points (N, 2) in OpenCV fixed point: (N, 2) int32."""
    points = np.empty((len(xy), 2), np.int32)
    for v in range(len(xy)):
        points[v, 0], points[v, 1] = cv_point(xy[v, 0], xy[v, 1], pixels_per_metre, rows, cols, shift)
    return points


@kernel()
def fill_points(vertices, sizes, pixels_per_metre, rows, cols, shift):
    """The fill points of polygons back to back in ``vertices`` (N, 2) world metres, ``sizes`` (P,) vertices
    each: (N, 2) int32, each coordinate nudged one step toward its polygon's vertex mean. Also the pixel boxes
    (P, 4) (first row, stop row, first column, stop column) their fills can touch, one pixel of slack around,
    clipped to the (rows, cols) raster."""
    points = cv_points(vertices, pixels_per_metre, rows, cols, shift)
    boxes = np.empty((len(sizes), 4), np.int64)
    start = 0
    for k in range(len(sizes)):
        stop = start + sizes[k]
        sum_x = sum_y = 0.0
        for v in range(start, stop):
            sum_x += points[v, 0]
            sum_y += points[v, 1]
        mean_x, mean_y = sum_x / sizes[k], sum_y / sizes[k]
        low_x = low_y = np.iinfo(np.int64).max
        high_x = high_y = np.iinfo(np.int64).min
        for v in range(start, stop):
            x = points[v, 0] + np.int32(np.sign(mean_x - points[v, 0]))
            y = points[v, 1] + np.int32(np.sign(mean_y - points[v, 1]))
            points[v, 0], points[v, 1] = x, y
            low_x, low_y, high_x, high_y = min(low_x, x), min(low_y, y), max(high_x, x), max(high_y, y)
        boxes[k, 0] = min(max((low_y >> shift) - 1, 0), rows)
        boxes[k, 1] = min(max((high_y >> shift) + 2, 0), rows)
        boxes[k, 2] = min(max((low_x >> shift) - 1, 0), cols)
        boxes[k, 3] = min(max((high_x >> shift) + 2, 0), cols)
        start = stop
    return points, boxes
