"""The exception hierarchy of sim_env.

Every error a user can trigger is a subclass of ``SimEnvError`` and of the builtin type a caller would expect
(``ValueError`` or ``TypeError``), so ``except ValueError`` keeps working while ``except SimEnvError`` catches
everything raised on purpose by this package.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable


class SimEnvError(Exception):
    """Base class of every error raised on purpose by sim_env."""


MAX_LISTED = 20  # an error message lists at most this many valid names when a function lists them all


class UnknownNameError(SimEnvError, ValueError):
    """A name (layout, robot type, task, experiment, config key, ...) that is not registered."""

    def __init__(self, kind: str, name: object, valid: Iterable[str], note: str = "", listed_by: str = ""):
        self.kind = kind
        self.name = name
        self.valid = sorted(valid)
        self.suggestions = closest_names(name, self.valid)
        hint = did_you_mean(name, self.valid)
        note = f" ({note})" if note else ""
        if listed_by and len(self.valid) > MAX_LISTED:  # a long list buries the hint: point at where it is
            valid_part = f"{len(self.valid)} valid {kind}s are listed by {listed_by}"
        else:
            valid_part = f"valid {kind}s are: {', '.join(self.valid)}"
        super().__init__(f"unknown {kind} {name!r}{hint}{note}; {valid_part}")


def closest_names(name: object, valid: Iterable[str], count: int = 3) -> list[str]:
    """The valid names closest to a mistyped one (difflib's ratio), best first; empty when none is close."""
    return difflib.get_close_matches(str(name), list(valid), n=count, cutoff=0.6)


def did_you_mean(name: object, valid: Iterable[str]) -> str:
    """`` (did you mean 'a' or 'b'?)`` for the closest valid names, or an empty string when none is close."""
    close = closest_names(name, valid)
    return f" (did you mean {' or '.join(map(repr, close))}?)" if close else ""


class InvalidConfigError(SimEnvError, ValueError):
    """A configuration value that is out of range or inconsistent."""


class ConfigTypeError(SimEnvError, TypeError):
    """A configuration value of the wrong type (a team that is not a string, mapping or pairs; a flag that is not a
    bool; rewards that are not weights)."""


class InvalidActionError(SimEnvError, ValueError):
    """An action that is out of range, for an unknown agent, or given at the wrong time."""


class ActionTypeError(SimEnvError, TypeError):
    """An action of the wrong Python type (floats, strings, arrays of the wrong shape, ...)."""


class InvalidArgumentError(SimEnvError, ValueError, TypeError):
    """A call argument that is not valid (reset's ``seed`` or ``options``, ``render_mode``); a ``ValueError`` and a
    ``TypeError`` alike, since a wrong type and a wrong value of it are the same mistake to a caller."""


class ResetNeededError(SimEnvError, RuntimeError):
    """A call that needs an episode (``state()``, ``render()``) before the first ``reset()``."""


class IgnoredOptionsWarning(UserWarning):
    """``reset`` was given options, which this env does not take (they are ignored)."""


class EpisodeOverError(SimEnvError, ValueError):
    """``step`` was called after the episode ended; call ``reset`` first."""


class NoFreeSpaceError(SimEnvError, RuntimeError):
    """The configuration space has no free cell, so nothing can be snapped or planned."""


class PlacementError(SimEnvError, RuntimeError):
    """Random placement of robots or objects failed after the bounded number of retries."""


class InfoKeyError(SimEnvError, KeyError):
    """An info accessor (``sim_env.infos``) was given a mapping without the keys it reads."""


class MissingDependencyError(SimEnvError, ImportError):
    """An optional dependency is needed for the requested feature."""
