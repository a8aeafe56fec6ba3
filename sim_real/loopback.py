"""A loopback robot team: robots played in a second, independent PyBullet world, behind the driver protocol.

The world is the real room as the tests imagine it: the same walls and objects as the mirror's layout, robots with
the simulation's bodies, but driven as a differential drive (wheel speeds from (v, omega), each wheel off by a
fixed per-robot bias and per-step noise), with commands arriving ``latency`` seconds late. Nothing here is shared
with the mirror: the mirror learns where things are only through the synthetic camera's images.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import pybullet as p

from sim_env.layouts.base import OBJECT_HALF, LayoutGeometry
from sim_env.robots.body import RobotBody
from sim_env.robots.spec import CARRY_HEIGHT, DROP_HEIGHT, HEIGHT
from sim_env.robots.types import ROBOT_TYPES
from sim_env.world.physics import REMOVED_POSITION, World, yaw_of
from sim_real.driver import DriverStatus, Effector, body_velocity, wheel_speeds

TICK = 1.0 / 240.0
MAX_LEAD = 0.008
MAX_TURN_LEAD = math.radians(20.0)
GRASP_LATERAL, GRASP_BEHIND, GRASP_AHEAD = 0.022, 0.022, 0.066  # where an object centre may lie for the end effector


@dataclass(frozen=True)
class LoopbackSettings:
    latency: float = 0.05
    """s from a command being sent to the robot acting on it."""
    wheel_bias: float = 0.03
    """standard deviation of each wheel's fixed speed error (fraction), drawn per robot."""
    wheel_noise: float = 0.05
    """standard deviation of each wheel's per-tick speed error (fraction)."""
    effector_time: float = 0.6
    """s an end-effector action takes."""
    command_timeout: float = 0.5
    """s without a command after which a robot stops by itself (the driver-side watchdog)."""


class LoopbackWorld:
    """The independent world: a room, its objects and the robots, stepped in simulated time."""

    def __init__(self, layout: LayoutGeometry, robots: Mapping[str, tuple[str, tuple[float, float, float]]],
                 objects: list[tuple[float, float, float]], settings: LoopbackSettings = LoopbackSettings(),
                 seed: int = 0):  # fmt: skip
        """``robots``: agent name -> (robot type, (x, y, heading)); ``objects``: (x, y, yaw) of each object."""
        self.settings = settings
        self.rng = np.random.default_rng(seed)
        self.world = World()
        self.world.reset()  # gravity and the physics settings
        self.world.build_room(layout)
        self.layout = layout
        self.object_ids = [self.world.add_object((x, y), yaw) for x, y, yaw in objects]
        self.removed: set[int] = set()
        self.drivers: dict[str, LoopbackDriver] = {}
        for name, (kind, (x, y, h)) in robots.items():
            spec = ROBOT_TYPES[kind].spec
            self.drivers[name] = LoopbackDriver(name, self, RobotBody(self.world, spec, (x, y), h), spec)
        self.time = 0.0
        for _ in range(60):  # let the objects settle
            self.world.step()

    def advance(self, seconds: float) -> None:
        """Step physics (240 Hz) for ``seconds``; every robot integrates its wheels each tick."""
        for _ in range(max(1, round(seconds / TICK))):
            self.time += TICK
            for driver in self.drivers.values():
                driver._tick(self.time)
            self.world.step()

    def robot_pose(self, name: str) -> tuple[float, float, float]:
        return self.drivers[name].body.pose()

    def object_poses(self) -> dict[int, tuple[float, float, float, float]]:
        """Object index -> (x, y, yaw, height of its top face), for the objects still in the room."""
        out = {}
        cid = self.world.client
        for k, body in enumerate(self.object_ids):
            if k in self.removed:
                continue
            (x, y, z), q = p.getBasePositionAndOrientation(body, physicsClientId=cid)
            out[k] = (x, y, yaw_of(q), z + OBJECT_HALF)
        return out

    def close(self) -> None:
        self.world.close()


class LoopbackDriver:
    """``RobotDriver`` for one robot of a ``LoopbackWorld``."""

    def __init__(self, name: str, world: LoopbackWorld, body: RobotBody, spec):
        self.name = name
        self.wheel_base = 0.1
        self._world = world
        self.body = body
        self.spec = spec
        self._bias = 1.0 + world.rng.normal(0.0, world.settings.wheel_bias, 2)
        self._queue: deque[tuple[float, str, tuple]] = deque()  # (arrival time, kind, arguments)
        self._velocity = (0.0, 0.0)
        self._last_command = 0.0
        self._effect_until = -1.0
        self._pending_effect: Effector | None = None
        self.carried: int | None = None
        self._carry_constraint: int | None = None
        self.self_stopped = False
        x, y, h = body.pose()
        self._target = [x, y, h]
        self.commands = 0

    # -- the protocol ----------------------------------------------------------------------------------------
    def drive(self, v: float, omega: float) -> None:
        self._send("drive", (float(v), float(omega)))

    def effect(self, action: Effector) -> None:
        self._send("effect", (Effector(action),))

    def stop(self) -> None:
        self._send("stop", ())
        # A stop is also applied on the host's side at once: the safety layer must not wait out the link's latency
        # to know the robot was told (the robot still acts on it only when it arrives).

    def status(self) -> DriverStatus:
        return DriverStatus(True, self._world.time < self._effect_until or self._pending_effect is not None,
                            self.carried is not None, None, self.self_stopped)  # fmt: skip

    def _send(self, kind: str, args: tuple) -> None:
        self.commands += 1
        self._queue.append((self._world.time + self._world.settings.latency, kind, args))

    # -- the robot's side ------------------------------------------------------------------------------------
    def _tick(self, now: float) -> None:
        settings = self._world.settings
        while self._queue and self._queue[0][0] <= now:
            _, kind, args = self._queue.popleft()
            self._last_command = now
            self.self_stopped = False
            if kind == "drive":
                self._velocity = args
            elif kind == "stop":
                self._velocity = (0.0, 0.0)
            else:
                self._velocity = (0.0, 0.0)
                self._pending_effect = args[0]
                self._effect_until = now + settings.effector_time
        if now - self._last_command > settings.command_timeout and self._velocity != (0.0, 0.0):
            self._velocity = (0.0, 0.0)  # the robot's own watchdog
            self.self_stopped = True
        if self._pending_effect is not None and now >= self._effect_until:
            self._do(self._pending_effect)
            self._pending_effect = None
        x, y, h = self.body.pose()
        if self._velocity == (0.0, 0.0):
            # Hold still where it is (the drive constraint would otherwise pull it back to a stale target).
            self._target = [x, y, h]
        else:
            left, right = wheel_speeds(*self._velocity, self.wheel_base)
            noise = 1.0 + self._world.rng.normal(0.0, settings.wheel_noise, 2)
            v, omega = body_velocity(left * self._bias[0] * noise[0], right * self._bias[1] * noise[1],
                                     self.wheel_base)  # fmt: skip
            # Integrate the drive target; the body follows it under the constraint's force limit. The target may
            # lead the body by at most MAX_LEAD (so a blocked robot does not wind up a spring it then releases).
            tx, ty, th = self._target
            th += omega * TICK
            tx, ty = tx + v * TICK * math.cos(th), ty + v * TICK * math.sin(th)
            lead = math.hypot(tx - x, ty - y)
            if lead > MAX_LEAD:
                tx, ty = x + (tx - x) * MAX_LEAD / lead, y + (ty - y) * MAX_LEAD / lead
            turn = math.atan2(math.sin(th - h), math.cos(th - h))
            if abs(turn) > MAX_TURN_LEAD:
                th = h + math.copysign(MAX_TURN_LEAD, turn)
            self._target = [tx, ty, th]
        self.body.drive_to(*self._target)

    def _object_in_grasp(self) -> int | None:
        x, y, h = self.body.pose()
        eel = self.spec.end_effector_location
        best = None
        for k, (ox, oy, _, top) in self._world.object_poses().items():
            if k == self.carried or top > 2 * OBJECT_HALF + 0.01:
                continue
            fwd = (ox - x) * math.cos(h) + (oy - y) * math.sin(h)
            lat = -(ox - x) * math.sin(h) + (oy - y) * math.cos(h)
            inside = abs(lat) <= GRASP_LATERAL and eel - GRASP_BEHIND <= fwd <= eel + GRASP_AHEAD
            if inside and (best is None or fwd < best[0]):
                best = (fwd, k)
        return None if best is None else best[1]

    def _do(self, action: Effector) -> None:
        world = self._world.world
        x, y, h = self.body.pose()
        if action is Effector.LIFT and self.carried is None:
            k = self._object_in_grasp()
            if k is not None:
                cf = self.spec.carry_forward
                world.teleport(self._world.object_ids[k], (x + cf * math.cos(h), y + cf * math.sin(h), CARRY_HEIGHT), h)
                self._carry_constraint = world.attach(self.body.body_id, self._world.object_ids[k],
                                                      (cf, 0.0, CARRY_HEIGHT))  # fmt: skip
                self.carried = k
        elif action is Effector.DROP and self.carried is not None:
            world.detach(self._carry_constraint)
            df = self.spec.drop_forward
            world.teleport(self._world.object_ids[self.carried], (x + df * math.cos(h), y + df * math.sin(h),
                                                                  DROP_HEIGHT), h)  # fmt: skip
            self.carried = self._carry_constraint = None
        elif action is Effector.RESCUE:
            k = self._object_in_grasp()
            if k is not None:  # a rescued victim is taken away (by a person, on hardware)
                world.teleport(self._world.object_ids[k], REMOVED_POSITION)
                self._world.removed.add(k)
        elif action is Effector.THROW:
            k = self._object_in_grasp()
            if k is not None:
                world.teleport(self._world.object_ids[k], (x - 0.0135 * math.cos(h), y - 0.0135 * math.sin(h),
                                                           HEIGHT + 2 * OBJECT_HALF), h)  # fmt: skip
                world.push(self._world.object_ids[k], (-5.5, 0.0, 0.0), (0.0, -0.03, 0.0))


class LoopbackClock:
    """The loopback world's time: sleeping advances its physics."""

    def __init__(self, world: LoopbackWorld):
        self.world = world

    def now(self) -> float:
        return self.world.time

    def sleep(self, seconds: float) -> None:
        self.world.advance(seconds)


class LoopbackFrames:
    """Synthetic overhead images of the loopback world, one per camera, stamped with the world's time."""

    def __init__(self, world: LoopbackWorld, cameras, markers, noise=None, seed: int = 0):
        from sim_real.synthetic import ImagingNoise, MarkerScene, SyntheticCamera

        self.world = world
        self.markers = markers
        self.scene = MarkerScene(markers)
        self.cameras = [SyntheticCamera(c, noise or ImagingNoise(), seed=seed + i) for i, c in enumerate(cameras)]
        self._object_markers = {int(m.name.split("_")[1]): m.marker_id for m in markers.markers.values()
                                if m.name.startswith("object_")}  # fmt: skip
        self.frozen_at: float | None = None  # set it to freeze the cameras from that time on (a test's failure)
        self._last: dict[str, tuple[np.ndarray, float]] = {}

    def grab(self) -> dict[str, tuple[np.ndarray, float]]:
        if self.frozen_at is not None and self.world.time >= self.frozen_at and self._last:
            return dict(self._last)
        bodies = self.scene.corner_bodies()
        for name in self.world.drivers:
            x, y, h = self.world.robot_pose(name)
            bodies[self.markers.robot_marker(name).marker_id] = (x, y, h, HEIGHT)
        for k, (x, y, yaw, top) in self.world.object_poses().items():
            if k in self._object_markers:
                bodies[self._object_markers[k]] = (x, y, yaw, top)
        planes = self.scene.planes(bodies)
        self._last = {s.camera.name: (s.render(planes), self.world.time) for s in self.cameras}
        return dict(self._last)


def default_camera(room: tuple[float, float], name: str = "top"):
    """One overhead camera (1280 x 800, 80 degree lens with a webcam's distortion) high enough to see the room and
    its corner markers."""
    from sim_real.camera import Camera, Extrinsics, Intrinsics

    intrinsics = Intrinsics.from_fov(1280, 800, 80.0, (-0.12, 0.03, 0.0005, -0.0003, 0.0))
    half_fov_y = math.atan(400 / intrinsics.camera_matrix[1, 1])
    height = max(1.0, (room[1] / 2 + 0.12) / math.tan(half_fov_y))
    return Camera(name, intrinsics, Extrinsics.looking_down((0.0, 0.0, height), 0.0))


def loopback_team(config, seed: int = 0, settings: LoopbackSettings = LoopbackSettings(), mirror_settings=None,
                  cameras=None, noise=None):  # fmt: skip
    """A whole loopback setup for an env config: the room of ``seed`` with its robots and objects where that seed's
    episode starts, default markers (robots 0.., objects 10.., corners 40..43), synthetic cameras and drivers.
    Returns ``(RealTeam, LoopbackWorld)``; the mirror is then ``MirrorEnv(config, team)`` reset with ``seed``."""
    from sim_env.pettingzoo_env import SpatialIntentionParallelEnv
    from sim_real.markers import MarkerLayout
    from sim_real.poses import PoseEstimator
    from sim_real.setup import MirrorSettings, RealTeam

    env = SpatialIntentionParallelEnv(config)
    try:
        env.reset(seed=seed)
        sim = env.sim
        layout = sim.layout
        robots = {r.name: (r.type.spec.name, r.pose()) for r in sim.robots}
        poses = sim.objects.poses()
        objects = [(float(x), float(y), float(yaw)) for x, y, _, yaw in poses]
    finally:
        env.close()
    world = LoopbackWorld(layout, robots, objects, settings, seed=seed)
    room = (layout.room_length, layout.room_width)
    markers = MarkerLayout.build({name: i for i, name in enumerate(robots)}, list(range(10, 10 + len(objects))),
                                 [40, 41, 42, 43], room)  # fmt: skip
    cameras = cameras or [default_camera(room)]
    frames = LoopbackFrames(world, cameras, markers, noise, seed)
    team = RealTeam(markers, PoseEstimator(cameras, markers), frames, LoopbackClock(world), dict(world.drivers),
                    mirror_settings or MirrorSettings(), world.close)  # fmt: skip
    return team, world
