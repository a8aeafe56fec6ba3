"""sim_env: a PettingZoo ParallelEnv of multi-robot mobile manipulation with asynchronous macro-actions.

>>> import sim_env
>>> env = sim_env.parallel_env(team="lifting_4", layout="small_empty")
>>> observations, infos = env.reset(seed=0)

It depends on numpy, OpenCV, PyBullet, Gymnasium and PettingZoo only (never on torch).
"""

from __future__ import annotations

from typing import Any

from sim_env import infos
from sim_env.aec_env import TurnBasedAECEnv
from sim_env.config import INTENTIONS, TASKS, EnvConfig, make_config
from sim_env.errors import (
    ActionTypeError,
    ConfigTypeError,
    EpisodeOverError,
    IgnoredOptionsWarning,
    InfoKeyError,
    InvalidActionError,
    InvalidArgumentError,
    InvalidConfigError,
    NoFreeSpaceError,
    PlacementError,
    ResetNeededError,
    SimEnvError,
    UnknownNameError,
)
from sim_env.experiments import experiment_names, experiment_settings
from sim_env.layouts import LAYOUTS
from sim_env.pettingzoo_env import SpatialIntentionParallelEnv
from sim_env.robots.types import ROBOT_TYPES

__version__ = "0.1.0"


def parallel_env(experiment: str | None = None, *, render_mode: str | None = None, **kwargs: Any):
    """Create the ParallelEnv from keywords (``team``, ``layout``, ``task``, ...) or a paper experiment name.

    Keywords given with an experiment name override its settings.
    """
    return SpatialIntentionParallelEnv(env_config(experiment, **kwargs), render_mode=render_mode)


def env_config(experiment: str | None = None, **kwargs: Any) -> EnvConfig:
    """The validated ``EnvConfig`` that ``parallel_env`` would build, without building anything.

    Raises a ``SimEnvError`` (a ``ValueError`` or ``TypeError``) naming the bad keyword or value.
    """
    settings: dict[str, Any] = {}
    if experiment is not None:
        settings = experiment_settings(experiment)
        settings.pop("variant")
    settings.update(kwargs)
    return make_config(**settings)


def experiments() -> tuple[str, ...]:
    """The paper's 91 experiment names (``<team>-<layout>-<variant>``), each accepted by ``parallel_env``."""
    return experiment_names()


def env(experiment: str | None = None, **kwargs: Any):
    """The turn-based (AEC) view of ``parallel_env``: ``agent_selection`` is always the ready agent, so every
    action a turn-based learner takes is the one the env executes (``TurnBasedAECEnv``)."""
    return TurnBasedAECEnv(parallel_env(experiment, **kwargs))


def _foraging(**kwargs: Any):
    kwargs.setdefault("task", "foraging")
    return parallel_env(**kwargs)


def _rescue(**kwargs: Any):
    kwargs.setdefault("task", "rescue")
    kwargs.setdefault("team", "rescue_4")
    return parallel_env(**kwargs)


def _register() -> None:
    import pettingzoo

    if not hasattr(pettingzoo, "register"):  # PettingZoo has a registry from 1.27; before it, use parallel_env()
        return
    for env_id, entry in (("sim_env/Foraging-v2", _foraging), ("sim_env/Rescue-v2", _rescue)):
        if env_id not in pettingzoo.parallel_registry:
            pettingzoo.register("parallel", env_id, entry_point=entry)


_register()

__all__ = [
    "INTENTIONS",
    "LAYOUTS",
    "ROBOT_TYPES",
    "TASKS",
    "ActionTypeError",
    "ConfigTypeError",
    "EnvConfig",
    "EpisodeOverError",
    "IgnoredOptionsWarning",
    "InfoKeyError",
    "InvalidActionError",
    "InvalidArgumentError",
    "InvalidConfigError",
    "NoFreeSpaceError",
    "PlacementError",
    "ResetNeededError",
    "SimEnvError",
    "SpatialIntentionParallelEnv",
    "TurnBasedAECEnv",
    "UnknownNameError",
    "__version__",
    "env",
    "env_config",
    "experiment_names",
    "experiment_settings",
    "experiments",
    "infos",
    "parallel_env",
]
