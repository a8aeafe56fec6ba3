"""The safety layer between the controllers and the drivers: speed limits, a watchdog, and an emergency stop.

Every command passes through ``SafetyLayer.drive``, which clamps it. ``check`` runs every control step: when a
robot's pose is older than ``pose_timeout`` (a frozen or blocked camera) or the loop itself is late (no control step
for ``command_timeout``: the host stalled), every robot is stopped and the layer stays tripped until ``reset``.
The emergency stop does the same at once. A tripped layer refuses every command.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

from sim_real.driver import Effector, RobotDriver
from sim_real.errors import RealSetupError, SafetyStopError


@dataclass(frozen=True)
class SafetySettings:
    max_speed: float = 0.1
    """m/s: the fastest a robot is driven (the reference's robots ran at most 100 mm/s)."""
    max_turn_rate: float = 2.0
    """rad/s."""
    pose_timeout: float = 0.5
    """s: a robot pose older than this stops everything."""
    command_timeout: float = 0.5
    """s: a control step later than this after the previous one stops everything."""

    def __post_init__(self):
        for name in ("max_speed", "max_turn_rate", "pose_timeout", "command_timeout"):
            if not getattr(self, name) > 0:
                raise RealSetupError(f"safety.{name} must be positive, got {getattr(self, name)!r}")


class SafetyLayer:
    """Guards a team of drivers (by agent name)."""

    def __init__(self, drivers: Mapping[str, RobotDriver], settings: SafetySettings = SafetySettings()):
        self.drivers = dict(drivers)
        self.settings = settings
        self.tripped: str | None = None  # why everything was stopped; None while running
        self._last_step: float | None = None

    def drive(self, agent: str, v: float, omega: float) -> None:
        self._refuse_when_tripped()
        s = self.settings
        if not (math.isfinite(v) and math.isfinite(omega)):
            self.trip(f"non-finite command for {agent}: v={v}, omega={omega}")
        self.drivers[agent].drive(max(-s.max_speed, min(s.max_speed, v)),
                                  max(-s.max_turn_rate, min(s.max_turn_rate, omega)))  # fmt: skip

    def effect(self, agent: str, action: Effector) -> None:
        self._refuse_when_tripped()
        self.drivers[agent].effect(action)

    def stop(self, agent: str) -> None:
        self.drivers[agent].stop()

    def check(self, now: float, pose_ages: Mapping[str, float]) -> None:
        """One control step's watchdog: stops everything (raising ``SafetyStopError``) on stale poses or a late
        step."""
        self._refuse_when_tripped()
        s = self.settings
        if self._last_step is not None and now - self._last_step > s.command_timeout:
            self.trip(f"control step late: {now - self._last_step:.2f} s since the last (limit {s.command_timeout} s)")
        self._last_step = now
        stale = {a: age for a, age in pose_ages.items() if age > s.pose_timeout}
        if stale:
            ages = ", ".join(f"{a} {age:.2f} s" for a, age in sorted(stale.items()))
            self.trip(f"stale poses ({ages}; limit {s.pose_timeout} s): is a camera frozen or blocked?")

    def emergency_stop(self, reason: str = "emergency stop") -> None:
        """Stop every robot now and stay stopped until ``reset`` (safe to call from a signal handler: no raise)."""
        self._stop_all(reason)

    def trip(self, reason: str) -> None:
        """Stop every robot and raise ``SafetyStopError``."""
        self._stop_all(reason)
        raise SafetyStopError(reason)

    def _stop_all(self, reason: str) -> None:
        for driver in self.drivers.values():
            driver.stop()
        self.tripped = reason

    def reset(self) -> None:
        """Clear a trip (a person checked the robots); the watchdog starts over."""
        self.tripped = None
        self._last_step = None

    def _refuse_when_tripped(self) -> None:
        if self.tripped is not None:
            raise SafetyStopError(f"the safety layer is tripped ({self.tripped}); reset() it after checking the robots")
