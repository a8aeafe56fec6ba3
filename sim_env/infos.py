"""Per-agent infos: flat, fixed keys of fixed types and shapes, so that batching tools (TorchRL, PettingZoo's seed
tests, vector envs) take them as they are; accessors give back the grouped views.

Every step, ``infos[agent]`` holds exactly ``info_keys`` (``intention_target`` only with
``predicted_intention=True``, the ``received_*`` and ``messages_*`` keys only with a ``communication`` config):

| key | type | meaning |
|---|---|---|
| `ready` | bool | this agent decides now (at most one agent per step) |
| `duration` | int | physics ticks since this agent's previous decision |
| `intention` | float32 (64, 2) | its broadcast path (start, waypoints, selected point), world frame, zero-padded |
| `intention_length` | int | the number of waypoints in `intention` (0 while idle) |
| `reward_<term>` | float | the named reward terms delivered at this step (`REWARD_TERMS`) |
| `agent_<stat>` | int, float | this agent's episode statistics (`AGENT_STATS`; `agent_reward` is a float) |
| `team_<stat>` | int | the team's episode statistics (`TEAM_STATS`); `team_simulated_ticks` is the paper's time axis |
| `intention_target` | float32 (96, 96) | the supervision target of a predicting network |
| `received_intention` | float32 (N, 64, 2) | row s: the newest path received from agent s, zero-padded |
| `received_intention_length` | int64 (N,) | waypoints of each row (0: nothing, or the sender has no intention) |
| `received_intention_age` | int64 (N,) | ticks since each row's message was sent; -1: none from that agent yet |
| `messages_received` | int | messages that have arrived at this agent this episode |
| `messages_lost` | int | messages to this agent that never arrive (dropped, out of range, behind a wall) |

>>> from sim_env import infos
>>> infos.team_stats(info)["objects_gathered"]        # the grouped views
>>> infos.intention_path(info)                        # (intention_length, 2)
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from sim_env.errors import InfoKeyError
from sim_env.tasks.rewards import REWARD_TERMS

MAX_INTENTION_WAYPOINTS = 64
AGENT_STATS = ("objects", "obstacle_collisions", "robot_collisions", "reward")
TEAM_STATS = ("objects_gathered", "obstacle_collisions", "robot_collisions", "simulated_ticks", "decisions")
INTENTION_TARGET = "intention_target"
RECEIVED_KEYS = ("received_intention", "received_intention_length", "received_intention_age", "messages_received",
                 "messages_lost")  # fmt: skip


def info_keys(predicted_intention: bool = False, communication: bool = False) -> tuple[str, ...]:
    """The keys every ``infos[agent]`` holds, in order (``communication``: the env has a ``communication`` config)."""
    keys = ("ready", "duration", "intention", "intention_length")
    keys += tuple(f"reward_{t}" for t in REWARD_TERMS)
    keys += tuple(f"agent_{s}" for s in AGENT_STATS)
    keys += tuple(f"team_{s}" for s in TEAM_STATS)
    return keys + ((INTENTION_TARGET,) if predicted_intention else ()) + (RECEIVED_KEYS if communication else ())


def _group(info: Mapping[str, Any], prefix: str, names: tuple[str, ...]) -> dict[str, Any]:
    try:
        return {name: info[prefix + name] for name in names}
    except KeyError as missing:
        known = ", ".join(info_keys())
        raise InfoKeyError(f"{missing.args[0]!r} is not in this info; sim_env infos hold {known}") from None


def reward_terms(info: Mapping[str, Any]) -> dict[str, float]:
    """The named reward terms of one agent's info (they sum to the step's reward)."""
    return _group(info, "reward_", REWARD_TERMS)


def agent_stats(info: Mapping[str, Any]) -> dict[str, Any]:
    """One agent's episode statistics: objects credited to it, its collisions, its summed reward."""
    return _group(info, "agent_", AGENT_STATS)


def team_stats(info: Mapping[str, Any]) -> dict[str, int]:
    """The team's statistics (every agent's info holds the same): objects, collisions, simulated ticks, decisions."""
    return _group(info, "team_", TEAM_STATS)


def intention_path(info: Mapping[str, Any]) -> np.ndarray:
    """The agent's broadcast path without its padding: float32 (intention_length, 2), world frame."""
    return info["intention"][: int(info["intention_length"])]


def received_paths(info: Mapping[str, Any]) -> dict[int, np.ndarray]:
    """What one agent has received: sender index -> the path of its newest message (senders heard from only)."""
    lengths, ages = info["received_intention_length"], info["received_intention_age"]
    return {s: info["received_intention"][s, : int(lengths[s])] for s in range(len(lengths)) if ages[s] >= 0}


def pack_intention(path: np.ndarray) -> tuple[np.ndarray, int]:
    """A path as the fixed-shape ``intention`` array (zero-padded) and its length."""
    out = np.zeros((MAX_INTENTION_WAYPOINTS, 2), np.float32)
    out[: len(path)] = path
    return out, len(path)
