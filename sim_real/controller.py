"""The host-side controller of one real robot: it follows a macro-action's waypoints with pure pursuit, aligns on
the object before an end-effector action, runs that action, and notices when the robot is stuck.

States (docs/real_robots.md#the-controller): ``turning`` in place until the path is within 5 degrees ahead,
``driving`` by pure pursuit with a 0.1 m lookahead, ``slowing`` over the last stretch, ``aligning`` on the tracked
object before lifting, throwing or rescuing (the target follows the object's latest pose every step, and aligning
ends under 5 degrees and 1 mm), then the end-effector action, then ``idle``. A robot that moves less than
speed / 40000 m (speed in mm/s) per control step while driving, or turns less than speed / 2000 rad per step while
turning, for more than 20 steps in a row, is stuck: the move ends there, as a blocked move ends in simulation.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from enum import Enum

import numpy as np

from sim_real.driver import Effector
from sim_real.errors import RealSetupError

GRASPING = (Effector.LIFT, Effector.THROW, Effector.RESCUE)  # the actions that take an object in front


class ControlState(str, Enum):
    IDLE = "idle"
    TURNING = "turning"
    DRIVING = "driving"
    SLOWING = "slowing"
    ALIGNING = "aligning"
    EFFECTING = "effecting"


class Outcome(str, Enum):
    """How a move ended."""

    REACHED = "reached"
    STUCK = "stuck"
    ALIGN_TIMEOUT = "align_timeout"


@dataclass(frozen=True)
class ControllerSettings:
    lookahead: float = 0.1
    turn_threshold_deg: float = 5.0
    wheel_base: float = 0.1
    min_speed: float = 0.02
    """m/s (20 mm/s)."""
    max_speed: float = 0.1
    """m/s (100 mm/s)."""
    slow_distance: float = 0.1
    """m before the last waypoint where the robot slows from max_speed towards min_speed."""
    reach_tolerance: float = 0.01
    align_tolerance: float = 0.001
    """m of signed distance (end effector to the object's standoff) under which aligning is done."""
    align_clearance: float = 0.01
    """m the aligned object is kept beyond the standoff: a real end effector's hooks reach past the base, and
    touching the object while aligning pushes it away (the simulation's lock-on acts without touching)."""
    align_timeout: float = 4.0
    """s of aligning after which the action goes ahead anyway (tracking noise can keep it from converging)."""
    stuck_steps: int = 20

    def __post_init__(self):
        if not 0 < self.min_speed <= self.max_speed:
            raise RealSetupError(f"controller speeds need 0 < min_speed <= max_speed, got {self.min_speed}, "
                                 f"{self.max_speed}")  # fmt: skip
        for name in ("lookahead", "wheel_base", "slow_distance", "reach_tolerance", "align_tolerance",
                     "align_clearance", "align_timeout"):  # fmt: skip
            if not getattr(self, name) > 0:
                raise RealSetupError(f"controller.{name} must be positive, got {getattr(self, name)!r}")


@dataclass(frozen=True)
class Move:
    """A macro-action as the robot carries it out: robot waypoints (K, 2) ending at the stop pose, whether it
    reverses over the last stretch, the end-effector action after it, and the standoff (end effector ahead of the
    origin) for aligning on an object."""

    waypoints: np.ndarray
    effector: Effector | None = None
    standoff: float = 0.0735
    reverse: bool = False


def _wrap(angle: float) -> float:
    return math.atan2(math.sin(angle), math.cos(angle))


class RealRobotController:
    """One robot's controller; ``step`` returns the (v, omega) command for the latest pose."""

    def __init__(self, settings: ControllerSettings = ControllerSettings()):
        self.settings = settings
        self.state = ControlState.IDLE
        self.outcome: Outcome | None = None
        self.move: Move | None = None

    def start(self, move: Move, object_xy: Callable[[], tuple[float, float] | None] | None = None) -> None:
        """Begin ``move``; ``object_xy`` gives the aligned-on object's latest tracked position (None: not seen)."""
        if len(move.waypoints) < 1:
            raise RealSetupError("a move needs at least one waypoint")
        if move.effector in GRASPING and len(move.waypoints) >= 2:
            # Stop short by the clearance: aligning then closes in on the object without pushing it first.
            wps = np.array(move.waypoints, dtype=float)
            d = wps[-1] - wps[-2]
            n = float(np.hypot(*d))
            if n > self.settings.align_clearance:
                wps[-1] -= d / n * self.settings.align_clearance
            move = Move(wps, move.effector, move.standoff, move.reverse)
        self.move = move
        self.object_xy = object_xy
        self.index = 1 if len(move.waypoints) > 1 else 0
        self.state = ControlState.TURNING
        self.outcome = None
        self._prev: tuple[float, float, float] | None = None
        self._still = 0
        self._align_time = 0.0

    @property
    def busy(self) -> bool:
        return self.state is not ControlState.IDLE

    def finish(self, outcome: Outcome) -> None:
        self.state, self.outcome = ControlState.IDLE, outcome

    # -- one control step ------------------------------------------------------------------------------------
    def step(self, pose: tuple[float, float, float], dt: float) -> tuple[float, float]:
        """The command for this control step (the caller sends it, or runs the end-effector action when the state
        becomes ``effecting``)."""
        if self.state in (ControlState.IDLE, ControlState.EFFECTING):
            return 0.0, 0.0
        s, move = self.settings, self.move
        x, y, h = pose
        goal = move.waypoints[-1]
        remaining = math.hypot(goal[0] - x, goal[1] - y)
        if self.state is ControlState.ALIGNING:
            return self._align(pose, dt)
        if remaining < s.reach_tolerance and self.index >= len(move.waypoints) - 1:
            return self._arrived()
        target = self._lookahead_point(x, y)
        bearing = math.atan2(target[1] - y, target[0] - x)
        if move.reverse and self.index >= len(move.waypoints) - 1:
            bearing = _wrap(bearing + math.pi)
        error = _wrap(bearing - h)
        speed = s.max_speed
        if remaining < s.slow_distance and self.index >= len(move.waypoints) - 1:
            speed = s.min_speed + (s.max_speed - s.min_speed) * remaining / s.slow_distance
        if abs(error) > math.radians(s.turn_threshold_deg) and (self.state is ControlState.TURNING
                                                                 or abs(error) > math.radians(45.0)):  # fmt: skip
            self.state = ControlState.TURNING
            omega = math.copysign(max(s.min_speed, speed) * 2 / s.wheel_base, error)
            omega = math.copysign(min(abs(omega), abs(error) / dt), error)  # no overshoot within a step
            self._stuck_check(pose, turning=True, speed=abs(omega) * s.wheel_base / 2)
            return 0.0, omega
        self.state = ControlState.SLOWING if speed < s.max_speed else ControlState.DRIVING
        # Pure pursuit: the arc through the lookahead point; curvature 2 sin(alpha) / L.
        distance = max(math.hypot(target[0] - x, target[1] - y), 1e-6)
        curvature = 2 * math.sin(error) / distance
        v = -speed if move.reverse and self.index >= len(move.waypoints) - 1 else speed
        self._stuck_check(pose, turning=False, speed=speed)
        return v, speed * curvature

    def _lookahead_point(self, x: float, y: float) -> np.ndarray:
        """The point ``lookahead`` metres along the path beyond the robot's projection onto it (pure pursuit's
        goal point), or the last waypoint when the path ends sooner. Segments already passed are not revisited."""
        wps = self.move.waypoints
        if len(wps) == 1:
            return wps[0]
        best, best_d, best_t = self.index, math.inf, 0.0
        for i in range(max(self.index, 1), len(wps)):  # segment i runs from waypoint i - 1 to i
            a, b = wps[i - 1], wps[i]
            ab = b - a
            length2 = float(ab @ ab)
            t = 0.0 if length2 == 0 else min(1.0, max(0.0, float((np.array([x, y]) - a) @ ab) / length2))
            d = math.hypot(a[0] + t * ab[0] - x, a[1] + t * ab[1] - y)
            if d < best_d - 1e-9:
                best, best_d, best_t = i, d, t
        self.index = best
        left = self.settings.lookahead
        i, point = best, wps[best - 1] + best_t * (wps[best] - wps[best - 1])
        while i < len(wps):
            step = math.hypot(*(wps[i] - point))
            if step >= left:
                return point + (wps[i] - point) * (left / step)
            left -= step
            point = wps[i]
            i += 1
        return wps[-1]

    def _arrived(self) -> tuple[float, float]:
        move = self.move
        if move.effector in GRASPING and self.object_xy is not None:
            self.state = ControlState.ALIGNING
            self._align_time = 0.0
        elif move.effector is not None:
            self.state = ControlState.EFFECTING
        else:
            self.finish(Outcome.REACHED)
        return 0.0, 0.0

    def _align(self, pose: tuple[float, float, float], dt: float) -> tuple[float, float]:
        """Face the tracked object and put the end effector at the standoff from it, re-targeted every step."""
        s = self.settings
        self._align_time += dt
        seen = self.object_xy()
        if seen is None or self._align_time > s.align_timeout:
            # Lost from view, or tracking noise keeps it from converging: act from where it stands.
            self.state = ControlState.EFFECTING
            return 0.0, 0.0
        x, y, h = pose
        error = _wrap(math.atan2(seen[1] - y, seen[0] - x) - h)
        signed = (seen[0] - x) * math.cos(h) + (seen[1] - y) * math.sin(h) - self.move.standoff - s.align_clearance
        if abs(error) < math.radians(s.turn_threshold_deg) and abs(signed) < s.align_tolerance:
            self.state = ControlState.EFFECTING
            return 0.0, 0.0
        v = math.copysign(min(s.min_speed, abs(signed) / dt), signed)
        omega = math.copysign(min(s.min_speed * 2 / s.wheel_base, abs(error) / dt), error)
        return (v if abs(error) < math.radians(s.turn_threshold_deg) else 0.0), omega

    def _stuck_check(self, pose: tuple[float, float, float], turning: bool, speed: float) -> None:
        prev, self._prev = self._prev, pose
        if prev is None:
            return
        speed_mm = 1000 * speed
        if turning:
            still = abs(_wrap(pose[2] - prev[2])) < speed_mm / 2000
        else:
            still = math.hypot(pose[0] - prev[0], pose[1] - prev[1]) < speed_mm / 40000
        self._still = self._still + 1 if still else 0
        if self._still > self.settings.stuck_steps:
            self.finish(Outcome.STUCK)
