"""Random placement of one episode's objects and robots (docs/behaviour.md#random-initialisation).

Objects and robots are drawn uniformly in the layout's spawn regions and redrawn (up to ``PLACEMENT_ATTEMPTS``
times) until they are clear of the obstacles, of the receptacle (objects) and of each other (robots).
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from sim_env.errors import PlacementError
from sim_env.layouts import LayoutGeometry, in_receptacle
from sim_env.layouts.base import OBJECT_HALF

PLACEMENT_ATTEMPTS = 1000
OBJECT_CLEARANCE = OBJECT_HALF * math.sqrt(2)  # an object's half-diagonal


class Placement:
    """Draws poses for one episode's layout from its ``placement`` random stream."""

    def __init__(self, layout: LayoutGeometry, rng: np.random.Generator, has_receptacle: bool):
        self.layout = layout
        self.rng = rng
        self.has_receptacle = has_receptacle
        self._obstacle_polys = [np.asarray(p, np.float32) for p in layout.obstacle_polygons(include_walls=False)]

    def clear_of_obstacles(self, xy: tuple[float, float], clearance: float) -> bool:
        pt = (float(xy[0]), float(xy[1]))
        return all(cv2.pointPolygonTest(poly, pt, True) < -clearance for poly in self._obstacle_polys)

    def object_xy(self) -> tuple[float, float]:
        """A free floor position for an object (outside the receptacle)."""
        layout = self.layout
        region = layout.spawn_region(layout.object_bounds).padded(OBJECT_HALF)
        for _ in range(PLACEMENT_ATTEMPTS):
            xy = region.sample(self.rng)
            if self.has_receptacle and in_receptacle(xy, layout.receptacle):
                continue
            if self.clear_of_obstacles(xy, OBJECT_CLEARANCE):
                return xy
        raise PlacementError(f"could not place an object in layout {layout.name!r} "
                             f"after {PLACEMENT_ATTEMPTS} attempts")  # fmt: skip

    def robot_xy(self, radius: float, placed, objects) -> tuple[float, float]:
        """A position for a robot of ``radius`` clear of the robots ``placed`` (x, y, r) and the ``objects``."""
        layout = self.layout
        region = layout.spawn_region(layout.robot_bounds).padded(radius)
        obj = np.asarray(objects).reshape(-1, 2)
        for _ in range(PLACEMENT_ATTEMPTS):
            x, y = region.sample(self.rng)
            if any(math.hypot(x - px, y - py) < radius + pr for px, py, pr in placed):
                continue
            if len(obj) and np.min(np.hypot(obj[:, 0] - x, obj[:, 1] - y)) < radius + OBJECT_CLEARANCE:
                continue
            if self.clear_of_obstacles((x, y), radius):
                return x, y
        raise PlacementError(f"could not place a robot of radius {radius:.4f} m in layout {layout.name!r} "
                             f"after {PLACEMENT_ATTEMPTS} attempts")  # fmt: skip

    def yaw(self) -> float:
        return float(self.rng.uniform(-math.pi, math.pi))
