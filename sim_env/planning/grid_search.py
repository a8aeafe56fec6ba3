"""Single-source shortest paths on the 8-connected grid of free cells (numba), for the planner's distance images.

The planner asks for a whole distance image at every decision (the agent's own, and the receptacle's after each map
change). scipy's ``csgraph.dijkstra`` needs the grid as a sparse graph: on ``large_doors`` building it took 0.9 ms
and the search 0.48 ms here, and scikit-image's grid search (``MCP_Geometric``, the same edge lengths) 1.25 ms. This
kernel searches the grid in place in 0.16 ms (``python -m benchmarks.bench_paths``, every layout).

It is Dijkstra's algorithm with a bucket queue of width 1 px. Every step is at least 1 px long, so a cell settled
from the bucket [k, k + 1) can only improve cells in later buckets: when a bucket is reached, its cells' distances
are final, and they may be settled in any order. Each distance is the smallest sum ``d(u) + step`` over the cells
``u`` it can be reached from, the same floating-point operations as any Dijkstra, so the distances equal those of
``scipy.sparse.csgraph.dijkstra`` on the same graph bit for bit (tests/sim_env/test_planning.py). Among equally short
paths the predecessor chosen may differ.
"""

from __future__ import annotations

import math

import numpy as np

from sim_env.geometry.bresenham import line_cell, line_start, line_step
from sim_env.jit import kernel

NO_PREDECESSOR = -9999  # as scipy marks the source and unreachable cells


@kernel()
def grid_shortest_paths(free: np.ndarray, source_i: int, source_j: int) -> tuple[np.ndarray, np.ndarray]:
    """Distances (h, w) float64 in pixels from a free source cell, and predecessors (h * w,) int32 flat indices.

    A step joins two free cells among the 8 neighbours, of length 1 or sqrt(2); there is no corner-cutting check
    (a diagonal step needs only its two end cells free). Unreachable and non-free cells are inf and have
    ``NO_PREDECESSOR``, as has the source.
    """
    h, w = free.shape
    width = w + 2  # a border of blocked cells spares the bounds checks
    n = (h + 2) * width
    passable = np.zeros(n, np.bool_)
    for i in range(h):
        for j in range(w):
            passable[(i + 1) * width + j + 1] = free[i, j]
    dist = np.full(n, np.inf)
    pred = np.full(n, -1, np.int64)
    settled = np.zeros(n, np.bool_)
    # A step is under 2.5 px, so the cells waiting are in the current bucket or the next two: three bucket stacks,
    # reused in turn. A cell enters a stack at most once per neighbour that improves it.
    stacks = np.empty((3, 8 * n), np.int32)
    counts = np.zeros(3, np.int64)
    diagonal = math.sqrt(2.0)
    offsets = (-width - 1, -width, -width + 1, -1, 1, width - 1, width, width + 1)
    lengths = (diagonal, 1.0, diagonal, 1.0, 1.0, diagonal, 1.0, diagonal)
    source = (source_i + 1) * width + source_j + 1
    dist[source] = 0.0
    stacks[0, 0] = source
    counts[0] = 1
    waiting = 1
    bucket = 0
    while waiting > 0:
        b = bucket % 3
        while counts[b] > 0:
            counts[b] -= 1
            waiting -= 1
            u = stacks[b, counts[b]]
            if settled[u]:  # an entry left behind by a later improvement
                continue
            settled[u] = True
            du = dist[u]
            for t in range(8):
                v = u + offsets[t]
                if passable[v] and not settled[v]:
                    candidate = du + lengths[t]
                    if candidate < dist[v]:
                        dist[v] = candidate
                        pred[v] = u
                        target = int(candidate) % 3
                        stacks[target, counts[target]] = v
                        counts[target] += 1
                        waiting += 1
        bucket += 1
    out_dist = np.empty((h, w))
    out_pred = np.full(h * w, NO_PREDECESSOR, np.int32)
    for i in range(h):
        for j in range(w):
            k = (i + 1) * width + j + 1
            out_dist[i, j] = dist[k]
            if pred[k] >= 0:
                out_pred[i * w + j] = (pred[k] // width - 1) * w + pred[k] % width - 1
    return out_dist, out_pred


@kernel()
def line_is_free(free: np.ndarray, r0: int, c0: int, r1: int, c1: int) -> bool:
    """Whether every cell of ``skimage.draw.line(r0, c0, r1, c1)`` is free: the same Bresenham walk, without
    allocating its coordinates. Both ends must lie inside ``free``."""
    r, c, d, dr, dc, sr, sc, steep = line_start(r0, c0, r1, c1)
    for _ in range(dc):
        row, col = line_cell(r, c, steep)
        if not free[row, col]:
            return False
        r, c, d = line_step(r, c, d, dr, dc, sr, sc)
    return bool(free[r1, c1])


@kernel()
def predecessor_path(predecessors: np.ndarray, target: int, width: int, row0: int, col0: int) -> np.ndarray:
    """The cells (K, 2) (row, col) from the search's source to flat cell ``target`` of a (?, width) region whose
    first cell is (row0, col0), following ``predecessors`` back from the target (source first)."""
    count, node = 1, target
    while predecessors[node] >= 0:
        node = predecessors[node]
        count += 1
    cells = np.empty((count, 2), np.int64)
    node = target
    for k in range(count - 1, -1, -1):
        cells[k, 0] = node // width + row0
        cells[k, 1] = node % width + col0
        node = predecessors[node]
    return cells
