"""The event-driven simulator: apply one decision, tick physics until some robot needs a new action.

At most one robot is ready at a time (docs/behaviour.md#decision-loop): robots that finish in the same tick queue up
and decide one after another in zero-tick steps, so each decision sees the others' current intentions.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sim_env.actions import unravel_action
from sim_env.config import EnvConfig
from sim_env.geometry.grid import MapGrid
from sim_env.geometry.raster import rasterize_obstacles
from sim_env.intention.broadcast import Broadcast
from sim_env.intention.channel import Channel, Received
from sim_env.intention.communication import CommunicationConfig
from sim_env.layouts import LAYOUTS, LayoutGeometry, in_receptacle
from sim_env.layouts.base import OBJECT_HALF
from sim_env.perception.agent_map import CameraMap, GroundTruthMap
from sim_env.perception.camera import CameraSpec
from sim_env.perception.cameras import CAMERAS
from sim_env.perception.scene_shapes import rasterize_overhead
from sim_env.planning.planner import PathPlanner
from sim_env.profiling import Profiler
from sim_env.robots.robot import Robot, RobotState
from sim_env.robots.types import ROBOT_TYPES
from sim_env.simulation.placement import Placement
from sim_env.tasks.rewards import partial_reward, success_reward
from sim_env.tasks.task import TASKS
from sim_env.world.contacts import ContactIndex
from sim_env.world.objects import ObjectSet, ObjectStatus
from sim_env.world.physics import World

SETTLE_MAX_TICKS = 800
SETTLE_THRESHOLD = 0.0005
OBJECT_TOO_HIGH = 0.1 + 0.49 * 2 * OBJECT_HALF  # sitting on top of an obstacle
OBJECT_TOO_LOW = 0.4 * 2 * OBJECT_HALF  # inside an obstacle or sunk into the floor
# Named random streams (STYLE §6): adding draws to one never shifts another.
STREAMS = ("layout", "placement", "throw", "communication")


@dataclass
class StepOutcome:
    """What one decision event produced."""

    ticks: int
    terminated: bool
    truncated: bool


class Simulation:
    """Owns the world, robots and objects of one env and runs the asynchronous macro-action loop."""

    def __init__(self, config: EnvConfig, gui: bool = False):
        self.config = config
        self.world = World(gui=gui)
        self.profiler = Profiler()  # off until asked to record (sim_env.profiling)
        self.types = [ROBOT_TYPES[name] for name, _ in config.team]
        self.names = [f"{name}_{i}" for name, count in config.team for i in range(count)]
        self.task = TASKS[config.task]
        self.has_receptacle = self.task.has_receptacle
        self._episode_seeds: np.random.SeedSequence | None = None
        self.robots: list[Robot] = []
        self.objects: ObjectSet | None = None
        self.layout: LayoutGeometry | None = None
        self.grid: MapGrid | None = None
        # One camera for the env's life (its fixed tables are built once); ``reset`` reads each episode's scene.
        self.camera = (CAMERAS[config.camera](CameraSpec(), config.pixels_per_metre)
                       if config.partial_observations else None)  # fmt: skip
        # The radio between broadcasts and receivers (sim_env.intention.channel); None is the paper's perfect one.
        self.channel = Channel(config.communication or CommunicationConfig(), len(self.names))
        self._rebroadcast = self.channel.config.rebroadcast_period

    # -- episode lifecycle -----------------------------------------------------------------------------------
    def reset(self, seed: int | None = None) -> None:
        if seed is not None or self._episode_seeds is None:
            self._episode_seeds = np.random.SeedSequence(seed)
        episode = self._episode_seeds.spawn(1)[0]
        rngs = dict(zip(STREAMS, (np.random.default_rng(s) for s in episode.spawn(len(STREAMS))), strict=True))
        self.placement_rng = rngs["placement"]
        self.throw_rng = rngs["throw"]
        communication_rng = rngs["communication"]

        self.world.reset()
        self.layout = LAYOUTS[self.config.layout](rngs["layout"], self.has_receptacle)
        self.grid = MapGrid(self.layout.room_length, self.layout.room_width, self.config.pixels_per_metre)
        self.world.build_room(self.layout)
        self.occupancy = rasterize_obstacles(self.grid, self.layout.obstacle_polygons())
        self.placement = Placement(self.layout, self.placement_rng, self.has_receptacle)

        object_xy = [self.placement.object_xy() for _ in range(self.layout.num_objects)]
        yaws = self.placement_rng.uniform(-math.pi, math.pi, size=len(object_xy))
        self.objects = ObjectSet(
            self.world, [self.world.add_object(xy, yaw) for xy, yaw in zip(object_xy, yaws, strict=True)]
        )
        self.robots = []
        # Who a body belongs to, for the per-tick contact check: obstacles, robots' bodies (and what they carry).
        self.contacts = ContactIndex(self.world.client, self.world.obstacle_ids, self.objects.ids)
        self.classify_contacts = self.contacts.classify  # robots bind it once: it runs every tick
        placed: list[tuple[float, float, float]] = []
        index = 0
        for group, ((_, count), rtype) in enumerate(zip(self.config.team, self.types, strict=True)):
            for _ in range(count):
                xy = self.placement.robot_xy(rtype.spec.radius, placed, object_xy)
                placed.append((*xy, rtype.spec.radius))
                heading = self.placement.yaw()
                robot = Robot(self, index, self.names[index], group, rtype, xy, heading)
                for body in robot.body.bodies:
                    self.contacts.add(body, robot)
                self.robots.append(robot)
                index += 1
        self._settle()
        self._build_maps()
        self.channel.reset(communication_rng, self.grid, self.occupancy)
        self._on_air = [False] * len(self.robots)  # whether a robot's last message carried an intention

        self.ready: Robot | None = None
        self.decisions = 0
        self.ticks = 0
        self.inactivity = 0
        self.team_stats = {"objects_gathered": 0, "obstacle_collisions": 0, "robot_collisions": 0}
        self._select_ready()

    def close(self) -> None:
        self.world.close()

    # -- placement -------------------------------------------------------------------------------------------
    def _settle(self) -> None:
        """Let stacked or overlapping objects come to rest; these ticks are not counted.

        See docs/behaviour.md#random-initialisation.
        """
        bodies = [r.body.body_id for r in self.robots] + self.objects.ids
        step = self.profiler.physics_step(self.world.step)
        step()
        step()
        prev = self.world.positions(bodies)
        for _ in range(SETTLE_MAX_TICKS):
            step()
            now = self.world.positions(bodies)
            live = now[:, 2] > -1.0
            if np.max(np.linalg.norm((now - prev)[live], axis=1), initial=0.0) <= SETTLE_THRESHOLD:
                break
            prev = now

    # -- decisions -------------------------------------------------------------------------------------------
    def _select_ready(self) -> None:
        if self.ready is None:
            self.ready = next((r for r in self.robots if r.state is RobotState.IDLE), None)

    def apply(self, robot: Robot, action: int) -> None:
        """Start the ready robot's macro-action ``action`` (flat index over (channel, row, col))."""
        self._sync_channel()
        robot.begin(*unravel_action(action, self.config.action_map_size))
        self._send(robot, robot.broadcast, self.ticks)
        robot.ticks_since_decision = 0
        self.ready = None
        self.decisions += 1

    def advance(self) -> StepOutcome:
        """Tick physics while every robot is busy, then settle objects, crediting and the episode end."""
        pushers = [r for r in self.robots if r.type.credited_for_nearby_objects]
        tracked = self.objects.available()
        start = self.objects.poses(tracked)[:, :2] if (pushers and self.has_receptacle) else None
        ticks = 0
        robots = self.robots
        step = self.profiler.physics_step(self.world.step)
        busy = all(r.state is not RobotState.IDLE for r in robots)
        period = self._rebroadcast
        while busy:
            step()
            ticks += 1
            for r in robots:
                busy &= r.tick()
            if period is not None:
                self._rebroadcast_due(period, self.ticks + ticks)
        self.ticks += ticks
        self._process_objects(tracked, start)
        self._select_ready()
        if any(r.objects_this_action for r in robots):
            self.inactivity = 0
        else:
            self.inactivity += 1
        terminated = self.objects.num_removed == len(self.objects)
        truncated = self.inactivity >= self.config.inactivity_cutoff_per_robot * len(robots)
        if terminated or truncated:
            for r in robots:
                r.stop()
        elif self.ready is not None:
            self.capture(self.ready)  # the deciding robot looks before it chooses (docs/behaviour.md#decision-loop)
        return StepOutcome(ticks, terminated, truncated and not terminated)

    def _process_objects(self, tracked: np.ndarray, start: np.ndarray | None) -> None:
        """After the ticks: repair objects stuck in or on obstacles, credit pushers, gather objects in the receptacle.

        Each object is credited to the robot closest to it (docs/behaviour.md#decision-loop); only pushing robots
        earn from this: the distance an object moved toward the receptacle and its success reward.
        """
        available = self.objects.available()
        if len(available) == 0:
            return
        poses = self.objects.poses(available)
        stuck = (poses[:, 2] > OBJECT_TOO_HIGH) | (poses[:, 2] < OBJECT_TOO_LOW)
        for k in available[stuck]:
            self._respawn_object(int(k))  # repaired objects are skipped this step
        if not self.has_receptacle:
            return
        available, xy = available[~stuck], poses[~stuck, :2]
        robot_xy = np.array([r.pose()[:2] for r in self.robots])
        closest = np.argmin(np.linalg.norm(xy[:, None, :] - robot_xy[None], axis=-1), axis=1)
        if start is not None:
            self._credit_pushers(tracked, start, available, xy, closest)
        inside = in_receptacle(xy, self.layout.receptacle)
        for i in np.flatnonzero(inside):
            robot = self.robots[int(closest[i])]
            self.gather_object(int(available[i]), robot, rewarded=robot.type.credited_for_nearby_objects)

    def _credit_pushers(self, tracked: np.ndarray, start: np.ndarray, available: np.ndarray, xy: np.ndarray,
                        closest: np.ndarray) -> None:  # fmt: skip
        """Partial rewards of the pushing robots: how much closer the objects nearest each got to the receptacle.

        An object still in the map cell it started the decision in (resting objects jitter by micrometres) snaps to
        the same cell at both ends, so its decrease is exactly 0 without looking anything up; only objects that
        changed cells need the robot's shortest-path distances, which most decisions then never search for.
        """
        row_of = np.full(len(self.objects), -1)
        row_of[tracked] = np.arange(len(tracked))
        origin = row_of[available]  # each object's row in ``start``; -1: not available when the decision began
        known = origin >= 0
        if not known.any():
            return
        start_i, start_j = self.grid.world_to_pixel(start[origin])
        end_i, end_j = self.grid.world_to_pixel(xy)
        changed = known & ((start_i != end_i) | (start_j != end_j))
        # Adding a decrease of exactly 0 changes no accumulated reward, so robots with no changed object are skipped.
        for index in np.unique(closest[changed]):
            robot = self.robots[int(index)]
            if not robot.type.credited_for_nearby_objects:
                continue
            rows = np.flatnonzero((closest == index) & known)
            moved = changed[rows]
            decreases = np.zeros(len(rows))  # the unchanged objects' exact zeros keep the sum's order
            decreases[moved] = self.distance_decreases(robot, start[origin[rows[moved]]], xy[rows[moved]])
            robot.rewards.add("partial", partial_reward(float(decreases.sum()), self.config.rewards))

    def place_object(self, k: int, xy: tuple[float, float], yaw: float = 0.0) -> None:
        """Put available object ``k`` on the floor at a pose (for scenarios and tests)."""
        self.world.teleport(self.objects.ids[k], (xy[0], xy[1], OBJECT_HALF), yaw)

    def _respawn_object(self, k: int) -> None:
        xy = self.placement.object_xy()
        yaw = self.placement.yaw()
        self.world.teleport(self.objects.ids[k], (xy[0], xy[1], OBJECT_HALF), yaw)

    # -- services for robots and tasks -----------------------------------------------------------------------
    def _build_maps(self) -> None:
        """Every robot's own map: the ground truth, or empty and filled by its camera (first capture now)."""
        config = self.config
        # The true overhead classes of the floor, obstacles and receptacle: what ground-truth maps hold and what
        # the observation's ground-truth overhead starts from (drawn once per episode).
        self.static_overhead = rasterize_overhead(self.grid, self.layout)
        self.static_overhead.setflags(write=False)  # shared by every ground-truth map and the observer
        if not config.partial_observations:
            planners: dict[float, PathPlanner] = {}
            static = self.static_overhead
            self.maps = [GroundTruthMap(self.grid, self.occupancy, static, planners, r.spec.radius, self.profiler)
                         for r in self.robots]  # fmt: skip
            return
        self.maps = [CameraMap(self.grid, r.spec.radius, self.profiler) for r in self.robots]
        self.camera.reset(self)
        for robot in self.robots:
            self.capture(robot)

    def capture(self, robot: Robot) -> None:
        """Update the robot's own map from its camera (nothing to do with ground-truth maps)."""
        if self.camera is not None:
            stage = self.profiler.stage
            with stage("camera"):
                capture = self.camera.capture(self, robot)
            with stage("map_update"):
                self.maps[robot.index].integrate(capture)

    def planner_for(self, robot: Robot) -> PathPlanner:
        """The planner on this robot's own map."""
        return self.maps[robot.index].planner

    def broadcasts(self) -> dict[int, Broadcast]:
        """The latest broadcast of every agent still executing its action, by agent index (idle agents: none): what
        was sent, the supervision target of predicted intentions (receivers read ``received``)."""
        return {r.index: r.broadcast for r in self.robots if r.state is not RobotState.IDLE}

    def received(self, robot: Robot) -> list[Received | None]:
        """Per agent (agent order): the newest message ``robot`` has received from it by now, or None."""
        self._sync_channel()
        return self.channel.inbox(robot.index, self.ticks)

    def _positions(self) -> np.ndarray:
        return np.array([r.pose()[:2] for r in self.robots])

    def _send(self, robot: Robot, broadcast: Broadcast | None, tick: int) -> None:
        self.channel.send(robot.index, tick, broadcast, self._positions())
        self._on_air[robot.index] = broadcast is not None

    def _sync_channel(self) -> None:
        """A robot whose action ended says it has no intention now. Robots only end actions at the last tick of an
        ``advance`` (or when an episode's end stops them), and no tick passes before the next read, so the message
        carries the tick it ended at."""
        for r in self.robots:
            if self._on_air[r.index] and r.state is RobotState.IDLE:
                self._send(r, None, self.ticks)

    def _rebroadcast_due(self, period: int, tick: int) -> None:
        """Every ``period`` ticks of an action the robot resends its intention (robots whose action just ended do
        not: they say so at the next read)."""
        for r in self.robots:
            if r.state is not RobotState.IDLE and r.action_ticks % period == 0:
                self._send(r, r.broadcast, tick)

    def on_periodic_capture(self, robot: Robot) -> None:
        """Every 200 ticks of an action the robot looks again (docs/behaviour.md#motion-controller)."""
        self.capture(robot)

    def receptacle_distance(self, robot: Robot, xy) -> float:
        """Shortest-path distance (m) from ``xy`` to the receptacle on the robot's map; inf when unreachable."""
        return float(self.planner_for(robot).distances_to(self.layout.receptacle, np.asarray(xy)[None])[0])

    def distance_decrease(self, robot: Robot, before, after) -> float:
        """How much closer (m) an object moved to the receptacle; 0 when either end is unreachable."""
        return float(self.distance_decreases(robot, np.asarray(before)[None], np.asarray(after)[None])[0])

    def distance_decreases(self, robot: Robot, before: np.ndarray, after: np.ndarray) -> np.ndarray:
        """Vectorised ``distance_decrease`` over (n, 2) start and end points."""
        if not self.has_receptacle or not robot.type.earns_partial_rewards:
            return np.zeros(len(before))
        planner = self.planner_for(robot)
        distances = planner.distances_to(self.layout.receptacle, np.concatenate([before, after]))
        d0, d1 = distances[: len(before)], distances[len(before) :]
        # Deliberate fix: the reference's -1/96 m for unreachable cells made spurious partial rewards.
        return np.where(np.isfinite(d0) & np.isfinite(d1), d0 - d1, 0.0)

    def in_receptacle(self, xy) -> bool:
        return self.has_receptacle and bool(in_receptacle(xy, self.layout.receptacle))

    def is_available(self, k: int) -> bool:
        return self.objects.status[k] == ObjectStatus.AVAILABLE

    def gather_object(self, k: int, robot: Robot, rewarded: bool) -> None:
        """Remove object ``k`` and count it for ``robot`` (with the success reward when ``rewarded``)."""
        self.objects.remove(k)
        robot.stats["objects"] += 1
        robot.objects_this_action += 1
        self.team_stats["objects_gathered"] += 1
        if rewarded:
            robot.rewards.add("success", success_reward(1, self.config.rewards))

    def object_at(self, point, approach) -> int | None:
        """The available object under ``point``, or just beyond it along ``approach`` (within half an object).

        Unlike the reference's ray, which starts inside an object when the far half is selected and then misses,
        this finds the object wherever on it the selected point lies (DESIGN §6).
        """
        available = self.objects.available()
        if len(available) == 0:
            return None
        poses = self.objects.poses(available)
        norm = math.hypot(*approach) or 1.0
        ux, uy = approach[0] / norm, approach[1] / norm
        margin = 0.5 / self.config.pixels_per_metre
        # Five points from the selected one to half an object beyond it (rows), against every object (columns).
        steps = np.linspace(0.0, OBJECT_HALF, 5)[:, None]
        dx, dy = (point[0] + steps * ux) - poses[:, 0], (point[1] + steps * uy) - poses[:, 1]
        c, sn = np.cos(poses[:, 3]), np.sin(poses[:, 3])
        local_x, local_y = c * dx + sn * dy, -sn * dx + c * dy
        inside = (np.abs(local_x) <= OBJECT_HALF + margin) & (np.abs(local_y) <= OBJECT_HALF + margin)
        on_object = np.flatnonzero(inside.any(axis=1))
        if len(on_object) == 0:
            return None
        k = on_object[0]  # the first point that lies on an object: the nearest of the objects under it
        hits = np.flatnonzero(inside[k])
        return int(available[hits[np.argmin(np.hypot(dx[k, hits], dy[k, hits]))]])

    @staticmethod
    def forward_point(x: float, y: float, heading: float, forward: float, z: float) -> tuple[float, float, float]:
        return (x + forward * math.cos(heading), y + forward * math.sin(heading), z)

    def register_robot_body(self, body: int, robot: Robot) -> None:
        """Count ``body`` (an object being carried) as part of ``robot`` in contact checks."""
        self.contacts.add(body, robot)

    def unregister_robot_body(self, body: int) -> None:
        self.contacts.remove(body)
