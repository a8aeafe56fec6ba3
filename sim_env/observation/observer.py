"""Per-agent observations: global channel maps cropped into egocentric 96 x 96 stacks with one affine warp.

Channel order is declared once, by name (``channel_names``). Values (docs/behaviour.md#observation-channels):
- ``overhead``: 0 unknown, 1/8 floor, 2/8 obstacle, 3/8 receptacle, 4/8 object, (5 + g)/8 a robot of group g;
- ``agents``: robot footprints, 1.0 (0.5 for a lifting robot that is not carrying; carrying extends the footprint);
- ``receptacle_distance``: 0.25 x shortest-path metres to the receptacle, minus the crop's minimum (foraging only);
- ``agent_distance``: 0.25 x shortest-path metres from the agent, minus the crop's minimum;
- then the intention inputs of ``IntentionInputs``: ``history``, ``intention``
  and the baseline ``intention_slot_*`` channels (values in [0, 1], the non-spatial ones in [-1, 1]).
"""

from __future__ import annotations

import math
import weakref
from typing import TYPE_CHECKING

import cv2
import numpy as np

from sim_env.geometry.classes import OBJECT, robot_group_value
from sim_env.geometry.raster import fill_convex
from sim_env.intention.channels import IntentionInputs, Sender
from sim_env.perception.scene_shapes import draw_footprints, object_polygons, robot_footprint
from sim_env.tasks.task import TASKS

if TYPE_CHECKING:
    from sim_env.config import EnvConfig
    from sim_env.robots.robot import Robot
    from sim_env.simulation.loop import Simulation

DISTANCE_SCALE = 0.25


def intention_inputs(config: EnvConfig) -> IntentionInputs:
    radio = config.communication
    return IntentionInputs(config.intention, config.intention_channels, config.history, config.predicted_intention,
                           config.num_robots - 1, radio is not None and radio.age_channel,
                           radio.age_scale_ticks if radio is not None else 1)  # fmt: skip


def channel_names(config: EnvConfig) -> tuple[str, ...]:
    """Every observation channel of an env with this config, in order."""
    return TASKS[config.task].scene_channel_names() + intention_inputs(config).names()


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


def crop(layers: list[np.ndarray], grid_shape, ppm: int, pose, size: int) -> np.ndarray:
    """Warp 2-D global layers into a (len(layers), size, size) egocentric stack (nearest neighbour, zero fill).

    One affine for the whole stack; a warp per contiguous layer is cheaper than stacking them channel-last.
    """
    m = egocentric_affine(grid_shape, ppm, pose, size)
    out = np.empty((len(layers), size, size), np.float32)
    for c, layer in enumerate(layers):
        cv2.warpAffine(layer, m, (size, size), dst=out[c], flags=cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP,
                       borderMode=cv2.BORDER_CONSTANT, borderValue=0)  # fmt: skip
    return out


def distance_channels(crops: np.ndarray, global_max: np.ndarray) -> None:
    """In place: unreachable (inf) cells take their map's largest finite distance, then scale and subtract the
    crop's minimum (docs/behaviour.md#observation-channels). ``crops`` is (k, size, size) in metres, ``global_max``
    (k,)."""
    for c in range(len(crops)):
        layer = crops[c]
        np.copyto(layer, global_max[c], where=~np.isfinite(layer))
        layer *= DISTANCE_SCALE
        layer -= layer.min()


def finite_max(image: np.ndarray, region: tuple[slice, slice]) -> float:
    """Largest finite value of a distance image (only the room region can be finite)."""
    sub = image[region]
    finite = sub[np.isfinite(sub)]
    return float(finite.max()) if finite.size else 0.0


class Observer:
    """Builds each agent's observation from its own map (ground truth or camera-built) and the observed agents."""

    def __init__(self, sim: Simulation):
        self.sim = sim
        self.intentions = intention_inputs(sim.config)
        self.names = channel_names(sim.config)
        self.num_scene = len(sim.task.scene_channel_names())

    def reset(self) -> None:
        # Keyed by the planner itself (weakly): a rebuilt planner must not inherit a stale value through a reused id.
        self._receptacle_maxima: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()

    def true_overhead(self) -> np.ndarray:
        """The ground-truth overhead classes without robots: static layout plus the available objects."""
        sim = self.sim
        overhead = sim.static_overhead.copy()
        available = sim.objects.available()
        if len(available):
            fill_convex(overhead, sim.grid, object_polygons(sim.objects.poses(available)), OBJECT)
        return overhead

    def global_maps(self, robot: Robot | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The overhead and agent maps in the global frame, as ``robot`` knows them (None: the ground truth).

        Agents are painted from their true poses, including the robot itself (as in the paper).
        """
        sim = self.sim
        grid = sim.grid
        if robot is None or sim.camera is None:
            overhead = self.true_overhead()
        else:
            overhead = sim.maps[robot.index].overhead.copy()
        agents = np.zeros(grid.shape, np.float32)
        robots = sorted(sim.robots, key=lambda r: r.type.agent_map_value(r))
        footprints = [robot_footprint(r.spec, r.pose(), r.carrying) for r in robots]
        # Painting in ascending agent-map value max-combines overlapping footprints without scratch layers.
        for r, footprint in zip(robots, draw_footprints(grid, footprints), strict=True):
            footprint(overhead, robot_group_value(r.group))
            footprint(agents, r.type.agent_map_value(r))
        return overhead, agents

    def senders(self, robot: Robot) -> list[Sender]:
        """The other agents as ``robot`` sees them, closest first: observed positions and the newest message it has
        received from each (through the env's radio, ``Simulation.received``), with its age."""
        inbox = self.sim.received(robot)
        return self._ordered(robot, lambda r: (None, 0) if inbox[r.index] is None else
                             (inbox[r.index].broadcast, inbox[r.index].age))  # fmt: skip

    def sent(self, robot: Robot) -> list[Sender]:
        """``senders`` with what the others sent instead of what arrived: the predicted intention's target."""
        broadcasts = self.sim.broadcasts()
        return self._ordered(robot, lambda r: (broadcasts.get(r.index), 0))

    def _ordered(self, robot: Robot, message) -> list[Sender]:
        x, y, _ = robot.pose()
        others = []
        for r in self.sim.robots:
            if r is robot:
                continue
            ox, oy, _ = r.pose()
            others.append((math.hypot(ox - x, oy - y), r.index, Sender((ox, oy), *message(r))))
        return [s for _, _, s in sorted(others, key=lambda t: t[:2])]

    def observe(self, robot: Robot) -> tuple[np.ndarray, np.ndarray | None]:
        """The (C, 96, 96) float32 observation of ``robot`` now, and the intention target (predicted variants)."""
        with self.sim.profiler.stage("observation"):
            return self._observe(robot)

    def _observe(self, robot: Robot) -> tuple[np.ndarray, np.ndarray | None]:
        sim = self.sim
        grid = sim.grid
        overhead, agents = self.global_maps(robot)
        pose = robot.pose()
        planner = sim.planner_for(robot)
        distances = [planner.distance_image(sim.layout.receptacle)] if sim.has_receptacle else []
        distances.append(planner.distance_image(pose[:2]))
        maxima = [self._receptacle_max(planner)] if sim.has_receptacle else []
        maxima.append(finite_max(distances[-1], grid.room_slice))
        layers = [overhead, agents, *distances]
        senders = self.senders(robot) if self.intentions.names() or self.intentions.predicted else []
        layers += self.intentions.maps(senders, grid)
        if self.intentions.predicted:
            layers.append(self.intentions.target(self.sent(robot), grid))
        size = sim.config.action_map_size
        stack = crop(layers, grid.shape, grid.pixels_per_metre, pose, size)
        distance_channels(stack[2 : self.num_scene], np.array(maxima))
        target = None
        if self.intentions.predicted:
            stack, target = stack[:-1], stack[-1].copy()
        constants = self.intentions.constants(pose, senders)
        if len(constants):
            stack = np.concatenate([stack, np.broadcast_to(constants[:, None, None], (len(constants), size, size))])
        return np.ascontiguousarray(stack), target

    def _receptacle_max(self, planner) -> float:
        if planner not in self._receptacle_maxima:
            image = planner.distance_image(self.sim.layout.receptacle)
            self._receptacle_maxima[planner] = finite_max(image, self.sim.grid.room_slice)
        return self._receptacle_maxima[planner]

    def state(self) -> np.ndarray:
        """A (2, H, W) global ground-truth map: overhead and agent channels."""
        overhead, agents = self.global_maps()
        return np.stack([overhead, agents])
