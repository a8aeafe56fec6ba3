"""The team's policy: one ``TypeLearner`` per robot type, epsilon-greedy acting.

States are what the learners store and read: the env's observation, plus, for predicted-intention experiments, the
env's ground-truth intention map appended as the last channel (the DQN always trains on the ground truth; acting
swaps in the intention network's prediction once training is 9/10 done, and at evaluation).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import torch

from marl_agents.config import TrainConfig
from marl_agents.errors import CheckpointError
from marl_agents.learner import TypeLearner
from sim_env import env_config


class TeamPolicy:
    """Learners per robot type for a team whose env exposes ``possible_agents``, spaces and channel names."""

    def __init__(self, env, config: TrainConfig, device: torch.device):
        self.config = config
        self.device = device
        # What the env was built with, read through the env package's public functions, not the env object.
        self.predicted = bool(env_config(config.experiment, **config.env).predicted_intention)
        self.agent_types = {agent: env.agent_type(agent) for agent in env.possible_agents}
        self.learners: dict[str, TypeLearner] = {}
        self.n_actions: dict[str, int] = {}
        obs_channels = len(env.channel_names())
        for agent in env.possible_agents:
            kind = self.agent_types[agent]
            n = env.action_space(agent).n
            self.n_actions[agent] = n
            map_size = int(env.observation_space(agent).shape[-1])  # the action map is the observation's size
            if kind not in self.learners:
                self.learners[kind] = TypeLearner(
                    kind,
                    obs_channels + (1 if self.predicted else 0),
                    n // (map_size * map_size),
                    config,
                    device,
                    predicted_intention=self.predicted,
                    map_size=map_size,
                )

    def learner(self, agent: str) -> TypeLearner:
        return self.learners[self.agent_types[agent]]

    def stored_state(self, observation: np.ndarray, info: Mapping) -> np.ndarray:
        """The state kept in the buffer: the observation (+ the ground-truth intention target when predicting)."""
        if not self.predicted:
            return observation
        return np.concatenate([observation, info["intention_target"][None].astype(np.float32)], 0)

    def acting_state(self, agent: str, observation: np.ndarray, info: Mapping, ground_truth: bool) -> np.ndarray:
        if not self.predicted or ground_truth:
            return self.stored_state(observation, info)
        predicted = self.learner(agent).predict_intention(observation)
        return np.concatenate([observation, predicted[None].astype(np.float32)], 0)

    def act(self, agent: str, observation: np.ndarray, info: Mapping, epsilon: float, rng: np.random.Generator,
            ground_truth_intention: bool = True) -> int:  # fmt: skip
        """Epsilon-greedy: uniform over all C x 96 x 96 indices with probability epsilon (drawn per decision)."""
        if rng.random() < epsilon:
            return int(rng.integers(self.n_actions[agent]))
        return self.learner(agent).greedy_action(self.acting_state(agent, observation, info, ground_truth_intention))

    def policy_state_dict(self) -> dict:
        return {kind: learner.policy_state_dict() for kind, learner in self.learners.items()}

    def load_policy_state_dict(self, state: Mapping) -> None:
        if set(state) != set(self.learners):
            raise CheckpointError(f"the policy has robot types {sorted(state)}; this team has {sorted(self.learners)}")
        for kind, learner in self.learners.items():
            learner.load_policy_state_dict(state[kind])
