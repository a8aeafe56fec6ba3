"""Per-cell reduction of a rendered point cloud (numba): the highest point of each map cell, in one pass.

A rendered frame has 43 000 points; sorting them by (cell, height) cost more than a millisecond a capture.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def highest_per_cell(cells: np.ndarray, z: np.ndarray, num_cells: int) -> np.ndarray:
    """Indices of the highest point of every cell that holds points (on equal heights the later point wins)."""
    best = np.full(num_cells, -np.inf)
    winner = np.full(num_cells, -1, np.int64)
    for n in range(len(cells)):
        c = cells[n]
        if z[n] >= best[c]:
            best[c] = z[n]
            winner[c] = n
    count = 0
    for c in range(num_cells):
        if winner[c] >= 0:
            count += 1
    out = np.empty(count, np.int64)
    k = 0
    for c in range(num_cells):
        if winner[c] >= 0:
            out[k] = winner[c]
            k += 1
    return out
