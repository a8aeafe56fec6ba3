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
# The trained-policy test: decisions per pipeline episode, its seed, and the fewest people its policy must rescue.
# Measured on an AMD EPYC (znver1) with the README demo's run: trained 10 on seed 4 (5 on seed 3), random 1 (0).
DECISIONS, PIPELINE_SEED, MIN_GATHERED = 30, 4, 3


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


@pytest.mark.slow  # about 40 s of CPU: torch, a 9-decision training run and two decisions through the pipeline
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


def _through_the_pipeline(config, act, seed: int, decisions: int) -> int:
    """Objects gathered in ``decisions`` decisions on the loopback team, every action chosen by ``act(agent, obs,
    info)`` from the mirror's observation: camera image -> markers -> poses -> mirror -> act -> controller ->
    safety -> driver."""
    team, _ = loopback_team(config, seed=seed)
    env = MirrorEnv(config, team)
    try:
        observations, infos = env.reset(seed=seed)
        for _ in range(decisions):
            agent = next(a for a, info in infos.items() if info["ready"])
            observations, _, terminations, truncations, infos = env.step({agent: act(agent, observations[agent],
                                                                                      infos[agent])})  # fmt: skip
            if any(terminations.values()) or any(truncations.values()):
                break
        assert env.safety.tripped is None, env.events
        return int(next(iter(infos.values()))["team_objects_gathered"])
    finally:
        env.close()


@pytest.mark.slow  # minutes: the README demo's 900-decision training, then two 30-decision pipeline episodes
def test_a_trained_policy_gathers_objects_through_the_whole_pipeline(tmp_path, config):
    """The README demo's policy (one rescue robot, SmallEmpty, 900 decisions of the paper schedule) acting only on
    what the synthetic overhead camera shows, and its actions carried out by the loopback robot through the
    controller and the safety layer, rescues several people, and more than the random policy through the same
    pipeline on the same seed."""
    from marl_agents.config import train_config
    from marl_agents.evaluate import load_policy
    from marl_agents.trainer import Trainer

    run = tmp_path / "run"
    trainer = Trainer(train_config(EXPERIMENT, network="fast", total_decisions=900, checkpoint_every=900,
                                   target_update_every=90, seed=0), run, progress=False)  # fmt: skip
    try:
        trainer.train()
    finally:
        trainer.close()
    train_cfg, policy, _ = load_policy(run)
    rng = np.random.default_rng(0)

    def trained(agent, observation, info):
        return policy.act(agent, observation, info, train_cfg.eval_epsilon, rng, ground_truth_intention=False)

    def random(agent, observation, info):
        return int(rng.integers(2 * 96 * 96))

    gathered = _through_the_pipeline(config, trained, PIPELINE_SEED, DECISIONS)
    by_chance = _through_the_pipeline(config, random, PIPELINE_SEED, DECISIONS)
    assert gathered >= MIN_GATHERED and gathered > by_chance, (gathered, by_chance)


CONFIG = """
experiment: rescue_1-small_empty-base
markers: {robots: {rescue_0: 0}, objects: [10, 11, 12], corners: [40, 41, 42, 43]}
cameras:
  - name: top
    intrinsics: {width: 1280, height: 800, camera_matrix: [[900, 0, 640], [0, 900, 400], [0, 0, 1]],
                 dist_coeffs: [-0.12, 0.03, 0.0, 0.0, 0.0]}
robots:
  rescue_0: {driver: "mypackage.robots:MyDriver", address: "192.168.1.20"}
mirror: {control_period: 0.1, safety: {max_speed: 0.05}}
"""


def test_the_config_file_is_read_and_checked(tmp_path):
    from sim_real.config import load_real_config

    path = tmp_path / "real.yaml"
    path.write_text(CONFIG)
    config = load_real_config(path, (1.0, 0.5))
    assert config.mirror.safety.max_speed == 0.05 and config.cameras["top"].extrinsics is None
    assert config.markers.robot_marker("rescue_0").marker_id == 0
    path.write_text(CONFIG.replace("control_period", "control_perod"))
    with pytest.raises(RealSetupError, match=r"unknown keys \['control_perod'\] in mirror"):
        load_real_config(path, (1.0, 0.5))
    path.write_text(CONFIG.replace("max_speed: 0.05", "max_sped: 0.05"))
    with pytest.raises(RealSetupError, match=r"unknown keys \['max_sped'\] in mirror.safety"):
        load_real_config(path, (1.0, 0.5))


def test_the_command_prints_the_config_s_marker_sheet_and_refuses_bad_calls(tmp_path, capsys):
    from sim_real.__main__ import main

    path = tmp_path / "real.yaml"
    path.write_text(CONFIG)
    assert main(["--config", str(path), "--sheet", str(tmp_path / "markers.png")]) == 0
    assert "wrote" in capsys.readouterr().out and (tmp_path / "markers.png").is_file()
    with pytest.raises(SystemExit) as refused:  # neither hardware nor loopback: refused in one line
        main(["--run", str(tmp_path)])
    assert refused.value.code == 2
    assert "give exactly one of --config (hardware) and --loopback" in capsys.readouterr().err
    assert main(["--run", str(tmp_path), "--config", str(tmp_path / "missing.yaml")]) == 2
