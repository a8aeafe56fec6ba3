"""The whole pipeline without hardware: loopback robots in their own physics world, a synthetic overhead camera,
markers, poses, the mirrored env, the policy's actions, the controller, the safety layer and the drivers."""

from __future__ import annotations

import math

import numpy as np
import pytest

import sim_env
from sim_real.errors import RealSetupError, SafetyStopError
from sim_real.loopback import loopback_team
from sim_real.mirror import MirrorEnv
from sim_real.poses import robots_and_objects

EXPERIMENT = "rescue_1-small_empty-base"
SEED = 3


@pytest.fixture()
def config():
    env = sim_env.parallel_env(EXPERIMENT)
    cfg = env.config
    env.close()
    return cfg


def test_every_stage_keeps_its_contract_for_a_few_random_decisions(config):
    team, world = loopback_team(config, seed=SEED)
    env = MirrorEnv(config, team)
    reference = sim_env.parallel_env(EXPERIMENT)
    try:
        observations, infos = env.reset(seed=SEED)
        # camera -> markers -> poses: every robot and object is found, to millimetres.
        frames = team.frames.grab()
        ((image, stamp),) = frames.values()
        assert image.dtype == np.uint8 and image.shape == (800, 1280) and stamp == world.time
        robots, objects = robots_and_objects(team.markers, team.estimator.estimate({"top": image}, stamp))
        assert set(robots) == set(env.possible_agents) and set(objects) == set(world.object_poses())
        for k, pose in objects.items():
            assert math.hypot(pose.x - world.object_poses()[k][0], pose.y - world.object_poses()[k][1]) < 0.003
        # poses -> mirror: the mirror's scene is the loopback world's; the observation is the env's own kind.
        assert env.channel_names() == reference.channel_names()
        rng = np.random.default_rng(0)
        for _ in range(2):
            agent = next(a for a, info in infos.items() if info["ready"])
            for name in env.possible_agents:
                obs = observations[name]
                assert env.observation_space(name).contains(obs)
            mirror_pose = env.sim.robots[0].pose()
            assert math.dist(mirror_pose[:2], world.robot_pose(agent)[:2]) < 0.005
            start_time, commands = world.time, world.drivers[agent].commands
            # mirror -> policy -> controller -> driver: the action is carried out by the loopback robot.
            observations, rewards, terminations, truncations, infos = env.step({agent: int(rng.integers(2 * 96 * 96))})
            assert set(observations) == set(rewards) == set(infos) == set(env.possible_agents)
            assert world.time > start_time and world.drivers[agent].commands > commands
            assert infos[agent]["duration"] == pytest.approx(round((world.time - start_time) * 240), abs=2)
            assert env.controllers[agent].outcome is not None
            assert not any(terminations.values()) and not any(truncations.values())
    finally:
        env.close()
        reference.close()


def test_the_watchdog_stops_the_team_when_the_camera_freezes(config):
    team, world = loopback_team(config, seed=SEED)
    env = MirrorEnv(config, team)
    try:
        _, infos = env.reset(seed=SEED)
        agent = next(a for a, info in infos.items() if info["ready"])
        team.frames.frozen_at = world.time + 0.3
        with pytest.raises(SafetyStopError, match="stale poses"):
            env.step({agent: 48 * 96 + 48 - 40 * 96})  # 40 px ahead: a move that takes longer than the freeze
        world.advance(0.2)  # the stop arrives after the link's latency
        before = world.robot_pose(agent)
        world.advance(0.5)
        assert math.dist(before[:2], world.robot_pose(agent)[:2]) < 0.002
        assert env.safety.tripped is not None
    finally:
        env.close()


def test_a_team_without_a_driver_for_an_agent_is_refused(config):
    team, world = loopback_team(config, seed=SEED)
    team.drivers.clear()
    with pytest.raises(RealSetupError, match=r"no driver for agents \['rescue_0'\]"):
        MirrorEnv(config, team)
    world.close()


def test_the_command_runs_a_trained_run_s_policy_on_the_loopback_team(tmp_path, capsys):
    """``python -m sim_real --run RUN --loopback``: a (barely) trained run's policy through the whole pipeline."""
    from marl_agents.config import train_config
    from marl_agents.trainer import Trainer
    from sim_real.__main__ import main

    run = tmp_path / "run"
    trainer = Trainer(train_config(EXPERIMENT, network="fast", total_decisions=6, warmup_decisions=3, batch_size=2,
                                   buffer_size=8), run, progress=False)  # fmt: skip
    try:
        trainer.train()
    finally:
        trainer.close()
    assert main(["--run", str(run), "--loopback", "--max-steps", "2", "--seed", str(SEED)]) == 0
    assert "episode 0: " in capsys.readouterr().out
    with pytest.raises(SystemExit) as refused:  # neither hardware nor loopback: refused in one line
        main(["--run", str(run)])
    assert refused.value.code == 2
    assert "give exactly one of --config (hardware) and --loopback" in capsys.readouterr().err
