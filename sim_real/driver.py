"""The protocol a physical robot's driver implements, as the host-side controller calls it.

A driver is the robot's half of the link: it takes body velocities (or wheel speeds), starts end-effector actions,
stops, and reports its status. Calls never block: ``drive`` sets the velocity until the next call, an end-effector
call starts the action and ``status().busy`` says when it is over. A driver must stop its robot by itself when no
command came for ``command_timeout`` seconds (the robot's own watchdog: the link may die with the host).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum
from typing import Protocol, runtime_checkable


class Effector(str, Enum):
    """The end-effector actions of the four robot types."""

    LIFT = "lift"
    DROP = "drop"
    THROW = "throw"
    RESCUE = "rescue"


@dataclass(frozen=True)
class DriverStatus:
    """What a robot reports: whether it is reachable, whether an end-effector action is under way, whether it
    carries an object, its battery (0..1, or None when unknown) and whether it stopped itself (its own watchdog)."""

    connected: bool
    busy: bool
    carrying: bool = False
    battery: float | None = None
    self_stopped: bool = False


@runtime_checkable
class RobotDriver(Protocol):
    """One physical robot, as the host drives it (``sim_real.loopback.LoopbackDriver`` is the reference)."""

    name: str
    wheel_base: float
    """Effective distance between the wheels (m), for ``wheel_speeds``."""

    def drive(self, v: float, omega: float) -> None:
        """Forward speed ``v`` (m/s) and turn rate ``omega`` (rad/s, counter-clockwise) until the next command."""

    def effect(self, action: Effector) -> None:
        """Start an end-effector action (the robot stands still during it)."""

    def stop(self) -> None:
        """Stop the wheels now (and leave the end effector where it is)."""

    def status(self) -> DriverStatus: ...


def wheel_speeds(v: float, omega: float, wheel_base: float) -> tuple[float, float]:
    """(left, right) wheel speeds (m/s) of a differential drive for body velocities (v, omega)."""
    half = omega * wheel_base / 2
    return v - half, v + half


def body_velocity(left: float, right: float, wheel_base: float) -> tuple[float, float]:
    """The inverse of ``wheel_speeds``: (v, omega) of wheel speeds."""
    return (left + right) / 2, (right - left) / wheel_base
