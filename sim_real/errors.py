"""Errors of the real-robot edge: every one is a ``sim_env`` error, so the commands report it as one line."""

from __future__ import annotations

from sim_env.errors import InvalidConfigError, SimEnvError


class RealSetupError(InvalidConfigError):
    """A real-robot configuration (cameras, markers, robots) that is missing a part or inconsistent."""


class CalibrationError(SimEnvError, RuntimeError):
    """A camera calibration that cannot be computed from the images given (too few board views, no corners)."""


class SafetyStopError(SimEnvError, RuntimeError):
    """The safety layer stopped every robot (stale poses, a late command or the emergency stop)."""
