"""The waypoint-following motion primitive (docs/behaviour.md#motion-controller), stepped once per physics tick.

It runs thousands of times per decision, so it works on plain floats and calls PyBullet as little as it can.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

import numpy as np

DRIVE_STEP = 0.005  # the 5 mm lead that makes the constraint drive about 1 mm per tick
TURN_STEP = math.radians(15.0)  # the 15 degree lead that makes it turn about 3 degrees per tick
WAYPOINT_TOLERANCE = 0.005
MOVED_THRESHOLD = 0.0005
TURNED_THRESHOLD = math.radians(1.0)
MAX_TURN_STREAK = 100
COLLISION_GATE = 0.005
MAX_ACTION_TICKS = 3200
TWO_PI = 2 * math.pi


class EndReason(str, Enum):
    """Why a move ended."""

    REACHED = "reached"
    OBSTACLE_COLLISION = "obstacle_collision"
    ROBOT_COLLISION = "robot_collision"
    TICK_LIMIT = "tick_limit"


@dataclass
class Plan:
    """A planned move: waypoints with headings, the selected (end-effector) point and the standoff."""

    waypoints: np.ndarray  # (K, 2) robot positions, waypoints[0] = start
    headings: np.ndarray  # (K,)
    target: tuple[float, float]  # the end-effector target (selected point, or the locked object's centre)
    standoff: float


def plan_waypoints(path: np.ndarray, heading: float, standoff: float) -> tuple[np.ndarray, np.ndarray]:
    """Turn an end-effector path into robot waypoints and headings (docs/behaviour.md#motion-controller).

    The last point is pulled back by the standoff so the end effector, not the robot origin, reaches the target;
    if that would make the robot reverse over its last segment, it stops at the pulled-back point and turns there.
    """
    wps = np.array(path, dtype=float)
    seg = np.diff(wps, axis=0)
    headings = np.empty(len(wps))
    headings[0] = heading
    headings[1:] = np.arctan2(seg[:, 1], seg[:, 0])
    last_len = float(np.hypot(*seg[-1]))
    last_dir = np.array([math.cos(headings[-1]), math.sin(headings[-1])])
    wps[-1] = wps[-2] + (last_len - standoff) * last_dir
    if len(wps) > 2 and last_len < standoff:
        wps[-2] = wps[-1]
        d = wps[-2] - wps[-3]
        headings[-2] = math.atan2(d[1], d[0])
    return wps, headings


class MotionController:
    """Drives one robot body along a plan, detecting arrival, stalls, collisions and the tick limit."""

    def __init__(self, body, collision_check):
        self.body = body
        self._collision_check = collision_check  # (x, y) -> (obstacle: bool, robot: bool)
        # Bound once: they run every tick (C callables, see RobotBody).
        self._read_base, self._set_drive_target = body.read_base, body.set_drive_target
        self.plan: Plan | None = None
        self.collisions = (False, False)

    def start(self, plan: Plan) -> None:
        self.plan = plan
        # Plain Python floats: indexing numpy arrays element by element is slow on this per-tick path.
        self._waypoints = [(float(wx), float(wy)) for wx, wy in plan.waypoints]
        self._headings = [float(h) for h in plan.headings]
        self._target = (float(plan.target[0]), float(plan.target[1]))
        self._standoff = float(plan.standoff)
        self.index = 1
        self.ticks = 0
        self.turn_streak = 0
        self.collisions = (False, False)  # (obstacle, robot) contacts of the tick that ended the move
        self.prev: tuple[float, float, float] | None = None
        x, y, _ = self.body.pose()
        self.start_xy = (x, y)

    def tick(self) -> EndReason | None:
        """Advance one physics tick; returns why the move ended, or None while it goes on."""
        self.ticks += 1
        (x, y, _), (qx, qy, qz, qw) = self._read_base()
        h = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))  # physics.yaw_of, inlined
        prev = self.prev
        self.prev = (x, y, h)
        if prev is not None:
            driving = math.hypot(x - prev[0], y - prev[1]) > MOVED_THRESHOLD
            turning = abs((h - prev[2] + math.pi) % TWO_PI - math.pi) > TURNED_THRESHOLD  # wrapped to [-pi, pi)
            self.turn_streak = self.turn_streak + 1 if turning else 0
            not_moving = (not driving and not turning) or self.turn_streak > MAX_TURN_STREAK
            # Contacts in the first 5 mm are ignored so a robot can turn away from a wall it starts against.
            if not_moving or math.hypot(x - self.start_xy[0], y - self.start_xy[1]) > COLLISION_GATE:
                obstacle, robot = self._collision_check(x, y)
                if obstacle or robot:
                    self.collisions = (obstacle, robot)  # both can happen in one tick; both are penalised
                    return EndReason.ROBOT_COLLISION if robot else EndReason.OBSTACLE_COLLISION
            if self.ticks > MAX_ACTION_TICKS:
                return EndReason.TICK_LIMIT
            if not_moving:
                # A stalled robot counts its waypoint as reached, even when blocked
                # (docs/behaviour.md#motion-controller).
                self.index += 1
                if self.index >= len(self._waypoints):
                    return EndReason.REACHED
        # The drive command, inlined (it runs every tick): turn toward the waypoint's heading in 15 degree leads,
        # then drive toward the waypoint in 5 mm leads; the target orientation is a yaw quaternion.
        wx, wy = self._waypoints[self.index]
        wh = self._headings[self.index]
        err = (wh - h + math.pi) % TWO_PI - math.pi
        if err > TURN_STEP or err < -TURN_STEP:
            tx, ty, heading = x, y, h + (TURN_STEP if err > 0 else -TURN_STEP)
        else:
            dx, dy = wx - x, wy - y
            dist = math.hypot(dx, dy)
            if dist < WAYPOINT_TOLERANCE:
                tx, ty, heading = wx, wy, wh
            else:
                gx, gy = self._target
                heading = math.atan2(dy, dx)
                if math.hypot(gx - x, gy - y) < self._standoff:  # closer than the standoff: back up, still facing it
                    heading = (heading + TWO_PI) % TWO_PI - math.pi
                step = DRIVE_STEP / dist
                tx, ty = x + dx * step, y + dy * step
        half = 0.5 * heading
        self._set_drive_target((tx, ty, 0.0), (0.0, 0.0, math.sin(half), math.cos(half)))
        return None

    def distance_to_final(self) -> float:
        x, y, _ = self.body.pose()
        fx, fy = self._waypoints[-1]
        return math.hypot(fx - x, fy - y)
