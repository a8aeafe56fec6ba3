"""The turn-based view: the selected agent is always the ready one, and each of its actions is the one executed."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

import sim_env

TEAMS = [("lifting_2_pushing_2", "small_empty", "foraging"), ("rescue_4", "large_empty", "rescue")]


@pytest.mark.parametrize(("team", "layout", "task"), TEAMS)
def test_every_aec_action_is_the_parallel_envs_decision(team, layout, task):
    """The same seeded actions through both views give the same trajectory, step for step: no action is dropped."""
    aec = sim_env.env(team=team, layout=layout, task=task, max_cycles=80)
    parallel = sim_env.parallel_env(team=team, layout=layout, task=task, max_cycles=80)
    rng = np.random.default_rng(0)
    aec.reset(seed=3)
    observations, infos = parallel.reset(seed=3)
    returns = dict.fromkeys(parallel.possible_agents, 0.0)
    selected = []
    for agent in aec.agent_iter():
        observation, reward, terminated, truncated, info = aec.last()
        if terminated or truncated:
            aec.step(None)
            continue
        assert info["ready"] and infos[agent]["ready"], f"{agent} was selected but is not the ready agent"
        np.testing.assert_array_equal(observation, observations[agent])
        assert reward == pytest.approx(returns[agent])  # what it earned since its last turn
        returns[agent] = 0.0
        action = int(rng.integers(aec.action_space(agent).n))
        selected.append(agent)
        aec.step(action)
        observations, rewards, terminations, truncations, infos = parallel.step({agent: action})
        for a, r in rewards.items():
            returns[a] += r
    assert not parallel.agents and len(selected) == 80
    # Asynchronous macro-actions: the turn order is not round robin (some agent decides twice in a row).
    assert any(a == b for a, b in itertools.pairwise(selected))
    aec.close()
    parallel.close()


def test_max_cycles_counts_decisions_in_the_turn_based_view():
    aec = sim_env.env(team="lifting_4", layout="small_empty", max_cycles=6)
    aec.reset(seed=0)
    decisions = 0
    for agent in aec.agent_iter():
        _, _, terminated, truncated, _ = aec.last()
        if terminated or truncated:
            assert truncated and decisions == 6
            aec.step(None)
        else:
            decisions += 1
            aec.step(aec.action_space(agent).sample())
    assert not aec.agents
