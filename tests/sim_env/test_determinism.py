"""Same seed and actions: identical rollouts; different seeds: different layouts and placements."""

from __future__ import annotations

import numpy as np

import sim_env
from sim_env.testing import random_actions


def rollout(seed: int, steps: int, team="lifting_2_throwing_2", layout="large_doors"):
    env = sim_env.parallel_env(team=team, layout=layout)
    obs, infos = env.reset(seed=seed)
    rng = np.random.default_rng(123)
    trace = [(obs, None, infos)]
    for _ in range(steps):
        if not env.agents:
            obs, infos = env.reset()
            trace.append((obs, None, infos))
            continue
        obs, rew, term, trunc, infos = env.step(random_actions(env, rng))
        trace.append((obs, rew, infos))
    layout_offsets = dict(env.sim.layout.offsets)
    env.close()
    return trace, layout_offsets


def assert_same(a, b):
    assert len(a) == len(b)
    for (oa, ra, ia), (ob, rb, ib) in zip(a, b, strict=True):
        assert oa.keys() == ob.keys()
        for k in oa:
            np.testing.assert_array_equal(oa[k], ob[k])
        assert ra == rb
        for k in ia:
            np.testing.assert_array_equal(ia[k]["intention"], ib[k]["intention"])
            assert {x: v for x, v in ia[k].items() if x != "intention"} == {
                x: v for x, v in ib[k].items() if x != "intention"
            }


def test_same_seed_same_actions_identical_rollout():
    a, _ = rollout(11, 300)
    b, _ = rollout(11, 300)
    assert_same(a, b)


def test_different_seeds_differ():
    a, offsets_a = rollout(1, 0)
    b, offsets_b = rollout(2, 0)
    assert offsets_a != offsets_b
    assert not np.array_equal(a[0][0]["lifting_0"], b[0][0]["lifting_0"])


def test_successive_resets_without_a_seed_draw_new_layouts_reproducibly():
    def offsets(seed):
        env = sim_env.parallel_env(team="lifting_1", layout="small_divider")
        env.reset(seed=seed)
        out = [env.sim.layout.offsets["x_off"]]
        for _ in range(3):
            env.reset()
            out.append(env.sim.layout.offsets["x_off"])
        return out

    first, second = offsets(5), offsets(5)
    assert first == second
    assert len(set(first)) == 4
