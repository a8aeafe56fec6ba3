"""SuperSuit: vector envs of sim_env (one slot per agent and env copy) whose learner sees only the agents that acted.

>>> from sim_env.integrations.supersuit import vector_env
>>> venv = vector_env("lifting_2_pushing_2-large_empty-base", num_envs=2)
>>> observations, infos = venv.reset(seed=0)
>>> observations, rewards, terminations, truncations, infos = venv.step(actions)   # one action per slot
>>> venv.transitions                                     # the macro-transitions closed at this step

SuperSuit's ``pettingzoo_env_to_vec_env_v1`` gives every slot a transition at every step, but the env executes only
the ready agent's action (``venv.ready``): a learner that trains on every slot's transition trains on actions that
never happened. ``ReadyTransitionsVecEnv`` keeps SuperSuit's stepping and adds, step by step, the
macro-transitions of the slots that acted (``sim_env.integrations.macro``). Mixed teams get SuperSuit's
``pad_action_space_v0`` (a pushing robot has one action channel, the others two); a padded action beyond a slot's
space is executed as action 0 by SuperSuit, and the transition records the executed action. Mask the padded part with
``venv.action_counts``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import supersuit
from pettingzoo.utils.wrappers import BaseParallelWrapper

import sim_env
from sim_env.integrations.macro import ClosedTransitions, SlotStitcher

FINAL_INFO = "final_info"


class _KeepFinalInfos(BaseParallelWrapper):
    """SuperSuit's vector env replaces the last step's infos with the next episode's reset infos; keep a copy."""

    def step(self, actions):
        observations, rewards, terminations, truncations, infos = super().step(actions)
        if not self.env.agents:
            infos = {a: {**info, FINAL_INFO: dict(info)} for a, info in infos.items()}
        return observations, rewards, terminations, truncations, infos


class ReadyTransitionsVecEnv:
    """A SuperSuit vector env of sim_env (gymnasium-style) plus ``transitions`` and ``ready``."""

    def __init__(self, venv: Any, action_counts: list[int], bootstrap_truncation: bool = False):
        self.venv = venv
        self.num_envs = venv.num_envs
        self.observation_space, self.action_space = venv.observation_space, venv.action_space
        self.action_counts = np.asarray(action_counts, np.int64)
        """Each slot's own number of actions (padded slots execute any index beyond it as 0)."""
        self._stitcher = SlotStitcher(self.num_envs, bootstrap_truncation)
        self._observations: np.ndarray | None = None
        self.ready = np.zeros(self.num_envs, bool)
        """The slots whose action the next ``step`` executes."""
        self.transitions = ClosedTransitions()
        """The macro-transitions closed by the last ``step`` (``slot`` says whose)."""

    def reset(self, seed: int | None = None, options: dict | None = None):
        observations, infos = self.venv.reset(seed=seed, options=options)
        self._stitcher.reset()
        self._observations, self.ready = observations, _ready(infos)
        self.transitions = ClosedTransitions()
        return observations, infos

    def step(self, actions):
        if self._observations is None:
            raise sim_env.ResetNeededError("step() needs an episode: call reset() first")
        actions = np.asarray(actions)
        executed = np.where(actions < self.action_counts, actions, 0)
        observations, rewards, terminations, truncations, infos = self.venv.step(actions)
        final = [info.get(FINAL_INFO, info) for info in infos]
        next_observations = np.stack([info.get("terminal_observation", observations[i])
                                      for i, info in enumerate(infos)])  # fmt: skip
        self.transitions = self._stitcher.step(
            ready=self.ready, observation=self._observations, action=executed, reward=rewards,
            next_ready=_ready(infos), next_observation=next_observations, terminated=terminations.astype(bool),
            truncated=truncations.astype(bool), duration=np.array([info["duration"] for info in final]),
        )  # fmt: skip
        self._observations, self.ready = observations, _ready(infos)
        return observations, rewards, terminations, truncations, infos

    def close(self) -> None:
        self.venv.close()


def _ready(infos: list[dict]) -> np.ndarray:
    return np.array([bool(info["ready"]) for info in infos])


def vector_env(experiment: str | None = None, *, num_envs: int = 1, bootstrap_truncation: bool = False,
               **kwargs: Any) -> ReadyTransitionsVecEnv:  # fmt: skip
    """``num_envs`` copies of ``sim_env.parallel_env`` (same arguments) as one SuperSuit vector env of
    ``num_envs * n_agents`` slots (env-major, agents in ``possible_agents`` order), in this process."""
    if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
        raise sim_env.InvalidArgumentError(f"num_envs must be a positive integer, got {num_envs!r}")
    env = sim_env.parallel_env(experiment, **kwargs)
    counts = [env.action_space(a).n for a in env.possible_agents]
    padded = supersuit.pad_action_space_v0(env) if len(set(counts)) > 1 else env
    venv = supersuit.concat_vec_envs_v1(supersuit.pettingzoo_env_to_vec_env_v1(_KeepFinalInfos(padded)), num_envs,
                                        num_cpus=0, base_class="gymnasium")  # fmt: skip
    env.close()  # the vector env runs copies (each a fresh env with its own physics); the template is done
    return ReadyTransitionsVecEnv(venv, counts * num_envs, bootstrap_truncation)
