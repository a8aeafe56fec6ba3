"""Env configuration and call arguments: refused at construction (before PyBullet is touched), named, never clamped."""

from __future__ import annotations

import gc
import math
import tracemalloc
import warnings

import numpy as np
import pytest

import sim_env
import sim_env.simulation.loop
from sim_env.errors import (
    IgnoredOptionsWarning,
    InvalidArgumentError,
    InvalidConfigError,
    ResetNeededError,
    SimEnvError,
    UnknownNameError,
)
from sim_env.tasks.rewards import RewardWeights
from sim_env.world.physics import hull_vertices

EXPERIMENT = "rescue_1-small_empty-base"


@pytest.fixture
def no_physics(monkeypatch):
    """Fail the test if anything creates a PyBullet world: refused configs must not get that far."""
    created = []

    class Refused:
        def __init__(self, *args, **kwargs):
            created.append(args)
            raise AssertionError("a PyBullet world was created for a configuration that must be refused")

    monkeypatch.setattr(sim_env.simulation.loop, "World", Refused)
    yield created
    assert not created


@pytest.mark.parametrize("weight", [math.nan, math.inf, -math.inf, "1.0", None, True])
def test_reward_weights_must_be_finite_numbers(no_physics, weight):
    with pytest.raises(
        InvalidConfigError, match=f"reward weight obstacle_collision must be a finite number.*{weight!r}"
    ):
        sim_env.parallel_env(EXPERIMENT, rewards={"obstacle_collision": weight})
    with pytest.raises(InvalidConfigError, match="obstacle_collision"):
        RewardWeights(obstacle_collision=weight)


def test_integer_reward_weights_become_floats():
    weights = RewardWeights(success=2)
    assert weights.success == 2.0 and isinstance(weights.success, float)


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("pixels_per_metre", 0, "pixels_per_metre must be an integer >= 16, got 0"),
        ("pixels_per_metre", -96, "pixels_per_metre must be an integer >= 16, got -96"),
        ("pixels_per_metre", "96", "pixels_per_metre must be an integer >= 16, got '96'"),
        ("pixels_per_metre", None, "pixels_per_metre must be an integer >= 16, got None"),
        ("pixels_per_metre", 95.5, "pixels_per_metre must be an integer >= 16, got 95.5"),
        ("action_map_size", 0, "action_map_size must be an integer >= 8, got 0"),
        ("action_map_size", 97.0, "action_map_size must be an integer >= 8, got 97.0"),
        ("action_map_size", 95, "action_map_size must be even, got 95"),
        ("action_map_size", True, "action_map_size must be an integer"),
    ],
)
def test_raster_sizes_are_checked_before_any_client_exists(no_physics, key, value, message):
    with pytest.raises(InvalidConfigError, match=message.replace(".", r"\.")):
        sim_env.parallel_env(EXPERIMENT, **{key: value})


def test_env_config_validates_without_building_anything(no_physics):
    config = sim_env.env_config(EXPERIMENT, max_cycles=10)
    assert config.max_cycles == 10 and config.layout == "small_empty"
    with pytest.raises(UnknownNameError, match=r"did you mean 'small_empty'\?"):
        sim_env.env_config(EXPERIMENT, layout="small_emtpy")


def test_unknown_names_get_the_closest_valid_ones():
    with pytest.raises(UnknownNameError, match=r"unknown experiment 'rescue_1-small_emtpy-base' \(did you mean "
                                               r"'rescue_1-small_empty-base'") as long_list:  # fmt: skip
        sim_env.parallel_env("rescue_1-small_emtpy-base")
    # 91 names would bury the hint: the message points at the function that lists them instead.
    assert str(long_list.value).endswith("; 91 valid experiments are listed by sim_env.experiments()")
    with pytest.raises(UnknownNameError, match=r"did you mean 'throwing'\?") as info:
        sim_env.parallel_env(team="throwng_2")
    assert info.value.suggestions == ["throwing"]
    with pytest.raises(UnknownNameError) as far:
        sim_env.parallel_env(layout="zzz")
    assert far.value.suggestions == [] and "did you mean" not in str(far.value)


@pytest.fixture(scope="module")
def env():
    e = sim_env.parallel_env(EXPERIMENT)
    yield e
    e.close()


@pytest.mark.parametrize("seed", [True, np.bool_(False), -1, "3", 2.0, np.array(3), [1, 2]])
def test_reset_refuses_seeds_that_are_not_non_negative_integers(env, seed):
    with pytest.raises(InvalidArgumentError, match="reset seed must be a non-negative integer or None"):
        env.reset(seed=seed)


def test_reset_accepts_numpy_integer_seeds_as_the_same_episode(env):
    first, _ = env.reset(seed=np.int64(7))
    again, _ = env.reset(seed=7)
    for agent in first:
        np.testing.assert_array_equal(first[agent], again[agent])


@pytest.mark.parametrize("options", [["x"], "x", 3])
def test_reset_refuses_options_that_are_not_a_mapping(env, options):
    with pytest.raises(InvalidArgumentError, match="reset options must be a mapping or None"):
        env.reset(seed=0, options=options)


def test_reset_warns_about_the_options_it_ignores(env):
    with pytest.warns(IgnoredOptionsWarning, match=r"reset ignores the options \['layout'\]: this env takes none"):
        env.reset(seed=0, options={"layout": "large_empty"})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env.reset(seed=0, options={})
        env.reset(seed=0, options=None)


@pytest.mark.parametrize("render_mode", [None, "rgb_array"])
def test_state_and_render_before_the_first_reset_say_so(render_mode):
    e = sim_env.parallel_env(EXPERIMENT, render_mode=render_mode)
    try:
        with pytest.raises(ResetNeededError, match=r"state\(\) needs an episode: call reset\(\) first"):
            e.state()
        if render_mode is not None:
            with pytest.raises(ResetNeededError, match=r"render\(\) needs an episode"):
                e.render()
        e.reset(seed=0)
        assert e.state().ndim == 3
    finally:
        e.close()


def test_invalid_argument_errors_are_value_and_type_errors():
    assert issubclass(InvalidArgumentError, ValueError) and issubclass(InvalidArgumentError, TypeError)
    assert issubclass(InvalidArgumentError, SimEnvError)


def test_corner_hulls_are_built_once_per_triangle():
    triangle = ((0.0, 0.0), (0.1, 0.0), (0.0, 0.1))
    assert hull_vertices(triangle) is hull_vertices(tuple(map(tuple, triangle)))


def test_resets_of_a_room_with_rounded_corners_do_not_leak():
    e = sim_env.parallel_env("lifting_4-large_doors-base")
    tracemalloc.start()  # before the first resets: what they allocate and a later reset frees must be traced
    try:
        for seed in range(3):  # caches, pools and lazily built tables settle first
            e.reset(seed=seed)
        gc.collect()
        before = tracemalloc.take_snapshot()
        resets = 20
        for seed in range(resets):
            e.reset(seed=seed % 3)
        gc.collect()
        grown = sum(stat.size_diff for stat in tracemalloc.take_snapshot().compare_to(before, "filename"))
    finally:
        tracemalloc.stop()
        e.close()
    # The vertex tuples pybullet kept were about 14 KB per reset of this room (measured 13.9 KB; 0.2 KB without).
    assert grown / resets < 2048, f"{grown / resets:.0f} bytes per reset"


WRONG_TYPES = [({"team": 5}, "team must be a string"), ({"history": "yes"}, "history must be a bool"),
               ({"rewards": 3}, "rewards must be a RewardWeights")]  # fmt: skip


@pytest.mark.parametrize(("kwargs", "message"), WRONG_TYPES)
def test_wrong_config_types_raise_the_package_s_type_error(kwargs, message):
    with pytest.raises(sim_env.ConfigTypeError, match=message) as caught:
        sim_env.env_config(**kwargs)
    assert isinstance(caught.value, sim_env.SimEnvError) and isinstance(caught.value, TypeError)
