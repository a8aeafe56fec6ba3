"""RLlib: only the deciding agent observes, so RLlib's episodes are macro-transitions; PPO trains through it."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("ray.rllib")

import sim_env
from sim_env.integrations.rllib import RLlibMultiAgentEnv

CONV_FILTERS = [[8, [8, 8], 4], [16, [4, 4], 2], [16, [4, 4], 2]]  # 96 -> 24 -> 12 -> 6
RESCUE = {"team": "rescue_4", "layout": "small_empty", "task": "rescue"}


def test_only_the_deciding_agent_observes_until_the_end():
    from ray.rllib.utils.pre_checks.env import check_multiagent_environments

    env = RLlibMultiAgentEnv({**RESCUE, "max_cycles": 12})
    check_multiagent_environments(env)
    observations, _ = env.reset(seed=0)
    rng = np.random.default_rng(0)
    for step in range(12):
        (agent,) = observations  # exactly one agent is asked for an action
        assert agent == env._ready
        observations, rewards, terminateds, truncateds, infos = env.step({agent: int(rng.integers(18432))})
        if step < 11:
            assert not truncateds["__all__"] and set(infos) == set(observations)
    assert truncateds["__all__"] and set(observations) == set(env.possible_agents)  # everyone's final observation
    env.close()


def test_channels_last_observations_fit_their_space():
    env = RLlibMultiAgentEnv({**RESCUE, "channels_last": True})
    observations, _ = env.reset(seed=1)
    (observation,) = observations.values()
    assert observation.shape == (96, 96, 3) and env.observation_spaces["rescue_0"].contains(observation)
    with pytest.raises(sim_env.InvalidArgumentError, match="channels_last must be a bool"):
        RLlibMultiAgentEnv({**RESCUE, "channels_last": "yes"})
    env.close()


def test_rllibs_generic_pettingzoo_adapter_would_ask_every_agent_at_every_step():
    # The reason for RLlibMultiAgentEnv: RLlib's own adapter hands every agent an observation, so RLlib would train
    # on the actions the env ignores.
    from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv

    generic = ParallelPettingZooEnv(sim_env.parallel_env(**RESCUE))
    observations, _ = generic.reset(seed=0)
    assert len(observations) == 4
    generic.close()


def test_ppo_samples_one_agent_step_per_decision():
    ray = pytest.importorskip("ray")
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.tune.registry import register_env

    register_env("sim_env_test", lambda config: RLlibMultiAgentEnv(config))
    ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False)
    try:
        config = (
            PPOConfig()
            .environment("sim_env_test", env_config={"experiment": "rescue_4-small_empty-ours", "channels_last": True})
            .env_runners(num_env_runners=0, rollout_fragment_length=32)
            .training(train_batch_size_per_learner=64, minibatch_size=32, num_epochs=1)
            .rl_module(model_config={"conv_filters": CONV_FILTERS, "head_fcnet_hiddens": [32]})
            .multi_agent(policies={"shared"}, policy_mapping_fn=lambda agent_id, episode, **kw: "shared")
        )
        algo = config.build_algo()
        result = algo.train()
        algo.stop()
    finally:
        ray.shutdown()
    runners = result["env_runners"]
    env_steps = runners["num_env_steps_sampled_lifetime"]
    agent_steps = runners["num_agent_steps_sampled_lifetime"]
    assert env_steps >= 64
    assert sum(agent_steps.values()) == env_steps  # one decision per env step, never one per agent and step
    assert "learners" in result
