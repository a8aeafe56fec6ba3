"""One robot agent in the simulation: its bodies, its current macro-action and what it earned since deciding.

A robot and its type act on the world only through ``RobotServices`` (the simulation satisfies it), so the robots
package imports no simulation module; the robot drives its type through ``RobotTypeHooks``. Both interfaces are
declared here, beside the robot that they connect.
"""

from __future__ import annotations

import functools
import math
from enum import Enum
from typing import TYPE_CHECKING, Protocol

import numpy as np

from sim_env.actions import pixel_to_target
from sim_env.intention.broadcast import Broadcast
from sim_env.robots.body import RobotBody
from sim_env.robots.controller import EndReason, MotionController, Plan, plan_waypoints
from sim_env.tasks.rewards import RewardAccumulator, collision_penalty

if TYPE_CHECKING:  # annotations only: none of these imports the robot
    from sim_env.geometry.grid import MapGrid
    from sim_env.planning.planner import PathPlanner
    from sim_env.robots.spec import RobotSpec
    from sim_env.tasks.rewards import RewardWeights
    from sim_env.world.objects import ObjectSet
    from sim_env.world.physics import World

MAP_CAPTURE_PERIOD = 200  # ticks between map updates during an action (docs/behaviour.md#motion-controller)
CARRY_REACH = 0.1  # a carried object's far corner from the robot origin
# Slack for the end-effector body, which pokes 0.6 mm past the radius; the broadphase boxes of other bodies
# already carry Bullet's 0.02 m contact margin, so the query stays conservative.
CONTACT_MARGIN = 0.005


class RobotSettings(Protocol):
    """The configuration a robot reads."""

    rewards: RewardWeights
    action_map_size: int


class RobotServices(Protocol):
    """The simulation as a robot and its type see it."""

    config: RobotSettings
    world: World
    objects: ObjectSet
    grid: MapGrid
    throw_rng: np.random.Generator
    team_stats: dict[str, int]

    def is_available(self, k: int) -> bool: ...

    def object_at(self, point, approach) -> int | None: ...

    def planner_for(self, robot: Robot) -> PathPlanner: ...

    def distance_decrease(self, robot: Robot, before, after) -> float: ...

    def in_receptacle(self, xy) -> bool: ...

    def gather_object(self, k: int, robot: Robot, rewarded: bool) -> None: ...

    def forward_point(self, x: float, y: float, heading: float, forward: float, z: float
                      ) -> tuple[float, float, float]: ...  # fmt: skip

    def register_robot_body(self, body: int, robot: Robot) -> None: ...

    def unregister_robot_body(self, body: int) -> None: ...

    def classify_contacts(self, robot: Robot, x: float, y: float) -> tuple[bool, bool]: ...

    def on_periodic_capture(self, robot: Robot) -> None: ...


class RobotTypeHooks(Protocol):
    """A robot type as the robot drives it (``sim_env.robots.types`` registers the four)."""

    spec: RobotSpec
    credited_for_nearby_objects: bool
    earns_partial_rewards: bool

    def locks_onto_objects(self, robot: Robot) -> bool: ...

    def on_reached(self, robot: Robot, sim: RobotServices) -> int: ...

    def on_manipulation_done(self, robot: Robot, sim: RobotServices) -> None: ...

    def agent_map_value(self, robot: Robot) -> float: ...


class RobotState(str, Enum):
    IDLE = "idle"
    MOVING = "moving"
    MANIPULATING = "manipulating"


_MOVING, _IDLE = RobotState.MOVING, RobotState.IDLE  # module constants for the per-tick path
_NO_PATH = np.zeros((0, 2), np.float32)
_NO_PATH.setflags(write=False)


class Robot:
    """A robot of a registered type, driven through macro-actions by the simulation."""

    def __init__(self, sim: RobotServices, index: int, name: str, group: int, rtype: RobotTypeHooks,
                 xy: tuple[float, float], heading: float):  # fmt: skip
        self.sim = sim
        self.index = index
        self.name = name
        self.group = group
        self.type = rtype
        self.spec = rtype.spec
        # Half-sizes of the broadphase box that the per-tick contact check queries (see Simulation).
        self.reach = rtype.spec.radius + CONTACT_MARGIN
        self.carry_reach = CARRY_REACH + CONTACT_MARGIN
        self.body = RobotBody(sim.world, rtype.spec, xy, heading)
        # The contact check runs every tick: bound straight to the simulation's, without a frame of our own.
        self.controller = MotionController(self.body, functools.partial(sim.classify_contacts, self))
        self.state = RobotState.IDLE
        self.channel = 0
        self.plan: Plan | None = None
        self.locked_object: int | None = None
        self.carried_object: int | None = None
        self.carried_constraint: int | None = None
        self.carry_reference_xy: tuple[float, float] | None = None
        self.thrown_object: int | None = None
        self.thrown_start_xy: tuple[float, float] | None = None
        self.manipulation_ticks = 0
        self.action_ticks = 0
        self.ticks_since_decision = 0
        self.objects_this_action = 0
        self.rewards = RewardAccumulator()
        self.broadcast: Broadcast | None = None  # the latest intention it sent (the one representation that travels)
        self.stats = {"objects": 0, "obstacle_collisions": 0, "robot_collisions": 0, "reward": 0.0}

    @property
    def intention(self) -> np.ndarray:
        """The path of the latest broadcast (K, 2), float32 world metres; empty before the first action."""
        return self.broadcast.path if self.broadcast is not None else _NO_PATH

    # -- bodies ----------------------------------------------------------------------------------------------
    @property
    def carrying(self) -> bool:
        return self.carried_object is not None

    def pose(self) -> tuple[float, float, float]:
        return self.body.pose()

    # -- macro-actions ---------------------------------------------------------------------------------------
    def begin(self, channel: int, row: int, col: int) -> None:
        """Plan the move for a selected action-map pixel and start executing it."""
        sim = self.sim
        x, y, h = self.pose()
        target = pixel_to_target((x, y, h), row, col, sim.config.action_map_size, sim.grid.pixels_per_metre)
        self.channel = channel
        self.locked_object = None
        if channel == 1 and self.type.locks_onto_objects(self):
            self.locked_object = sim.object_at(target, (target[0] - x, target[1] - y))
            if self.locked_object is not None:
                target = tuple(sim.objects.poses([self.locked_object])[0, :2])
        path = sim.planner_for(self).shortest_path((x, y), target)
        waypoints, headings = plan_waypoints(path, h, self.spec.standoff)
        self.plan = Plan(waypoints, headings, (float(target[0]), float(target[1])), self.spec.standoff)
        # The broadcast intention: where the robot will drive, ending at the selected point (not its stop pose).
        path = np.vstack([waypoints[:-1], np.asarray(target)[None]]).astype(np.float32)
        path[0] = (x, y)
        path.setflags(write=False)  # receivers share it
        self.broadcast = Broadcast(self.index, path)
        self.controller.start(self.plan)
        self.state = RobotState.MOVING
        self.action_ticks = 0
        self.objects_this_action = 0

    def tick(self) -> bool:
        """One control step after a physics tick; returns whether the robot is still busy."""
        self.action_ticks += 1
        self.ticks_since_decision += 1
        if self.action_ticks % MAP_CAPTURE_PERIOD == 0:
            self.sim.on_periodic_capture(self)
        state = self.state
        if state is _MOVING:
            reason = self.controller.tick()
            if reason is not None:
                self._end_move(reason)
        elif state is RobotState.MANIPULATING:
            self.manipulation_ticks -= 1
            if self.manipulation_ticks <= 0:
                self.type.on_manipulation_done(self, self.sim)
                self.state = RobotState.IDLE
        return self.state is not _IDLE

    def _end_move(self, reason: EndReason) -> None:
        weights = self.sim.config.rewards
        if reason in (EndReason.OBSTACLE_COLLISION, EndReason.ROBOT_COLLISION):
            # Each kind of contact is penalised once per move, and both apply when both happened in the same tick.
            touched = zip((EndReason.OBSTACLE_COLLISION.value, EndReason.ROBOT_COLLISION.value),
                          self.controller.collisions, strict=True)  # fmt: skip
            for term in (term for term, hit in touched if hit):
                self.rewards.add(term, collision_penalty(term, weights))
                self.stats[term + "s"] += 1
                self.sim.team_stats[term + "s"] += 1
            self.state = RobotState.IDLE
            return
        wait = 0
        if reason is EndReason.REACHED:
            wait = self.type.on_reached(self, self.sim)
        if wait > 0:
            self.manipulation_ticks = wait
            self.state = RobotState.MANIPULATING
        else:
            self.state = RobotState.IDLE

    def collect_rewards(self) -> dict[str, float]:
        """The reward terms earned since the last collection (counted into the robot's total), reset to zero."""
        terms = self.rewards.pop()
        self.stats["reward"] += float(sum(terms.values()))
        return terms

    def stop(self) -> None:
        """End whatever the robot is doing (episode end); a throw still in flight earns nothing."""
        self.state = RobotState.IDLE

    def teleport(self, xy: tuple[float, float], heading: float) -> None:
        """Place the idle robot at a pose (for scenarios and tests); the drive target moves with it."""
        self.body.teleport(xy, heading)

    def within_reach(self, tolerance: float = 0.005) -> bool:
        return self.controller.distance_to_final() < tolerance

    def object_in_grasp(self, k: int) -> bool:
        """Whether object ``k`` lies where the end effector can take it (ahead of the base, centred)."""
        x, y, h = self.pose()
        ox, oy = self.sim.objects.poses([k])[0, :2]
        fwd = (ox - x) * math.cos(h) + (oy - y) * math.sin(h)
        lat = -(ox - x) * math.sin(h) + (oy - y) * math.cos(h)
        eel = self.spec.end_effector_location
        return abs(lat) <= GRASP_LATERAL and eel - GRASP_BEHIND <= fwd <= eel + GRASP_AHEAD


# The reach of the reference's end-effector ray (from the front face, one object length ahead), expressed as where
# an object centre may lie; it no longer depends on where on the object the selected pixel was (DESIGN §6).
GRASP_LATERAL = 0.022
GRASP_BEHIND = 0.022
GRASP_AHEAD = 0.066
