"""PettingZoo's conformance tests on every layout, on homogeneous and heterogeneous teams and on both tasks."""

from __future__ import annotations

import functools
import types

import pettingzoo
import pytest
from pettingzoo.test import (
    api_test,
    max_cycles_test,
    parallel_api_test,
    parallel_seed_test,
    render_test,
    seed_test,
)
from pettingzoo.utils.conversions import parallel_to_aec

import sim_env

LAYOUTS = sim_env.LAYOUTS.names()
TEAMS = [("lifting_4", "foraging"), ("pushing_4", "foraging"), ("lifting_2_throwing_2", "foraging"),
         ("lifting_2_pushing_2", "foraging"), ("rescue_4", "rescue")]  # fmt: skip
CASES = [pytest.param(layout, team, task, id=f"{team}-{layout}") for layout in LAYOUTS for team, task in TEAMS]
CYCLES = 25
# The API tests call reset(seed=0, options={"options": 1}) to check that reset takes options; the env says it ignores
# them (sim_env.IgnoredOptionsWarning), which is expected here.
pytestmark = pytest.mark.filterwarnings("ignore::sim_env.IgnoredOptionsWarning")


@pytest.mark.parametrize(("layout", "team", "task"), CASES)
def test_parallel_api(layout, team, task):
    env = sim_env.parallel_env(team=team, layout=layout, task=task)
    parallel_api_test(env, num_cycles=CYCLES)
    env.close()


@pytest.mark.parametrize(("layout", "team", "task"), CASES)
def test_aec_api(layout, team, task):
    aec = sim_env.env(team=team, layout=layout, task=task)
    assert isinstance(aec, sim_env.TurnBasedAECEnv)
    api_test(aec, num_cycles=CYCLES)
    aec.close()


@pytest.mark.parametrize(("layout", "team", "task"), CASES)
def test_render(layout, team, task):
    render_test(functools.partial(sim_env.env, team=team, layout=layout, task=task))


@pytest.mark.parametrize(("layout", "team", "task"), CASES)
def test_max_cycles(layout, team, task):
    # PettingZoo's max_cycles_test counts rounds in which every agent acts once, which is what parallel_to_aec makes
    # of the parallel env (one parallel step per round); the turn-based view counts decisions (test below).
    parallel = functools.partial(sim_env.parallel_env, team=team, layout=layout, task=task)
    module = types.SimpleNamespace(parallel_env=parallel, env=lambda **kw: parallel_to_aec(parallel(**kw)))
    max_cycles_test(module)


def test_single_robot_team_passes_the_parallel_api():
    parallel_api_test(sim_env.parallel_env(team="lifting_1", layout="small_empty"), num_cycles=CYCLES)


@pytest.mark.skipif(not hasattr(pettingzoo, "register"), reason="PettingZoo has a registry from 1.27")
def test_registered_ids_make_envs():
    env = pettingzoo.make("parallel", "sim_env/Foraging-v2", team="pushing_4", layout="small_empty")
    assert env.possible_agents == ["pushing_0", "pushing_1", "pushing_2", "pushing_3"]
    rescue = pettingzoo.make("parallel", "sim_env/Rescue-v2", layout="large_empty")
    assert rescue.possible_agents[0] == "rescue_0"
    assert rescue.channel_names() == ("overhead", "agents", "agent_distance")


def test_experiment_names_construct():
    env = sim_env.parallel_env("lifting_2_throwing_2-large_doors-base")
    assert env.possible_agents == ["lifting_0", "lifting_1", "throwing_0", "throwing_1"]
    assert env.config.layout == "large_doors"
    assert len(sim_env.experiment_names()) == 91
    assert sim_env.experiments() == sim_env.experiment_names()


@pytest.mark.parametrize("layout", ["small_divider", "large_rooms"])
def test_parallel_api_with_camera_observations(layout):
    env = sim_env.parallel_env("lifting_2_throwing_2-large_empty-ours", layout=layout, partial_observations=True)
    parallel_api_test(env, num_cycles=10)


@pytest.mark.parametrize("layout", LAYOUTS)
def test_state_lies_in_the_state_space_defined_before_reset(layout):
    env = sim_env.parallel_env(team="lifting_2_pushing_2", layout=layout)
    space = env.state_space  # defined at construction, for centralised critics built before the first reset
    assert sim_env.env(team="lifting_2_pushing_2", layout=layout).state_space == space
    env.reset(seed=0)
    for _ in range(5):
        assert space.contains(env.state())
        env.step({a: env.action_space(a).sample() for a in env.agents})  # only the ready agent's action is used
    env.close()


@pytest.mark.parametrize(("layout", "team", "task"), CASES)
def test_parallel_seed(layout, team, task):
    # Infos compare equal between two seeded runs (zero-padded intentions; NaN padding never equals itself).
    parallel_seed_test(functools.partial(sim_env.parallel_env, team=team, layout=layout, task=task), num_cycles=10)


@pytest.mark.parametrize(("team", "task"), TEAMS)
def test_aec_seed(team, task):
    seed_test(functools.partial(sim_env.env, team=team, layout="small_divider", task=task), num_cycles=10)


def test_agent_type_names_each_agents_robot_type_and_refuses_strangers():
    env = sim_env.parallel_env(team="lifting_2_pushing_1", layout="small_empty")
    try:
        assert [env.agent_type(a) for a in env.possible_agents] == ["lifting", "lifting", "pushing"]
        with pytest.raises(sim_env.InvalidActionError, match="unknown agent 'flying_0'"):
            env.agent_type("flying_0")
    finally:
        env.close()
