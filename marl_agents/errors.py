"""Every error marl_agents raises on purpose derives from ``MarlAgentsError`` (and from the builtin it refines)."""

from __future__ import annotations


class MarlAgentsError(Exception):
    """Base class: ``except marl_agents.MarlAgentsError`` catches every refusal of the learner's commands."""


class ConfigError(MarlAgentsError, ValueError):
    """A training configuration key or value that is not valid."""


class CheckpointError(MarlAgentsError, ValueError):
    """A checkpoint that is missing, corrupt, unsafe, or of another experiment."""


class WorkerError(MarlAgentsError, RuntimeError):
    """An env worker failed; the message carries the worker's exception."""


class InspectorError(MarlAgentsError, ValueError):
    """``marl-inspect`` refused an input: an unknown target, a click outside the map, an action out of turn."""
