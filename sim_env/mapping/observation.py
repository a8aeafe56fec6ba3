"""Per-agent observations: global channel maps cropped into egocentric 96 x 96 stacks with one affine warp.

Channel order is declared once, by name (:func:`channel_names`). Values (reference §5.6):
- ``overhead``: 0 unknown, 1/8 floor, 2/8 obstacle, 3/8 receptacle, 4/8 object, (5 + g)/8 a robot of group g;
- ``agents``: robot footprints, 1.0 (0.5 for a lifting robot that is not carrying; carrying extends the footprint);
- ``receptacle_distance``: 0.25 x shortest-path metres to the receptacle, minus the crop's minimum (foraging only);
- ``agent_distance``: 0.25 x shortest-path metres from the agent, minus the crop's minimum.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import cv2
import numpy as np

from sim_env.mapping.raster import fill_polygons, object_polygons, robot_footprint
from sim_env.world.objects import ObjectStatus

if TYPE_CHECKING:
    from sim_env.core import Simulation
    from sim_env.robots.robot import Robot

FLOOR, OBSTACLE, RECEPTACLE, OBJECT = 1 / 8, 2 / 8, 3 / 8, 4 / 8
DISTANCE_SCALE = 0.25


def robot_group_value(group: int) -> float:
    return (5 + group) / 8


def channel_names(has_receptacle: bool) -> tuple[str, ...]:
    """The observation channels in order, for a task with or without a receptacle."""
    names = ["overhead", "agents"]
    if has_receptacle:
        names.append("receptacle_distance")
    names.append("agent_distance")
    return tuple(names)


def egocentric_affine(grid_shape: tuple[int, int], ppm: int, pose: tuple[float, float, float], size: int) -> np.ndarray:
    """2x3 map from egocentric crop pixels (col, row) to global-map pixels, for ``cv2.WARP_INVERSE_MAP``.

    The crop is centred on the agent (which sits on the corner between the four central pixels) and rotated so the
    agent faces up (row 0 is ahead).
    """
    rows, cols = grid_shape
    x, y, h = pose
    s, c = math.sin(h), math.cos(h)
    half = size / 2 - 0.5
    return np.array([
        [s, -c, cols / 2 + x * ppm - half * s + half * c - 0.5],
        [c, s, rows / 2 - y * ppm - half * c - half * s - 0.5],
    ])  # fmt: skip


def crop(stack: np.ndarray, grid_shape, ppm: int, pose, size: int) -> np.ndarray:
    """Warp a (H, W, C) global stack into a (size, size, C) egocentric crop (nearest neighbour, zero fill)."""
    m = egocentric_affine(grid_shape, ppm, pose, size)
    out = cv2.warpAffine(stack, m, (size, size), flags=cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP,
                         borderMode=cv2.BORDER_CONSTANT, borderValue=0)  # fmt: skip
    return out.reshape(size, size, -1)


class GroundTruthObserver:
    """Builds observations from the true scene (``partial_observations=False``)."""

    def __init__(self, sim: Simulation):
        self.sim = sim
        self.names = channel_names(sim.has_receptacle)

    def reset(self) -> None:
        sim = self.sim
        grid = sim.grid
        static = np.zeros(grid.shape, np.float32)
        room = sim.layout.room
        fill_polygons(static, grid, [np.array([(room.xmin, room.ymin), (room.xmax, room.ymin),
                                              (room.xmax, room.ymax), (room.xmin, room.ymax)])], FLOOR)  # fmt: skip
        fill_polygons(static, grid, sim.layout.obstacle_polygons(), OBSTACLE)
        if sim.has_receptacle:
            rx, ry = sim.layout.receptacle
            h = 0.075
            fill_polygons(static, grid, [np.array([(rx - h, ry - h), (rx + h, ry - h), (rx + h, ry + h),
                                                  (rx - h, ry + h)])], RECEPTACLE)  # fmt: skip
        self.static_overhead = static
        self._receptacle_images: dict[float, np.ndarray] = {}

    def global_maps(self) -> tuple[np.ndarray, np.ndarray]:
        """The overhead and agent maps in the global frame."""
        sim = self.sim
        grid = sim.grid
        overhead = self.static_overhead.copy()
        available = sim.objects.available()
        if len(available):
            fill_polygons(overhead, grid, list(object_polygons(sim.objects.poses(available))), OBJECT)
        agents = np.zeros(grid.shape, np.float32)
        for r in sim.robots:
            polys = robot_footprint(r.spec, r.pose(), r.carrying)
            fill_polygons(overhead, grid, polys, robot_group_value(r.group))
            value = r.type.agent_map_value(r)
            # max-combine: draw into a scratch layer so overlapping robots keep the larger value
            layer = fill_polygons(np.zeros(grid.shape, np.float32), grid, polys, value)
            np.maximum(agents, layer, out=agents)
        return overhead, agents

    def _distance_channel(self, image: np.ndarray) -> np.ndarray:
        finite = np.isfinite(image)
        out = np.where(finite, image, image[finite].max() if finite.any() else 0.0).astype(np.float32)
        return out * DISTANCE_SCALE

    def receptacle_distance(self, robot: Robot) -> np.ndarray:
        planner = self.sim.planner_for(robot)
        key = id(planner)
        image = self._receptacle_images.get(key)
        if image is None:
            image = self._distance_channel(planner.distance_image(self.sim.layout.receptacle))
            self._receptacle_images[key] = image
        return image

    def observe(self, robot: Robot) -> np.ndarray:
        """The (C, 96, 96) float32 observation of ``robot`` now."""
        sim = self.sim
        overhead, agents = self.global_maps()
        pose = robot.pose()
        layers = [overhead, agents]
        distance_layers = []
        if sim.has_receptacle:
            distance_layers.append(self.receptacle_distance(robot))
        planner = sim.planner_for(robot)
        distance_layers.append(self._distance_channel(planner.distance_image(pose[:2])))
        stack = np.stack(layers + distance_layers, axis=-1)
        size = sim.config.action_map_size
        out = crop(stack, sim.grid.shape, sim.grid.pixels_per_metre, pose, size)
        obs = np.ascontiguousarray(out.transpose(2, 0, 1))
        for c in range(len(layers), obs.shape[0]):
            obs[c] -= obs[c].min()
        return obs

    def state(self) -> np.ndarray:
        """A (2, H, W) global ground-truth map: overhead and agent channels."""
        overhead, agents = self.global_maps()
        return np.stack([overhead, agents])


__all__ = ["OBJECT", "OBSTACLE", "GroundTruthObserver", "ObjectStatus", "channel_names", "crop", "egocentric_affine"]
