"""Each robot's own map: what it has seen (overhead classes, obstacle occupancy) and the planner built on it.

With ``partial_observations=False`` every robot's map is the ground truth (:class:`GroundTruthMap`); otherwise it is
filled from the robot's own camera (:class:`CameraMap`, reference §5.3 and §5.4). Both answer the same questions,
so movement, partial rewards and observations do not care which one they use.
"""

from __future__ import annotations

import numpy as np

from sim_env.mapping.camera import Capture
from sim_env.mapping.grid import MapGrid
from sim_env.mapping.planning import PathPlanner
from sim_env.robots.spec import HALF_WIDTH


class GroundTruthMap:
    """The true obstacle layout; planners are shared between robots of the same radius."""

    def __init__(self, grid: MapGrid, occupancy: np.ndarray, static_overhead: np.ndarray, planners: dict,
                 radius: float):  # fmt: skip
        self.grid = grid
        self.occupancy = occupancy
        self.overhead = static_overhead
        self.radius = radius
        self._planners = planners

    @property
    def planner(self) -> PathPlanner:
        planner = self._planners.get(self.radius)
        if planner is None:
            planner = self._planners[self.radius] = PathPlanner(self.grid, self.occupancy, self.radius, HALF_WIDTH)
        return planner

    def integrate(self, capture: Capture) -> None:
        """Ground truth needs no updates."""


class CameraMap:
    """A robot's map built from its own captures: the last observation of a cell wins; obstacles accumulate."""

    def __init__(self, grid: MapGrid, radius: float):
        self.grid = grid
        self.radius = radius
        self.overhead = np.zeros(grid.shape, np.float32)  # 0 = unknown
        self.occupancy = np.zeros(grid.shape, np.uint8)
        self._planner: PathPlanner | None = None

    @property
    def planner(self) -> PathPlanner:
        """The planner on the current occupancy, rebuilt only after the occupancy changed."""
        if self._planner is None:
            self._planner = PathPlanner(self.grid, self.occupancy, self.radius, HALF_WIDTH)
        return self._planner

    def integrate(self, capture: Capture) -> None:
        """Write a capture: per cell the highest point of this frame wins and overwrites what was there."""
        grid = self.grid
        order = np.argsort(capture.points[:, 2], kind="stable")
        i, j = grid.world_to_pixel(capture.points[order, :2])
        cells = i * grid.shape[1] + j
        # The last (highest) point per cell: first occurrence in the reversed order.
        _, first = np.unique(cells[::-1], return_index=True)
        keep = len(cells) - 1 - first
        self.overhead.ravel()[cells[keep]] = capture.values[order][keep]
        obstacle_cells = cells[capture.obstacle[order]]
        if len(obstacle_cells):
            occupancy = self.occupancy.ravel()
            if not occupancy[obstacle_cells].all():
                occupancy[obstacle_cells] = 1
                self._planner = None
