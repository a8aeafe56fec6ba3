"""The action-mask wrapper for per-step learners: the ready agent's mask is the map, a busy agent's only CONTINUE;
through TorchRL's PettingZooWrapper a masked greedy policy never gives a busy agent a map action."""

from __future__ import annotations

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

import sim_env
from sim_env.integrations.action_mask import ACTION_MASK, OBSERVATION, MacroActionMask

N_MAP = 2 * 96 * 96  # rescue robots: two action channels


def _masked(team="rescue_4", **kwargs):
    return MacroActionMask(sim_env.parallel_env(team=team, layout="small_empty", task="rescue", **kwargs))


def _masked_sample(env, observations, rng):
    return {a: int(rng.choice(np.flatnonzero(observations[a][ACTION_MASK]))) for a in env.agents}


def test_the_wrapper_passes_pettingzoos_parallel_api_test():
    parallel_api_test(_masked(max_cycles=8), num_cycles=10)  # it samples each agent's action within its mask


def test_exactly_the_ready_agent_may_choose_and_the_others_only_continue():
    env = _masked()
    observations, infos = env.reset(seed=1)
    rng = np.random.default_rng(0)
    for _ in range(12):
        ready = [a for a in env.agents if infos[a]["ready"]]
        assert len(ready) == 1
        for agent in env.agents:
            mask = observations[agent][ACTION_MASK]
            assert mask.shape == (N_MAP + 1,) and env.continue_action(agent) == N_MAP
            if agent in ready:
                assert mask[:N_MAP].all() and not mask[N_MAP]
            else:
                assert not mask[:N_MAP].any() and mask[N_MAP]
        observations, _, _, _, infos = env.step(_masked_sample(env, observations, rng))
    env.close()


def test_the_same_rollout_as_the_plain_env_stepping_only_the_ready_agent():
    wrapped, plain = _masked(), sim_env.parallel_env(team="rescue_4", layout="small_empty", task="rescue")
    observations, _ = wrapped.reset(seed=5)
    plain_obs, plain_infos = plain.reset(seed=5)
    rng = np.random.default_rng(1)
    for _ in range(12):
        for agent in plain.agents:
            np.testing.assert_array_equal(observations[agent][OBSERVATION], plain_obs[agent])
        actions = _masked_sample(wrapped, observations, rng)
        observations, rewards, _, _, infos = wrapped.step(actions)
        ready = {a: actions[a] for a in plain.agents if plain_infos[a]["ready"]}
        plain_obs, plain_rewards, _, _, plain_infos = plain.step(ready)
        assert rewards == plain_rewards and infos.keys() == plain_infos.keys()
    wrapped.close()
    plain.close()


def test_a_choice_the_mask_forbids_is_refused_naming_the_agent():
    env = _masked()
    observations, infos = env.reset(seed=0)
    ready = next(a for a in env.agents if infos[a]["ready"])
    busy = next(a for a in env.agents if not infos[a]["ready"])
    actions = {a: env.continue_action(a) for a in env.agents}
    with pytest.raises(sim_env.InvalidArgumentError, match=f"{ready} must decide now"):
        env.step(actions)
    with pytest.raises(sim_env.InvalidArgumentError, match=f"{busy} is busy"):
        env.step({**actions, ready: 3, busy: 3})
    with pytest.raises(sim_env.InvalidArgumentError, match=f"no action for {busy}"):
        env.step({ready: 3})
    env.close()


def test_torchrl_masked_greedy_policy_gives_busy_agents_continue_and_the_ready_agent_its_best_map_action():
    torch = pytest.importorskip("torch")
    pytest.importorskip("torchrl")
    from tensordict.nn import TensorDictModule, TensorDictSequential
    from torchrl.envs import PettingZooWrapper
    from torchrl.modules import QValueModule

    env = PettingZooWrapper(env=_masked(), categorical_actions=True)
    assert ("rescue", "action_mask") in env.observation_spec.keys(True, True)
    # Q-values that prefer a map action everywhere, CONTINUE least: an unmasked argmax would give every busy agent
    # a map action, which the env ignores (and this wrapper refuses).
    q = torch.linspace(1.0, 2.0, N_MAP + 1).flip(0)
    policy = TensorDictSequential(
        TensorDictModule(
            lambda obs: q.expand(*obs.shape[:-3], N_MAP + 1).clone(),
            in_keys=[("rescue", "observation", OBSERVATION)],
            out_keys=[("rescue", "action_value")],
        ),
        QValueModule(
            action_space="categorical",
            action_value_key=("rescue", "action_value"),
            out_keys=[("rescue", "action"), ("rescue", "action_value"), ("rescue", "chosen_action_value")],
            action_mask_key=("rescue", "action_mask"),
        ),
    )
    rollout = env.rollout(12, policy)
    ready = rollout["rescue", "info", "ready"] > 0.5
    actions = rollout["rescue", "action"]
    assert ready.sum(-1).tolist() == [1] * 12
    assert (actions[~ready] == N_MAP).all()  # every busy row: CONTINUE, so no map action is learnt from it
    assert (actions[ready] == 0).all()  # the ready agent's best map action (its mask excludes CONTINUE)
    assert (rollout["rescue", "action_mask"][~ready][:, :N_MAP] == 0).all()
    env.close()
