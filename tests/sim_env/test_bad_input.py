"""Bad input raises a clear ValueError or TypeError naming the bad value and the valid ones, and changes nothing."""

from __future__ import annotations

import numpy as np
import pytest

import sim_env
from sim_env.errors import SimEnvError


@pytest.fixture
def env():
    e = sim_env.parallel_env(team="lifting_1_pushing_1", layout="small_empty")
    e.reset(seed=0)
    yield e
    e.close()


def snapshot(env):
    sim = env.sim
    return (sim.ticks, sim.decisions, sim.ready.name if sim.ready else None,
            [r.pose() for r in sim.robots], sim.objects.poses().round(9).tolist())  # fmt: skip


@pytest.mark.parametrize(
    ("action", "error", "message"),
    [
        (2 * 96 * 96, ValueError, "out of range"),
        (-1, ValueError, "out of range"),
        (1.5, TypeError, "integer"),
        ("12", TypeError, "integer"),
        (None, TypeError, "integer"),
        (True, TypeError, "integer"),
        (np.array([1, 2]), TypeError, "integer"),
    ],
)
def test_bad_actions_raise_and_change_nothing(env, action, error, message):
    before = snapshot(env)
    with pytest.raises(error, match=message):
        env.step({"lifting_0": action})
    assert snapshot(env) == before


def test_out_of_range_for_a_pushing_robot_names_the_range(env):
    env.step({"lifting_0": 0})
    with pytest.raises(ValueError, match=r"0\.\.9215"):
        env.step({"pushing_0": 96 * 96})


def test_a_busy_agents_bad_action_is_still_rejected(env):
    with pytest.raises(ValueError, match="out of range"):
        env.step({"lifting_0": 0, "pushing_0": 10**9})


def test_numpy_integers_are_accepted(env):
    env.step({"lifting_0": np.int64(5)})
    env.step({"pushing_0": np.array(7)})


def test_unknown_agent(env):
    before = snapshot(env)
    with pytest.raises(ValueError, match="unknown agent 'lifting_7'.*lifting_0, pushing_0"):
        env.step({"lifting_7": 0})
    assert snapshot(env) == before


def test_missing_action_for_the_ready_agent(env):
    with pytest.raises(ValueError, match="'lifting_0' is ready"):
        env.step({})


def test_actions_must_be_a_dict(env):
    with pytest.raises(TypeError, match="dict"):
        env.step([0])


def test_step_after_the_episode_ended():
    e = sim_env.parallel_env(team="lifting_1", max_cycles=1)
    e.reset(seed=0)
    e.step({"lifting_0": 0})
    with pytest.raises(ValueError, match="reset"):
        e.step({"lifting_0": 0})


def test_step_before_reset():
    e = sim_env.parallel_env(team="lifting_1")
    with pytest.raises(ValueError, match="reset"):
        e.step({"lifting_0": 0})


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        (
            {"layout": "small_maze"},
            r"unknown layout 'small_maze' \(did you mean 'small_empty' or 'small_divider'\?\); valid layouts",
        ),
        ({"team": "lifting_2_flying_2"}, "unknown robot type 'flying'.*lifting, pushing, rescue, throwing"),
        ({"task": "sorting"}, "unknown task 'sorting'.*foraging, rescue"),
        ({"intention": "telepathy"}, "unknown intention 'telepathy'"),
        ({"colour": "red"}, "unknown keyword argument 'colour'.*layout"),
        ({"team": "lifting_0"}, "count 0"),
        ({"team": "lifting_x"}, "not a positive integer"),
        ({"team": "lifting_1_pushing_1_throwing_1_lifting_1"}, "twice"),
        ({"team": "lifting_1_pushing_1_throwing_1_rescue_1_lifting_1"}, "at most 4"),
        ({"team": "rescue_4"}, "rescue task"),
        ({"team": "lifting_4", "task": "rescue"}, "rescue robots only"),
        ({"max_cycles": 0}, "max_cycles"),
        ({"inactivity_cutoff_per_robot": 2.5}, "inactivity_cutoff_per_robot"),
        ({"rewards": {"sucess": 2.0}}, "unknown reward term 'sucess'"),
        ({"partial_observations": "yes"}, "bool"),
    ],
)
def test_bad_configuration(kwargs, message):
    with pytest.raises((ValueError, TypeError), match=message) as info:
        sim_env.parallel_env(**kwargs)
    assert isinstance(info.value, SimEnvError | TypeError)


def test_unknown_experiment_lists_valid_names():
    with pytest.raises(ValueError, match="lifting_4-small_empty-base"):
        sim_env.parallel_env("lifting_4-small_kitchen-base")


def test_unknown_render_mode():
    with pytest.raises(ValueError, match="rgb_array"):
        sim_env.parallel_env(team="lifting_1", render_mode="ansi")


def test_unknown_agent_for_spaces():
    e = sim_env.parallel_env(team="lifting_1")
    with pytest.raises(ValueError, match="unknown agent"):
        e.action_space("pushing_0")
