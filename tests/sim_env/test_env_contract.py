"""The env contract of DESIGN §2: agents, spaces, one decision per step, reward delivery, infos, state, renders."""

from __future__ import annotations

import numpy as np
import pytest

import sim_env
import sim_env.actions
from sim_env.infos import info_keys, intention_path, reward_terms, team_stats
from sim_env.testing import random_actions

INFO_KEYS = set(info_keys())


def _layout_of(value):
    """What a batching tool sees of an info value: its type, and an array's dtype and shape."""
    return (type(value), value.dtype, value.shape) if isinstance(value, np.ndarray) else type(value)


@pytest.fixture
def env():
    e = sim_env.parallel_env(team="lifting_2_pushing_2", layout="large_empty")
    yield e
    e.close()


def test_agent_names_and_spaces(env):
    assert env.possible_agents == ["lifting_0", "lifting_1", "pushing_0", "pushing_1"]
    assert env.action_space("lifting_0").n == 2 * 96 * 96
    assert env.action_space("pushing_1").n == 96 * 96
    assert env.observation_space("lifting_0").shape == (4, 96, 96)
    assert env.action_space("lifting_0") is env.action_space("lifting_0")
    assert env.observation_space("pushing_0") is env.observation_space("pushing_0")
    assert env.channel_names("lifting_0") == ("overhead", "agents", "receptacle_distance", "agent_distance")


def test_reset_readies_exactly_one_agent_and_the_team_decides_in_zero_tick_steps(env):
    obs, infos = env.reset(seed=3)
    assert [a for a in env.agents if infos[a]["ready"]] == ["lifting_0"]
    assert set(infos["lifting_0"]) == INFO_KEYS
    rng = np.random.default_rng(0)
    order = []
    for _ in range(3):
        ready = next(a for a in env.agents if infos[a]["ready"])
        order.append(ready)
        obs, rew, term, trunc, infos = env.step(random_actions(env, rng))
        assert team_stats(infos[ready])["simulated_ticks"] == 0
    assert order == ["lifting_0", "lifting_1", "pushing_0"]


def test_every_step_has_every_live_agent_and_at_most_one_ready(env):
    _, first = env.reset(seed=1)
    layout = {k: _layout_of(v) for k, v in first["lifting_0"].items()}
    rng = np.random.default_rng(1)
    for _ in range(60):
        agents = list(env.agents)
        obs, rew, term, trunc, infos = env.step(random_actions(env, rng))
        for d in (obs, rew, term, trunc, infos):
            assert set(d) == set(agents)
        assert sum(infos[a]["ready"] for a in agents) <= 1
        for a in agents:
            assert set(infos[a]) == INFO_KEYS
            assert {k: _layout_of(v) for k, v in infos[a].items()} == layout  # fixed types and shapes: batchable
            assert infos[a]["intention"].shape == (64, 2) and infos[a]["intention"].dtype == np.float32
            assert not infos[a]["intention"][infos[a]["intention_length"] :].any()  # zero padding
        if not env.agents:
            break


def test_rewards_are_delivered_only_when_ready(env):
    env.reset(seed=2)
    rng = np.random.default_rng(2)
    for _ in range(80):
        obs, rew, term, trunc, infos = env.step(random_actions(env, rng))
        done = not env.agents
        for a, r in rew.items():
            if not (infos[a]["ready"] or done):
                assert r == 0.0
            assert r == pytest.approx(sum(reward_terms(infos[a]).values()))
        if done:
            break


def test_summed_rewards_equal_the_agents_totals(env):
    env.reset(seed=4)
    rng = np.random.default_rng(4)
    totals = dict.fromkeys(env.agents, 0.0)
    for _ in range(100):
        obs, rew, term, trunc, infos = env.step(random_actions(env, rng))
        for a, r in rew.items():
            totals[a] += r
        if not env.agents:
            break
    for a, total in totals.items():
        assert total == pytest.approx(env.sim.robots[env.possible_agents.index(a)].stats["reward"])


def test_busy_agents_keep_their_last_observation_and_observations_share_no_memory(env):
    obs, infos = env.reset(seed=5)
    rng = np.random.default_rng(5)
    previous = obs
    for _ in range(30):
        obs, rew, term, trunc, infos = env.step(random_actions(env, rng))
        if not env.agents:
            break
        for a in env.agents:
            assert not np.shares_memory(obs[a], previous[a])
            assert np.all(np.isfinite(obs[a]))
            assert env.observation_space(a).contains(obs[a])
            if not infos[a]["ready"]:
                np.testing.assert_array_equal(obs[a], previous[a])
        arrays = list(obs.values())
        assert not any(np.shares_memory(x, y) for i, x in enumerate(arrays) for y in arrays[i + 1 :])
        previous = obs


def test_duration_counts_ticks_since_the_agents_decision(env):
    env.reset(seed=6)
    rng = np.random.default_rng(6)
    last_ticks = dict.fromkeys(env.agents, 0)
    for _ in range(40):
        ready_before = env.sim.ready.name
        last_ticks[ready_before] = env.sim.ticks
        obs, rew, term, trunc, infos = env.step(random_actions(env, rng))
        if not env.agents:
            break
        ticks = team_stats(infos[ready_before])["simulated_ticks"]
        for a in env.agents:
            assert infos[a]["duration"] == ticks - last_ticks[a]


def test_intention_is_the_broadcast_path_ending_at_the_selected_point(env):
    env.reset(seed=7)
    ready = env.sim.ready
    obs, rew, term, trunc, infos = env.step({ready.name: 2 * 96 + 60})  # a point ahead and to the right
    valid = intention_path(infos[ready.name])
    assert len(valid) >= 2
    np.testing.assert_allclose(valid[0], ready.intention[0], atol=1e-6)
    np.testing.assert_allclose(valid[-1], ready.plan.target, atol=1e-5)


def test_state_and_rgb_frame(env):
    env.reset(seed=8)
    state = env.state()
    assert state.shape[0] == 2 and state.dtype == np.float32
    assert set(np.unique(state[0])) <= {0.125, 0.25, 0.375, 0.5, 0.625, 0.75}
    frame = sim_env.parallel_env(team="lifting_1", render_mode="rgb_array")
    frame.reset(seed=0)
    image = frame.render()
    assert image.dtype == np.uint8 and image.ndim == 3 and image.shape[2] == 3


def test_human_render_mode_constructs_on_a_headless_machine():
    e = sim_env.parallel_env(team="lifting_1", render_mode="human")
    e.reset(seed=0)
    e.close()


def test_several_envs_live_in_one_process():
    a = sim_env.parallel_env(team="lifting_1")
    b = sim_env.parallel_env(team="pushing_1", layout="large_empty")
    a.reset(seed=0)
    b.reset(seed=0)
    assert a.sim.world.client != b.sim.world.client
    assert len(a.sim.objects) == 10 and len(b.sim.objects) == 20


def test_inactivity_cutoff_truncates():
    e = sim_env.parallel_env(team="lifting_1", layout="small_empty", inactivity_cutoff_per_robot=3)
    obs, infos = e.reset(seed=0)
    robot = e.sim.robots[0]
    for _ in range(3):
        obs, rew, term, trunc, infos = e.step({"lifting_0": 48 * 96 + 48})  # stay (no object removed)
    assert trunc["lifting_0"] and not term["lifting_0"]
    assert e.agents == []
    assert robot.state.value == "idle"


def test_all_objects_removed_terminates():
    e = sim_env.parallel_env(team="rescue_1", task="rescue", layout="small_empty")
    e.reset(seed=0)
    sim = e.sim
    for k in range(1, len(sim.objects)):
        sim.objects.remove(k)
    robot = sim.robots[0]
    robot.teleport((0.0, 0.0), 0.0)
    sim.place_object(0, (0.15, 0.0))
    for _ in range(10):
        sim.world.step()
    obs, rew, term, trunc, infos = e.step({"rescue_0": sim_env.actions.action_for_target(robot.pose(), (0.15, 0.0), 1)})
    assert term["rescue_0"] and not trunc["rescue_0"]
    assert rew["rescue_0"] == 1.0


def test_objects_on_top_of_an_obstacle_are_respawned_on_the_floor():
    e = sim_env.parallel_env(team="lifting_1", layout="small_divider")
    e.reset(seed=0)
    sim = e.sim
    divider = sim.layout.dividers[0]
    sim.world.teleport(sim.objects.ids[0], (divider.center[0], divider.center[1], 0.1 + 0.022))
    sim.world.step()
    e.step({"lifting_0": 48 * 96 + 48})
    x, y, z = sim.objects.poses([0])[0, :3]
    assert z < 0.03
    assert sim.is_available(0)
    assert abs(x - divider.center[0]) > 0.02 or abs(y - divider.center[1]) > 0.09


def test_placement_that_cannot_succeed_raises_a_named_error():
    e = sim_env.parallel_env(team="lifting_8_pushing_8_throwing_8", layout="small_divider")
    with pytest.raises(sim_env.PlacementError, match="after 1000 attempts"):
        e.reset(seed=0)


@pytest.mark.slow
def test_memory_stays_flat_over_many_resets():
    import resource

    e = sim_env.parallel_env(team="lifting_2_throwing_2", layout="large_doors")
    rng = np.random.default_rng(0)

    def cycle(n):
        for _ in range(n):
            e.reset()
            for _ in range(3):
                e.step(random_actions(e, rng))

    e.reset(seed=0)
    cycle(100)
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    cycle(1000)
    after = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    assert (after - before) / 1024 < 20, f"peak RSS grew by {(after - before) / 1024:.1f} MiB over 1000 resets"


def test_a_copied_env_is_a_fresh_env_with_its_own_physics():
    import copy
    import pickle

    original = sim_env.parallel_env(team="lifting_1", layout="small_empty")
    clone = pickle.loads(pickle.dumps(original))
    deep = copy.deepcopy(original)
    assert clone.config == original.config and deep.config == original.config
    assert len({original.sim.world.client, clone.sim.world.client, deep.sim.world.client}) == 3
    obs_a, _ = original.reset(seed=4)
    obs_b, _ = clone.reset(seed=4)
    np.testing.assert_array_equal(obs_a["lifting_0"], obs_b["lifting_0"])
    original.step({"lifting_0": 5000})  # the copy's physics does not move with the original's
    again, _ = clone.reset(seed=4)
    np.testing.assert_array_equal(again["lifting_0"], obs_a["lifting_0"])
    with pytest.raises(pickle.PicklingError, match="running episode"):
        pickle.dumps(original)
    for e in (original, clone, deep):
        e.close()
