"""The mirrored env: the env's ParallelEnv API over a physical team, so a trained policy runs on it unchanged.

Its PyBullet scene is never stepped; every control step it is set from the latest marker poses (robots and objects
teleported where the cameras see them), and observations, intention maps and planning are the simulation's own,
made from that scene. A macro-action is planned by the simulation as always; the planned waypoints go to the robot's
host-side controller, which drives the real robot through the safety layer until it arrives (or is stuck), aligns
and runs the end-effector action. What the action achieved is read back from the world, not assumed: an object
counts as lifted when the robot reports carrying it, as rescued when it is gone from view, as gathered when it is
seen in the receptacle.

Objects out of view: an object the cameras stop seeing keeps its last pose for ``object_lost_after`` seconds
(it may be hidden under a robot), then leaves the mirror's scene (``env.lost_objects``) and returns when seen again.

Rewards: success terms only (objects gathered or rescued); the partial, collision and drop terms are not measured on
hardware and stay 0. ``team_simulated_ticks`` counts real time in 1/240 s ticks, the simulation's time axis.
"""

from __future__ import annotations

import contextlib
import math
from typing import Any, ClassVar

import numpy as np

from sim_env.config import EnvConfig
from sim_env.errors import EpisodeOverError, InvalidActionError
from sim_env.layouts.base import OBJECT_HALF, in_receptacle
from sim_env.pettingzoo_env import SpatialIntentionParallelEnv
from sim_env.robots.robot import RobotState
from sim_env.robots.spec import CARRY_HEIGHT
from sim_real.controller import ControlState, Move, Outcome, RealRobotController
from sim_real.driver import Effector
from sim_real.errors import RealSetupError
from sim_real.poses import PoseFilter, robots_and_objects
from sim_real.safety import SafetyLayer
from sim_real.setup import RealTeam

TICKS_PER_SECOND = 240
_EFFECTORS = {"lifting": Effector.LIFT, "throwing": Effector.THROW, "rescue": Effector.RESCUE}


class MirrorEnv(SpatialIntentionParallelEnv):
    """``SpatialIntentionParallelEnv`` whose world is a real team seen through cameras (see the module's notes)."""

    metadata: ClassVar[dict] = {**SpatialIntentionParallelEnv.metadata, "name": "sim_real_mirror_v0"}

    def __init__(self, config: EnvConfig, team: RealTeam, render_mode: str | None = None):
        super().__init__(config, render_mode)
        missing = sorted(set(self.possible_agents) - set(team.drivers))
        if missing:
            raise RealSetupError(f"no driver for agents {missing}; the team has drivers for {sorted(team.drivers)}")
        for agent in self.possible_agents:
            team.markers.robot_marker(agent)  # every agent needs a marker: refused here, not mid-episode
        self.team = team
        self.settings = team.settings
        self.safety = SafetyLayer(team.drivers, team.settings.safety)
        self.controllers = {a: RealRobotController(team.settings.controller) for a in self.possible_agents}
        self.filter = PoseFilter(team.settings.filter)
        self.lost_objects: set[int] = set()
        self.events: list[str] = []  # what happened, for logs: lifts, drops, rescues, lost and found objects
        self._action_start: dict[str, float] = {}
        self._effecting: dict[str, float] = {}  # agent -> the earliest time its end-effector action is judged

    # -- the world as seen -----------------------------------------------------------------------------------
    def _observe_world(self) -> float:
        """Grab frames, update the filtered poses and set the mirror's scene from them; returns the time."""
        now = self.team.clock.now()
        by_time: dict[float, dict[str, np.ndarray]] = {}
        for camera, (image, stamp) in self.team.frames.grab().items():
            by_time.setdefault(stamp, {})[camera] = image
        for stamp, images in by_time.items():
            self.filter.update(self.team.estimator.estimate(images, stamp))
        poses = {i: t.pose for i, t in self.filter.tracks.items()}
        robots, objects = robots_and_objects(self.team.markers, poses)
        sim = self.sim
        for r in sim.robots:
            pose = robots.get(r.name)
            if pose is not None:
                r.teleport(pose.xy(), pose.yaw)
                if r.carried_object is not None:
                    x, y, h = pose.x, pose.y, pose.yaw
                    cf = r.spec.carry_forward
                    sim.world.teleport(sim.objects.ids[r.carried_object],
                                       (x + cf * math.cos(h), y + cf * math.sin(h), CARRY_HEIGHT), h)  # fmt: skip
        status = sim.objects.status
        for k in range(len(sim.objects)):
            pose = objects.get(k)
            age = self._object_age(k, now)
            if k in self.lost_objects:
                if age < self.settings.control_period * 2:  # seen again
                    self.lost_objects.discard(k)
                    sim.objects.release(k)
                    self.events.append(f"object {k} seen again")
                else:
                    continue
            if status[k] != 0 or pose is None:  # held or removed: the robot (or nobody) places it
                continue
            if age > self.settings.object_lost_after:
                self.lost_objects.add(k)
                sim.objects.remove(k)  # out of the scene; not counted as gathered
                self.events.append(f"object {k} lost from view")
                continue
            sim.world.teleport(sim.objects.ids[k], (pose.x, pose.y, OBJECT_HALF), pose.yaw)
        return now

    def _object_age(self, k: int, now: float) -> float:
        marker = next((m.marker_id for m in self.team.markers.markers.values() if m.name == f"object_{k}"), None)
        return math.inf if marker is None else self.filter.age(marker, now)

    def _robot_ages(self, now: float) -> dict[str, float]:
        return {a: self.filter.age(self.team.markers.robot_marker(a).marker_id, now) for a in self.possible_agents}

    def _object_xy(self, k: int):
        def seen() -> tuple[float, float] | None:
            marker = next(m.marker_id for m in self.team.markers.markers.values() if m.name == f"object_{k}")
            pose = self.filter.latest(marker)
            fresh = pose is not None and self.filter.age(marker, self.team.clock.now()) < 1.0
            return pose.xy() if fresh else None

        return seen

    # -- episode ---------------------------------------------------------------------------------------------
    def reset(self, seed: int | None = None, options: dict | None = None):
        """Start an episode from the scene as it is: the layout of ``seed``, robots and objects where they are seen.

        Objects never seen leave the scene at once (the room holds fewer than the layout's count, or they are out
        of view); robots must all be seen, or the reset is refused.
        """
        super().reset(seed, options)
        for driver in self.team.drivers.values():
            driver.stop()
        self.safety.reset()
        self.filter = PoseFilter(self.settings.filter)
        self.lost_objects = set()
        self.events = []
        self._action_start, self._effecting = {}, {}
        for c in self.controllers.values():
            c.state = ControlState.IDLE
        now = self._observe_world()
        unseen = sorted(a for a, age in self._robot_ages(now).items() if not age < math.inf)
        if unseen:
            raise RealSetupError(f"robots {unseen} are not seen by any camera; check their markers and the cameras")
        for k in range(len(self.sim.objects)):
            if self._object_age(k, now) == math.inf:
                self.lost_objects.add(k)
                self.sim.objects.remove(k)
        self._episode_start = now
        # The maps and first observations of the scene as it is (the random scene of super().reset() is replaced).
        self.sim._build_maps()
        self.observer.reset()
        for r in self.sim.robots:
            self._observations[r.name], self._targets[r.name] = self.observer.observe(r)
        return self._copy_observations(), self._infos(dict.fromkeys(self.agents, self._zero_terms()))

    def step(self, actions: dict[str, Any]):
        if self._done:
            raise EpisodeOverError("step() called after the episode ended; call reset() first")
        sim = self.sim
        ready = sim.ready
        parsed = self._validate(actions)
        if ready is not None:
            if ready.name not in parsed:
                raise InvalidActionError(f"agent {ready.name!r} is ready and needs an action; got actions for "
                                         f"{sorted(parsed) or 'no agent'}")  # fmt: skip
            sim.apply(ready, parsed[ready.name])
            self._start_real(ready)
        gathered_before = sim.team_stats["objects_gathered"]
        seconds = self._run_until_one_is_idle()
        ticks = round(seconds * TICKS_PER_SECOND)
        sim.ticks += ticks
        for r in sim.robots:
            r.ticks_since_decision += ticks
        sim.ready = None
        sim._select_ready()
        sim.inactivity = 0 if sim.team_stats["objects_gathered"] > gathered_before else sim.inactivity + 1
        self._steps += 1
        terminated = sim.objects.num_removed == len(sim.objects) and not self.lost_objects
        truncated = sim.inactivity >= self.config.inactivity_cutoff_per_robot * len(sim.robots)
        if self.max_cycles is not None and self._steps >= self.max_cycles:
            truncated = True
        if sim.objects.num_removed == len(sim.objects) and self.lost_objects:
            truncated = True  # nothing left in view to gather
        done = terminated or truncated
        if done:
            for agent in self.possible_agents:
                self.safety.stop(agent)
                self.controllers[agent].state = ControlState.IDLE
            for r in sim.robots:
                r.stop()
        elif sim.ready is not None:
            sim.capture(sim.ready)
        rewards, terms = {}, {}
        for r in sim.robots:
            t = r.collect_rewards() if done or r is sim.ready else self._zero_terms()
            terms[r.name] = t
            rewards[r.name] = float(sum(t.values()))
        if not done:
            self._refresh_ready_observation()
        else:
            for r in sim.robots:
                self._observations[r.name], self._targets[r.name] = self.observer.observe(r)
        observations, infos = self._copy_observations(), self._infos(terms)
        terminations = dict.fromkeys(self.agents, bool(terminated))
        truncations = dict.fromkeys(self.agents, bool(truncated and not terminated))
        if done:
            self._done = True
            self.agents = []
        return observations, rewards, terminations, truncations, infos

    # -- the real side of a macro-action ---------------------------------------------------------------------
    def _start_real(self, robot) -> None:
        kind = robot.type.spec.name
        effector = None
        if robot.channel == 1:
            if kind == "lifting" and robot.carrying:
                effector = Effector.DROP
            elif kind in _EFFECTORS and robot.locked_object is not None:
                effector = _EFFECTORS[kind]
        plan = robot.plan
        x, y, _ = robot.pose()
        waypoints = np.vstack([[x, y], plan.waypoints[1:]])
        ex, ey = plan.target
        # Reverse over the last stretch when the selected point is closer than the standoff (the simulation's rule).
        reverse = math.hypot(ex - x, ey - y) < plan.standoff and len(waypoints) == 2
        object_xy = self._object_xy(robot.locked_object) if robot.locked_object is not None else None
        self.controllers[robot.name].start(Move(waypoints, effector, plan.standoff, reverse), object_xy)
        self._action_start[robot.name] = self.team.clock.now()

    def _run_until_one_is_idle(self) -> float:
        """Control steps until some robot's action is over; the seconds that took (0 when one already is)."""
        sim, clock, period = self.sim, self.team.clock, self.settings.control_period
        start = clock.now()
        while all(r.state is not RobotState.IDLE for r in sim.robots):
            now = self._observe_world()
            self.safety.check(now, self._robot_ages(now))
            for r in sim.robots:
                if r.state is not RobotState.IDLE:
                    self._control(r, now)
            if all(r.state is not RobotState.IDLE for r in sim.robots):
                clock.sleep(period)
        return clock.now() - start

    def _control(self, robot, now: float) -> None:
        name, controller, driver = robot.name, self.controllers[robot.name], self.team.drivers[robot.name]
        if name in self._effecting:
            if driver.status().busy:
                # Judged only a while after it ends: the cameras must see the result (an object gone, landed).
                self._effecting[name] = now + self._settle(controller.move.effector)
            elif now >= self._effecting[name]:
                del self._effecting[name]
                self._judge_effect(robot)
                robot.state = RobotState.IDLE
            return
        if now - self._action_start[name] > self.settings.max_action_time:
            controller.finish(Outcome.STUCK)
        if controller.busy:
            v, omega = controller.step(robot.pose(), self.settings.control_period)
            if controller.state is ControlState.EFFECTING:
                self.safety.drive(name, 0.0, 0.0)
                self.safety.effect(name, controller.move.effector)
                # The driver reports busy once the command arrives; wait at least a control period for that.
                self._effecting[name] = now + self._settle(controller.move.effector)
                return
            if controller.busy:
                self.safety.drive(name, v, omega)
                return
        self.safety.drive(name, 0.0, 0.0)
        robot.state = RobotState.IDLE

    def _settle(self, effector: Effector) -> float:
        # A thrown object flies for a few tenths of a second; the rest are judged two frames later.
        return (1.0 if effector is Effector.THROW else 0.0) + 2 * self.settings.control_period

    def _judge_effect(self, robot) -> None:
        """What the end-effector action did, read from the driver and the cameras."""
        sim = self.sim
        effector = self.controllers[robot.name].move.effector
        carrying = self.team.drivers[robot.name].status().carrying
        k = robot.locked_object
        if effector is Effector.LIFT and carrying and k is not None and sim.is_available(k):
            sim.objects.hold(k)
            robot.carried_object = k
            self.events.append(f"{robot.name} lifted object {k}")
        elif effector is Effector.DROP and not carrying and robot.carried_object is not None:
            k, robot.carried_object = robot.carried_object, None
            sim.objects.release(k)  # placed from the camera from now on
            self.events.append(f"{robot.name} dropped object {k}")
            self._gather_if_inside(k, robot)
        elif effector is Effector.RESCUE and k is not None and sim.is_available(k):
            if self._object_age(k, self.team.clock.now()) > self.settings.control_period * 1.5:
                sim.gather_object(k, robot, rewarded=True)  # gone from view: taken
                self.events.append(f"{robot.name} rescued object {k}")
        elif effector is Effector.THROW and k is not None:
            self._gather_if_inside(k, robot)

    def _gather_if_inside(self, k: int, robot) -> None:
        sim = self.sim
        if not sim.has_receptacle or not sim.is_available(k):
            return
        marker = next(m.marker_id for m in self.team.markers.markers.values() if m.name == f"object_{k}")
        pose = self.filter.latest(marker)
        if pose is not None and bool(in_receptacle(np.array(pose.xy()), sim.layout.receptacle)):
            sim.gather_object(k, robot, rewarded=True)
            self.events.append(f"object {k} gathered in the receptacle")

    def close(self) -> None:
        for agent in self.possible_agents:
            with contextlib.suppress(Exception):  # closing must stop every robot it still can
                self.team.drivers[agent].stop()
        if callable(self.team.close):
            self.team.close()
        super().close()
