"""TorchRL integration: PettingZooWrapper on the parallel env, macro-transitions of the agents that acted, and
TorchRL's own DQN trained through them (docs/ecosystem.md)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("torchrl")

from torchrl.envs.utils import check_env_specs  # noqa: E402

import sim_env  # noqa: E402
from marl_agents.transitions import MacroTransitionStitcher  # noqa: E402
from sim_env.integrations.torchrl import MacroTransitions, ready_mask, torchrl_env  # noqa: E402

# TorchRL warns that its PettingZoo wrapper is tested against another PettingZoo version; these tests are the check.
pytestmark = pytest.mark.filterwarnings("ignore:PettingZoo in TorchRL is tested:UserWarning")
ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize(("team", "task"), [("rescue_4", "rescue"), ("lifting_2_pushing_2", "foraging")])
def test_wrapper_specs_and_a_rollout_with_one_ready_agent_per_step(team, task):
    env = torchrl_env(team=team, layout="small_divider", task=task)
    assert set(env.group_map) == {name for name, _ in sim_env.env_config(team=team, task=task).team}
    check_env_specs(env)
    rollout = env.rollout(12)
    ready = sum(ready_mask(rollout, group).sum(-1) for group in env.group_map)
    assert ready.tolist() == [1] * 12  # exactly one agent of the team decides at each step
    env.close()


SENTINEL = 7  # the action every busy agent "takes": the env ignores it, so no transition may carry it


def _busy_sentinel_policy(env, group, rng):
    n = env.full_action_spec[group, "action"].space.n

    def policy(td):
        ready = ready_mask(td, group)
        actions = torch.full(ready.shape, SENTINEL, dtype=torch.int64)
        actions[ready] = torch.as_tensor(rng.integers(SENTINEL + 1, n, size=int(ready.sum())))
        td.set((group, "action"), actions)
        return td

    return policy


def test_macro_transitions_carry_only_executed_actions_and_match_the_learner_stitcher():
    env = torchrl_env(team="rescue_4", layout="small_empty", task="rescue")
    env.set_seed(3)
    rollout = env.rollout(60, _busy_sentinel_policy(env, "rescue", np.random.default_rng(0)))
    macro = MacroTransitions(env)
    first, second = macro(rollout[:25]), macro(rollout[25:])  # transitions open across batches close later
    transitions = torch.cat([first, second])
    # Training on every row would see 4 x 60 actions, 180 of them the ignored sentinel; a macro-transition per
    # closed decision carries only what the env executed.
    assert (transitions["action"] != SENTINEL).all()
    open_now = len(macro._stitchers[0].open_slots)
    assert len(transitions) == 60 - open_now
    # The same decisions through marl_agents' stitcher on the plain parallel env give the same transitions.
    plain = sim_env.parallel_env(team="rescue_4", layout="small_empty", task="rescue")
    plain.reset(seed=3)  # set_seed resets with the seed; rollout() resets again, continuing the seed's stream
    observations, infos = plain.reset()
    stitcher, reference = MacroTransitionStitcher(), []
    for t in range(60):
        agent = next(a for a in plain.agents if infos[a]["ready"])
        index = plain.possible_agents.index(agent)
        action = int(rollout["rescue", "action"][t, index])
        np.testing.assert_array_equal(observations[agent], rollout["rescue", "observation"][t, index].numpy())
        stitcher.opened(agent, observations[agent], action)
        observations, rewards, terminations, truncations, infos = plain.step({agent: action})
        reference += stitcher.step(rewards, terminations, truncations, infos, observations.__getitem__)
    plain.close()
    assert [t.action for t in reference] == transitions["action"].tolist()
    assert [plain.possible_agents.index(t.agent) for t in reference] == transitions["agent"].tolist()
    np.testing.assert_allclose([t.reward for t in reference], transitions["next", "reward"][:, 0].numpy(), atol=1e-6)
    assert [t.duration for t in reference] == transitions["duration"].tolist()
    np.testing.assert_array_equal(np.stack([t.next_state for t in reference]), transitions["next", "observation"])
    env.close()


def test_mixed_teams_need_a_group():
    env = torchrl_env(team="lifting_2_pushing_2", layout="small_empty")
    with pytest.raises(ValueError, match="pass group="):
        MacroTransitions(env)
    with pytest.raises(ValueError, match="unknown group 'flying'"):
        MacroTransitions(env, "flying")
    assert MacroTransitions(env, "pushing").n_agents == 2
    env.close()


def test_torchrl_dqn_recipe_trains_on_a_rescue_experiment():
    sys.path.insert(0, str(ROOT / "recipes" / "torchrl_dqn"))
    import torchrl_dqn

    lines = []
    stats = torchrl_dqn.train("rescue_4-small_empty-ours", frames=90, frames_per_batch=30, batch_size=8,
                              updates_per_batch=2, log=lines.append)  # fmt: skip
    assert stats["frames"] == 90 and len(lines) == 3
    assert 0 < stats["transitions"] <= 90  # one per closed decision, never one per agent and step
    assert stats["updates"] > 0 and all(np.isfinite(stats["losses"]))


def test_batched_rollouts_keep_one_stream_per_env():
    env = torchrl_env(team="rescue_4", layout="small_empty", task="rescue")
    first, second = env.rollout(20), env.rollout(20)  # two streams of decisions (consecutive episodes)
    batched = MacroTransitions(env)(torch.stack([first, second]))  # [B=2, T=20], as a batched env's collector gives
    separate = torch.cat([MacroTransitions(env)(first), MacroTransitions(env)(second)])
    assert batched["action"].tolist() == separate["action"].tolist()
    assert batched["duration"].tolist() == separate["duration"].tolist()
    assert torch.equal(batched["next", "observation"], separate["next", "observation"])
    with pytest.raises(sim_env.InvalidArgumentError, match=r"batch shape \[T\] or \[B, T\]"):
        MacroTransitions(env)(torch.stack([torch.stack([first])]))
    env.close()
