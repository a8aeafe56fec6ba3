"""Shortest-path distance images: the planner's grid search against the library routines it replaced.

    python -m benchmarks.bench_paths [--repeats N] [--output PATH]

On each layout's room (ground-truth configuration space of a lifting robot, source at a robot's position), the
milliseconds of one whole distance image by:

* ``grid_search``: ``sim_env.planning.grid_search.grid_shortest_paths`` (numba; what the planner uses);
* ``scipy``: ``scipy.sparse.csgraph.dijkstra`` on the 8-connected graph, plus building that sparse graph, which the
  planner would redo after every map change;
* ``skimage``: ``skimage.graph.MCP_Geometric`` (the same edge lengths on the grid itself).

Each row also checks that the three give the same distances (scipy's bit for bit).
"""

from __future__ import annotations

import argparse
import json
import math
import timeit
from collections.abc import Sequence
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra
from skimage.graph import MCP_Geometric

import sim_env
from benchmarks.bench_env import machine_info
from sim_env.planning.grid_search import grid_shortest_paths

DEFAULT_OUTPUT = Path("benchmarks/results/bench_paths.json")


def grid_graph(free: np.ndarray):
    """The planner's graph as scipy needs it: free cells, 8 neighbours, lengths 1 and sqrt 2 px."""
    h, w = free.shape
    rows, cols, lengths = [], [], []
    for di in (-1, 0, 1):
        for dj in (-1, 0, 1):
            if di or dj:
                both = (
                    free[max(0, -di) : h - max(0, di), max(0, -dj) : w - max(0, dj)]
                    & free[max(0, di) : h - max(0, -di) or None, max(0, dj) : w - max(0, -dj) or None]
                )
                i, j = np.nonzero(both)
                i, j = i + max(0, -di), j + max(0, -dj)
                rows.append(i * w + j)
                cols.append((i + di) * w + j + dj)
                lengths.append(np.full(len(i), math.sqrt(2) if di and dj else 1.0))
    n = h * w
    return coo_matrix((np.concatenate(lengths), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n)).tocsr()


def measure(layout: str, repeats: int) -> dict:
    env = sim_env.parallel_env(team="lifting_4", layout=layout, partial_observations=False)
    env.reset(seed=0)
    sim = env.unwrapped.sim
    planner = sim.planner_for(sim.robots[0])
    rows, cols = sim.grid.room_slice
    free = np.ascontiguousarray(planner.free[rows, cols])
    si, sj = planner.snap(sim.robots[0].pose()[:2])
    si, sj = si - rows.start, sj - cols.start
    source = si * free.shape[1] + sj
    costs = np.where(free, 1.0, np.inf)
    env.close()

    ours, _ = grid_shortest_paths(free, si, sj)
    theirs = dijkstra(grid_graph(free), directed=True, indices=source).reshape(free.shape)
    mcp, _ = MCP_Geometric(costs, fully_connected=True).find_costs([(si, sj)])

    finite = np.isfinite(theirs)

    def ms(fn) -> float:
        return 1e3 * min(timeit.repeat(fn, number=20, repeat=repeats)) / 20

    graph = grid_graph(free)
    return {
        "layout": layout,
        "free_cells": int(free.sum()),
        "grid_search_ms": ms(lambda: grid_shortest_paths(free, si, sj)),
        "scipy_search_ms": ms(lambda: dijkstra(graph, directed=True, indices=source, return_predecessors=True)),
        "scipy_graph_ms": ms(lambda: grid_graph(free)),
        "skimage_ms": ms(lambda: MCP_Geometric(costs, fully_connected=True).find_costs([(si, sj)])),
        "equal_to_scipy": bool(np.array_equal(ours, theirs)),
        "max_difference_to_skimage": float(np.max(np.abs(ours[finite] - mcp[finite]), initial=0.0)),
    }


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.bench_paths", description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=5, help="timing repeats of 20 calls; the best is reported")
    parser.add_argument("--output", type=Path, default=DEFAULT_OUTPUT, help="JSON results path")
    args = parser.parse_args(argv)
    if args.repeats < 1:
        parser.error(f"--repeats must be at least 1, got {args.repeats}")
    results = []
    header = (
        f"{'layout':14s} {'free cells':>10s} {'grid search':>12s} {'scipy':>8s} {'+ graph':>8s} {'skimage':>8s}  same"
    )
    print(header)
    for layout in sim_env.LAYOUTS:
        r = measure(layout, args.repeats)
        results.append(r)
        print(f"{layout:14s} {r['free_cells']:10d} {r['grid_search_ms']:9.3f} ms {r['scipy_search_ms']:5.3f} ms "
              f"{r['scipy_graph_ms']:5.3f} ms {r['skimage_ms']:5.3f} ms  {r['equal_to_scipy']}")  # fmt: skip
    args.output.parent.mkdir(parents=True, exist_ok=True)
    payload = {"date": datetime.now(timezone.utc).isoformat(), "machine": machine_info(), "results": results}
    args.output.write_text(json.dumps(payload, indent=2) + "\n")
    print(f"\nwrote {args.output}")
    return 0 if all(r["equal_to_scipy"] for r in results) else 1


if __name__ == "__main__":
    raise SystemExit(main())
