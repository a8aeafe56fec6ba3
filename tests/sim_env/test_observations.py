"""Observation channels for every variant of the paper, intention maps inside the env, and pictures."""

from __future__ import annotations

import numpy as np
import pytest

import sim_env
from sim_env.rendering import observation_image
from sim_env.testing import random_actions

# docs/behaviour.md#observation-channels (the predicted variants add the network's prediction in the learner)
EXPECTED_CHANNELS = {
    "base": 4, "ours": 5, "binary": 5, "line": 5, "circle": 5, "history": 5, "spatial": 7, "nonspatial": 10,
    "predicted": 4, "predicted_with_history": 5,
}  # fmt: skip


@pytest.mark.parametrize("variant", sorted(EXPECTED_CHANNELS))
def test_channel_counts_and_names_per_variant(variant):
    env = sim_env.parallel_env(f"lifting_4-small_empty-{variant}")
    names = env.channel_names()
    assert len(names) == EXPECTED_CHANNELS[variant] == env.observation_space("lifting_0").shape[0]
    assert names[:4] == ("overhead", "agents", "receptacle_distance", "agent_distance")
    assert len(set(names)) == len(names)


def test_rescue_has_no_receptacle_channel():
    assert sim_env.parallel_env("rescue_4-large_empty-base").channel_names() == ("overhead", "agents", "agent_distance")
    assert sim_env.parallel_env("rescue_4-large_empty-ours").channel_names()[-1] == "intention"


@pytest.mark.parametrize("name", sim_env.experiments())
def test_every_experiment_constructs_and_steps(name):
    env = sim_env.parallel_env(name)
    obs, infos = env.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(3):
        obs, rewards, terminations, truncations, infos = env.step(random_actions(env, rng))
    for agent, o in obs.items():
        assert env.observation_space(agent).contains(o)
        assert np.all(np.isfinite(o))
        if "predicted" in name:
            target = infos[agent]["intention_target"]
            assert target.shape == (96, 96) and target.min() >= 0.0 and target.max() <= 1.0
    env.close()


def test_first_decider_sees_no_intentions_and_the_next_sees_its_path():
    env = sim_env.parallel_env("lifting_4-large_empty-ours")
    obs, infos = env.reset(seed=2)
    intention = env.channel_names().index("intention")
    assert not obs["lifting_0"][intention].any()  # everyone is idle at the start
    obs, *_ = env.step({"lifting_0": 10 * 96 + 48})  # a point 0.38 m straight ahead
    assert env.sim.ready.name == "lifting_1"
    seen = obs["lifting_1"][intention]
    assert seen.max() == pytest.approx(1.0)  # 1 at the sender's position
    assert 0.5 < seen[seen > 0].min() < 0.75  # ... falling along its 0.38 m path
    assert not obs["lifting_0"][intention].any()  # the busy agent keeps its last observation


def test_predicted_target_is_the_ramp_map_the_observation_lacks():
    ours = sim_env.parallel_env("lifting_4-small_divider-ours")
    predicted = sim_env.parallel_env("lifting_4-small_divider-predicted")
    obs_a, _ = ours.reset(seed=3)
    obs_b, infos_b = predicted.reset(seed=3)
    rng_a, rng_b = np.random.default_rng(3), np.random.default_rng(3)
    for _ in range(12):
        obs_a, *_ = ours.step(random_actions(ours, rng_a))
        obs_b, *_, infos_b = predicted.step(random_actions(predicted, rng_b))
    for agent in ours.agents:
        np.testing.assert_array_equal(obs_a[agent][:4], obs_b[agent])
        np.testing.assert_array_equal(obs_a[agent][4], infos_b[agent]["intention_target"])


def test_nonspatial_channels_are_constant_and_may_be_negative():
    env = sim_env.parallel_env("lifting_4-large_empty-nonspatial")
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(4):
        obs, *_ = env.step(random_actions(env, rng))
    ready = env.sim.ready.name
    extra = obs[ready][4:]
    assert np.all(extra == extra[:, :1, :1])
    assert env.observation_space(ready).low[4].min() == -1.0


def test_observation_picture_has_a_labelled_tile_per_channel():
    env = sim_env.parallel_env("lifting_4-small_empty-spatial")
    obs, _ = env.reset(seed=0)
    image = observation_image(obs["lifting_0"], env.channel_names(), scale=2, columns=4)
    assert image.dtype == np.uint8 and image.shape[2] == 3
    assert image.shape[1] == 4 * 96 * 2 and image.shape[0] == 2 * (96 * 2 + 22)
    with pytest.raises(ValueError, match="channel names"):
        observation_image(obs["lifting_0"], ("overhead",))
