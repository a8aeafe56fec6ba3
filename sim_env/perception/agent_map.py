"""Each robot's own map: what it has seen (overhead classes, obstacle occupancy) and the planner built on it.

With ``partial_observations=False`` every robot's map is the ground truth (``GroundTruthMap``); otherwise it is
filled from the robot's own camera (``CameraMap``, docs/behaviour.md#camera-and-maps). Both answer the same
questions, so movement, partial rewards and observations do not care which one they use.
"""

from __future__ import annotations

import numpy as np

from sim_env.geometry.grid import MapGrid
from sim_env.perception.camera import CellCapture, LayeredCapture
from sim_env.planning.planner import PathPlanner
from sim_env.profiling import Profiler
from sim_env.robots.spec import HALF_WIDTH


class GroundTruthMap:
    """The true obstacle layout; planners are shared between robots of the same radius."""

    def __init__(self, grid: MapGrid, occupancy: np.ndarray, static_overhead: np.ndarray, planners: dict,
                 radius: float, profiler: Profiler | None = None):  # fmt: skip
        self.grid = grid
        self.profiler = profiler
        self.occupancy = occupancy
        self.overhead = static_overhead
        self.radius = radius
        self._planners = planners

    @property
    def planner(self) -> PathPlanner:
        planner = self._planners.get(self.radius)
        if planner is None:
            planner = self._planners[self.radius] = PathPlanner(self.grid, self.occupancy, self.radius,
                                                                        HALF_WIDTH, self.profiler)  # fmt: skip
        return planner

    def integrate(self, capture: CellCapture | LayeredCapture) -> None:
        """Ground truth needs no updates."""


class CameraMap:
    """A robot's map built from its own captures: the last observation of a cell wins; obstacles accumulate."""

    def __init__(self, grid: MapGrid, radius: float, profiler: Profiler | None = None):
        self.grid = grid
        self.radius = radius
        self.profiler = profiler
        self.overhead = np.zeros(grid.shape, np.float32)  # 0 = unknown
        self.occupancy = np.zeros(grid.shape, np.uint8)
        self._planner: PathPlanner | None = None

    @property
    def planner(self) -> PathPlanner:
        """The planner on the current occupancy, rebuilt only after the occupancy changed."""
        if self._planner is None:
            self._planner = PathPlanner(self.grid, self.occupancy, self.radius, HALF_WIDTH, self.profiler)
        return self._planner

    def integrate(self, capture: CellCapture | LayeredCapture) -> None:
        """Write a capture: per cell the highest point of this frame wins and overwrites what was there."""
        overhead = self.overhead.ravel()
        occupancy = self.occupancy.ravel()
        for cells, values, obstacle in capture.layers(self.grid):
            overhead[cells] = values
            obstacle_cells = cells[obstacle]
            # Obstacle evidence accumulates; the planner is rebuilt only when it grows.
            if len(obstacle_cells) and not occupancy[obstacle_cells].all():
                occupancy[obstacle_cells] = 1
                self._planner = None
