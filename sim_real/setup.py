"""What a real (or loopback) run is made of, as protocols the mirror calls: camera frames with their capture times,
a clock, and the team's drivers. ``sim_real.loopback_setup`` builds the loopback kind; ``sim_real.config`` a
hardware kind from a YAML file."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from sim_real.controller import ControllerSettings
from sim_real.driver import RobotDriver
from sim_real.markers import MarkerLayout
from sim_real.poses import FilterSettings, PoseEstimator
from sim_real.safety import SafetySettings


class FrameSource(Protocol):
    def grab(self) -> dict[str, tuple[np.ndarray, float]]:
        """Camera name -> (its latest image, the time it was captured, on the clock's time axis)."""


class Clock(Protocol):
    def now(self) -> float: ...

    def sleep(self, seconds: float) -> None: ...


class WallClock:
    """Real time, for hardware."""

    def now(self) -> float:
        return time.monotonic()

    def sleep(self, seconds: float) -> None:
        time.sleep(max(0.0, seconds))


@dataclass(frozen=True)
class MirrorSettings:
    control_period: float = 0.1
    """s between control steps (a frame, the poses, every busy robot's command)."""
    object_lost_after: float = 3.0
    """s an object may go unseen (under a robot, out of view) before the mirror takes it out of the scene; it
    comes back when it is seen again."""
    max_action_time: float = 30.0
    """s after which a macro-action that has not ended is stopped (the simulation's tick limit, in real time)."""
    controller: ControllerSettings = field(default_factory=ControllerSettings)
    safety: SafetySettings = field(default_factory=SafetySettings)
    filter: FilterSettings = field(default_factory=FilterSettings)


@dataclass
class RealTeam:
    """Everything the mirror needs of the physical side."""

    markers: MarkerLayout
    estimator: PoseEstimator
    frames: FrameSource
    clock: Clock
    drivers: dict[str, RobotDriver]
    settings: MirrorSettings = field(default_factory=MirrorSettings)
    close: object = None  # a callable that releases what the team holds (worlds, sockets), or None
