"""Macro-actions for per-step learners: every agent acts at every step, a busy agent only with "continue".

>>> from sim_env.integrations.action_mask import MacroActionMask
>>> env = MacroActionMask(sim_env.parallel_env("rescue_4-small_empty-ours"))
>>> observations, infos = env.reset(seed=0)
>>> observations["rescue_0"]["action_mask"]        # the whole map for the agent that decides; else only CONTINUE

Per-step multi-agent learners (BenchMARL's IQL, VDN, QMIX, MAPPO, ...) store one row per agent per step and train
on it. In this env only the ready agent's action is executed; a busy agent's free choice never happened. This
wrapper makes that explicit in the spaces: each agent's action space gains one action, ``continue_action(agent)``
(index ``n``, after the ``n`` map actions), and each observation becomes a ``Dict`` with the env's observation and an
``action_mask``: all ``n`` map actions and not CONTINUE for the agent that must decide, only CONTINUE for a busy one.
A masked learner then chooses and bootstraps over the valid actions only: a busy agent's row always carries
CONTINUE, so no map action is trained from a step where it was not executed, and the value of the agent's last map
action reaches its next decision through the chain of CONTINUE rows in between.

The price is the discount: a per-step learner discounts each env step (each decision of any agent), not each of
the agent's macro-transitions. With ``k`` team decisions between two of an agent's own, its reward is discounted by
``gamma ** k`` instead of ``gamma`` (docs/ecosystem.md#benchmarl says what that does to the paper's gammas). With
one robot every step is its decision and the two coincide.

It needs no learning library (TorchRL's ``PettingZooWrapper`` moves the ``action_mask`` to ``(group, "action_mask")``
and masks its action specs; BenchMARL's masked algorithms read it there).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo.utils.env import ParallelEnv

from sim_env.errors import InvalidArgumentError

OBSERVATION = "observation"
ACTION_MASK = "action_mask"


class MacroActionMask(ParallelEnv):
    """A ``ParallelEnv`` of a sim_env parallel env whose agents all act every step, busy ones with CONTINUE.

    ``step`` needs an action from every live agent: a map action from the agent that decides, CONTINUE from the
    others (anything else is refused, naming the agent: a policy that ignores the mask is a bug to report, not to
    hide). Rewards, dones and infos are the env's.
    """

    def __init__(self, env: ParallelEnv):
        self.env = env
        self.possible_agents = list(env.possible_agents)
        self.metadata = dict(getattr(env, "metadata", {}))
        self.render_mode = getattr(env, "render_mode", None)
        self._actions: dict[str, int] = {a: int(env.action_space(a).n) for a in self.possible_agents}
        self._action_spaces = {a: spaces.Discrete(n + 1) for a, n in self._actions.items()}
        self._observation_spaces = {
            a: spaces.Dict({OBSERVATION: env.observation_space(a), ACTION_MASK: spaces.Box(0, 1, (n + 1,), np.int8)})
            for a, n in self._actions.items()
        }
        self._ready: dict[str, bool] = {}

    # -- spaces ----------------------------------------------------------------------------------------------------
    def action_space(self, agent: str) -> spaces.Discrete:
        return self._action_spaces[agent]

    def observation_space(self, agent: str) -> spaces.Dict:
        return self._observation_spaces[agent]

    def continue_action(self, agent: str) -> int:
        """The action index that means "no new action" for ``agent`` (the last one)."""
        return self._actions[agent]

    def action_mask(self, agent: str, ready: bool) -> np.ndarray:
        """int8 (n + 1,): the map actions for a ready agent, only CONTINUE for a busy one."""
        mask = np.zeros(self._actions[agent] + 1, np.int8)
        if ready:
            mask[:-1] = 1
        else:
            mask[-1] = 1
        return mask

    @property
    def agents(self) -> list[str]:
        return self.env.agents

    # -- the loop --------------------------------------------------------------------------------------------------
    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        observations, infos = self.env.reset(seed=seed, options=options)
        return self._wrap(observations, infos), infos

    def step(self, actions: dict[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        executed = {}
        for agent in self.env.agents:
            if agent not in actions:
                raise InvalidArgumentError(f"no action for {agent}: every live agent acts at every step "
                                           f"(busy ones with continue_action = {self._actions[agent]})")  # fmt: skip
            action = int(np.asarray(actions[agent]).reshape(-1)[0])
            stop = self._actions[agent]
            if self._ready.get(agent, False):
                if not 0 <= action < stop:
                    raise InvalidArgumentError(f"{agent} must decide now: its action must be a map action in "
                                               f"0..{stop - 1}, got {action} (the action mask forbids it)")  # fmt: skip
                executed[agent] = action
            elif action != stop:
                raise InvalidArgumentError(f"{agent} is busy: its action must be continue_action = {stop}, got "
                                           f"{action} (the action mask forbids it)")  # fmt: skip
        unknown = sorted(set(actions) - set(self.env.agents))
        if unknown:
            raise InvalidArgumentError(f"actions for agents that are not live: {', '.join(unknown)}; live: "
                                       f"{', '.join(self.env.agents)}")  # fmt: skip
        observations, rewards, terminations, truncations, infos = self.env.step(executed)
        return self._wrap(observations, infos), rewards, terminations, truncations, infos

    def _wrap(self, observations: dict, infos: dict) -> dict:
        self._ready = {a: bool(infos[a]["ready"]) for a in observations}
        return {a: {OBSERVATION: obs, ACTION_MASK: self.action_mask(a, self._ready[a])}
                for a, obs in observations.items()}  # fmt: skip

    # -- the rest is the env's -------------------------------------------------------------------------------------
    def render(self) -> Any:
        return self.env.render()

    def state(self) -> np.ndarray:
        return self.env.state()

    def close(self) -> None:
        self.env.close()

    @property
    def unwrapped(self) -> ParallelEnv:
        return self.env.unwrapped

    def __getattr__(self, name: str) -> Any:  # channel_names, config ...: the env's
        if name.startswith("_"):
            raise AttributeError(name)
        return getattr(self.env, name)
