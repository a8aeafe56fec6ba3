"""RLlib: the env as an RLlib ``MultiAgentEnv`` (new API stack) in which only the agent that decides observes.

>>> from ray.tune.registry import register_env
>>> from sim_env.integrations.rllib import RLlibMultiAgentEnv
>>> register_env("sim_env", lambda config: RLlibMultiAgentEnv(config))
>>> config = PPOConfig().environment("sim_env", env_config={"experiment": "rescue_4-small_empty-ours"})

RLlib's convention is that the agents in a step's observation dict are the ones that act next; an agent absent from
it is not asked for an action and gets no transition. That is this env's semantics exactly, so each agent's RLlib
episode is its chain of decisions, and the reward it earned while executing arrives with its next observation: RLlib
trains on macro-transitions. RLlib's generic ``ParallelPettingZooEnv`` instead returns every agent's observation at
every step, so every agent would "act" at every step and RLlib would train on the ignored actions: use this class.

``env_config``: ``experiment`` (optional, a paper experiment name), ``channels_last`` (default False: observations
are this env's channel-first ``(C, 96, 96)``; True gives ``(96, 96, C)``, the layout RLlib's default CNN encoders
read) plus any ``sim_env.parallel_env`` keyword. Infos are this env's flat infos (``sim_env.infos``).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium
import numpy as np
from ray.rllib.env.multi_agent_env import MultiAgentEnv

import sim_env
from sim_env.errors import InvalidActionError, ResetNeededError


class RLlibMultiAgentEnv(MultiAgentEnv):
    """``sim_env.parallel_env`` for RLlib: each step's observations hold only the agent that decides next
    (every agent's final observation at the episode's end)."""

    def __init__(self, config: Mapping[str, Any] | None = None):
        super().__init__()
        settings = dict(config or {})
        experiment = settings.pop("experiment", None)
        self.channels_last = settings.pop("channels_last", False)
        if not isinstance(self.channels_last, bool):
            raise sim_env.InvalidArgumentError(f"channels_last must be a bool, not {self.channels_last!r}")
        self.env = sim_env.parallel_env(experiment, **settings)
        self.possible_agents = list(self.env.possible_agents)
        self.agents: list[str] = []
        space = self.env.observation_space(self.possible_agents[0])
        if self.channels_last:
            space = gymnasium.spaces.Box(space.low.transpose(1, 2, 0), space.high.transpose(1, 2, 0), dtype=space.dtype)
        self.observation_spaces = {a: space for a in self.possible_agents}
        self.action_spaces = {a: self.env.action_space(a) for a in self.possible_agents}
        self._ready: str | None = None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        observations, infos = self.env.reset(seed=seed, options=options)
        self.agents = list(self.env.agents)
        self._ready = _ready_agent(infos)
        return {self._ready: self._observation(observations[self._ready])}, {self._ready: infos[self._ready]}

    def step(self, action_dict: Mapping[str, Any]):
        if self._ready is None:
            raise ResetNeededError("step() needs an episode: call reset() first")
        if self._ready not in action_dict:
            raise InvalidActionError(f"no action for {self._ready!r}, the agent that decides now; got actions for "
                                     f"{sorted(action_dict)}")  # fmt: skip
        observations, rewards, terminations, truncations, infos = self.env.step({self._ready: action_dict[self._ready]})
        terminated = any(terminations.values())
        truncated = any(truncations.values()) and not terminated
        if terminated or truncated:
            self.agents, self._ready = [], None
            acting = list(observations)  # every agent closes its last macro-transition on its final observation
        else:
            self._ready = _ready_agent(infos)
            acting = [self._ready]
        return (
            {a: self._observation(observations[a]) for a in acting},
            {a: float(r) for a, r in rewards.items() if a in acting or r},
            {**{a: terminated for a in acting}, "__all__": terminated},
            {**{a: truncated for a in acting}, "__all__": truncated},
            {a: infos[a] for a in acting},
        )

    def _observation(self, observation: np.ndarray) -> np.ndarray:
        return np.ascontiguousarray(observation.transpose(1, 2, 0)) if self.channels_last else observation

    def render(self):
        return self.env.render()

    def close(self) -> None:
        self.env.close()


def _ready_agent(infos: Mapping[str, Mapping]) -> str:
    return next(agent for agent, info in infos.items() if info["ready"])
