"""The turn-based (AEC) view of the env: ``agent_selection`` is always the agent whose decision the env waits for.

PettingZoo's generic ``parallel_to_aec`` cycles through every agent in a fixed order and steps the parallel env once
per cycle, so in an env with asynchronous macro-actions most of the actions it collects belong to busy agents and
are ignored, while a turn-based learner credits them as taken. Here each ``step(action)`` is the selected agent's
decision: it is sent to the parallel env at once, every agent's reward since its last turn is accumulated, and the
next selected agent is the next ready one (robots that finish in the same tick follow each other in zero-tick
steps, as in the parallel env). An episode ends for every agent at once; the dead agents are then stepped with
``None`` one after another, as the AEC API asks.

``max_cycles`` keeps its env meaning here: a limit on decisions (env steps), not on rounds of every agent.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from pettingzoo import AECEnv

from sim_env.pettingzoo_env import SpatialIntentionParallelEnv


class TurnBasedAECEnv(AECEnv):
    """An AECEnv over ``SpatialIntentionParallelEnv`` whose ``agent_selection`` is the ready agent."""

    def __init__(self, parallel: SpatialIntentionParallelEnv):
        super().__init__()
        self.parallel = parallel
        self.metadata = parallel.metadata
        self.render_mode = parallel.render_mode
        self.possible_agents = list(parallel.possible_agents)
        self.state_space = parallel.state_space
        self.agents: list[str] = []
        self._observations: dict[str, np.ndarray] = {}

    # -- spaces and extras ----------------------------------------------------------------------------------------
    def observation_space(self, agent: str):
        return self.parallel.observation_space(agent)

    def action_space(self, agent: str):
        return self.parallel.action_space(agent)

    def channel_names(self, agent: str | None = None) -> tuple[str, ...]:
        return self.parallel.channel_names(agent)

    def agent_type(self, agent: str) -> str:
        return self.parallel.agent_type(agent)

    def state(self) -> np.ndarray:
        return self.parallel.state()

    def render(self):
        return self.parallel.render()

    def close(self) -> None:
        self.parallel.close()

    def observe(self, agent: str) -> np.ndarray:
        return self._observations[agent]

    # -- episode --------------------------------------------------------------------------------------------------
    def reset(self, seed: int | None = None, options: dict | None = None) -> None:
        observations, infos = self.parallel.reset(seed=seed, options=options)
        self.agents = list(self.parallel.agents)
        self._observations = dict(observations)
        self.rewards = dict.fromkeys(self.agents, 0.0)
        self._cumulative_rewards = dict.fromkeys(self.agents, 0.0)
        self.terminations = dict.fromkeys(self.agents, False)
        self.truncations = dict.fromkeys(self.agents, False)
        self.infos = dict(infos)
        self._skip_agent_selection = None
        self.agent_selection = self._ready_agent()

    def _ready_agent(self) -> str:
        return next(agent for agent in self.agents if self.infos[agent]["ready"])

    def step(self, action: Any) -> None:
        agent = self.agent_selection
        if self.terminations[agent] or self.truncations[agent]:
            self._was_dead_step(action)
            return
        self._cumulative_rewards[agent] = 0.0
        observations, rewards, terminations, truncations, infos = self.parallel.step({agent: action})
        self._observations.update(observations)
        self.rewards = {a: float(rewards[a]) for a in self.agents}
        self.terminations = {a: bool(terminations[a]) for a in self.agents}
        self.truncations = {a: bool(truncations[a]) for a in self.agents}
        self.infos = {a: infos[a] for a in self.agents}
        self._accumulate_rewards()
        if any(self.terminations.values()) or any(self.truncations.values()):
            self._deads_step_first()
        else:
            self.agent_selection = self._ready_agent()
