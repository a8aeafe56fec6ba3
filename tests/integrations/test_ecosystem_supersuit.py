"""SuperSuit vector envs: every slot steps in lock-step, only the slots that acted give macro-transitions."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("supersuit")

from sim_env.integrations.supersuit import vector_env

SENTINEL = 7  # what every busy slot "does": the env ignores it, so no transition may carry it


def _run(venv, steps, rng):
    collected, decisions = [], 0
    for _ in range(steps):
        actions = np.full(venv.num_envs, SENTINEL)
        ready = np.flatnonzero(venv.ready)
        actions[ready] = rng.integers(SENTINEL + 1, venv.action_counts[ready])
        decisions += len(ready)
        venv.step(actions)
        collected.append(venv.transitions)
    return collected, decisions


def test_only_slots_that_acted_give_transitions():
    venv = vector_env(team="rescue_4", layout="small_empty", task="rescue", num_envs=2)
    assert venv.num_envs == 8
    venv.reset(seed=0)
    assert venv.ready.sum() == 2  # one ready agent per env copy
    collected, decisions = _run(venv, 30, np.random.default_rng(0))
    actions = [a for c in collected for a in c.action]
    # Training on every slot's step would see 8 x 30 actions, most of them the ignored sentinel.
    assert SENTINEL not in actions
    assert len(actions) == decisions - len(venv._stitcher.open_slots)
    assert all(d > 0 for c in collected for d in c.duration)  # a macro-action takes ticks
    venv.close()


def test_env_copies_have_their_own_physics():
    venv = vector_env(team="lifting_1", layout="small_empty", num_envs=2)
    observations, _ = venv.reset(seed=0)  # SuperSuit seeds the copies 0 and 1: different rooms
    assert not np.array_equal(observations[0], observations[1])
    venv.step(np.array([5000, 5000]))
    venv.close()


def test_mixed_teams_are_padded_and_record_the_executed_action():
    venv = vector_env(team="lifting_2_pushing_2", layout="small_empty", num_envs=1)
    assert venv.action_space.n == 2 * 96 * 96
    assert venv.action_counts.tolist() == [18432, 18432, 9216, 9216]
    venv.reset(seed=1)
    seen_pushing = False
    for _ in range(12):
        actions = np.full(4, venv.action_space.n - 1)  # beyond a pushing robot's space: SuperSuit executes 0
        seen_pushing |= bool(venv.ready[2:].any())
        venv.step(actions)
        for slot, action in zip(venv.transitions.slot, venv.transitions.action, strict=True):
            assert action == (0 if slot >= 2 else venv.action_space.n - 1)
    assert seen_pushing
    venv.close()


def test_the_episode_end_closes_every_open_transition_with_its_final_info():
    venv = vector_env(team="rescue_4", layout="small_empty", task="rescue", num_envs=1, max_cycles=6)
    venv.reset(seed=2)
    collected, _ = _run(venv, 6, np.random.default_rng(1))
    last = collected[-1]
    assert len(last) >= 1 and all(last.truncated) and all(last.terminated)  # cut, not bootstrapped (the paper)
    assert all(d > 0 for d in last.duration)  # from the final infos, not the next episode's reset infos
    assert venv._stitcher.open_slots == ()
    venv.close()
