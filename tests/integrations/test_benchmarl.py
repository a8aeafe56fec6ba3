"""BenchMARL: the paper's experiments as registered tasks grouped by robot type, busy agents only ever with CONTINUE
in what IQL collects and trains on, and a short IQL run that learns (runs in ``nox -s benchmarl``: BenchMARL pins
torchrl<0.12, so it has its own venv)."""

from __future__ import annotations

import re
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("benchmarl", reason="BenchMARL has its own venv: nox -s benchmarl")

from benchmarl.algorithms import IqlConfig
from benchmarl.environments import task_config_registry
from benchmarl.experiment import Experiment, ExperimentConfig
from torchrl.envs.utils import check_env_specs

import sim_env
from sim_env.integrations.benchmarl import SimEnvTask, SpatialQMapConfig, member_name

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning", "ignore::DeprecationWarning")
N_MAP = 2 * 96 * 96  # a rescue robot's map actions; CONTINUE is the next index


def test_every_paper_experiment_is_a_registered_task():
    names = sim_env.experiments()
    assert len(SimEnvTask) == len(names)
    for name in names:
        assert task_config_registry[f"sim_env/{member_name(name).lower()}"] is SimEnvTask[member_name(name)]
    task = SimEnvTask.RESCUE_1_SMALL_EMPTY_BASE.get_task()
    assert task.config["experiment"] == "rescue_1-small_empty-base"
    with pytest.raises(ValueError, match="valid"):
        SimEnvTask.from_experiment("rescue_1-small_empty-bse")


def test_agents_are_grouped_by_robot_type_with_one_action_mask_per_group():
    task = SimEnvTask.from_experiment("lifting_2_pushing_2-large_empty-base", max_cycles=20)
    env = task.get_env_fun(num_envs=1, continuous_actions=False, seed=0, device="cpu")()
    assert task.group_map(env) == {"lifting": ["lifting_0", "lifting_1"], "pushing": ["pushing_0", "pushing_1"]}
    mask_spec = task.action_mask_spec(env)
    for group, n_map in (("lifting", 2 * 96 * 96), ("pushing", 96 * 96)):
        assert list(mask_spec[group].keys()) == ["action_mask"]
        assert mask_spec[group, "action_mask"].shape == (2, n_map + 1)
    check_env_specs(env)
    env.close()


def _experiment(task, tmp_path, **overrides):
    config = ExperimentConfig.get_from_yaml()
    values = dict(loggers=[], evaluation=False, render=False, create_json=False, save_folder=str(tmp_path),
                  checkpoint_interval=0, checkpoint_at_end=False, off_policy_n_envs_per_worker=1,
                  sampling_device="cpu", train_device="cpu", buffer_device="cpu")  # fmt: skip
    values.update(overrides)
    for key, value in values.items():
        setattr(config, key, value)
    algorithm = IqlConfig.get_from_yaml()
    return Experiment(task=task, algorithm_config=algorithm, model_config=SpatialQMapConfig(width=16, depth=4),
                      seed=0, config=config)  # fmt: skip


def test_iql_collects_and_trains_busy_agents_only_with_continue(tmp_path):
    # Four robots, one decides per step: three rows in four are busy. An algorithm that ignored the mask would give
    # them map actions (MacroActionMask refuses those, so collection would fail) and train on choices never made.
    task = SimEnvTask.from_experiment("rescue_4-small_empty-ours", max_cycles=30)
    experiment = _experiment(task, tmp_path, max_n_frames=60, off_policy_collected_frames_per_batch=30,
                             off_policy_n_optimizer_steps=2, off_policy_train_batch_size=8, off_policy_memory_size=60,
                             off_policy_init_random_frames=0)  # fmt: skip
    experiment.run()
    data = experiment.replay_buffers["rescue"][:]  # BenchMARL keeps no infos there: the env's masks say who decided
    mask = data["rescue", "action_mask"]
    ready = ~mask[..., N_MAP]  # the deciding agent may not continue
    actions = data["rescue", "action"]
    assert len(data) == 60 and ready.sum(-1).tolist() == [1] * 60
    assert mask[ready][:, :N_MAP].all() and not mask[~ready][:, :N_MAP].any()
    assert (actions[~ready] == N_MAP).all()  # every busy row carries CONTINUE
    assert (actions[ready] < N_MAP).all()  # every deciding row a map action


def _benchmarl_snippet() -> str:
    page = (Path(__file__).resolve().parents[2] / "docs" / "ecosystem.md").read_text()
    (snippet,) = [s for s in re.findall(r"```python\n(.*?)```", page, flags=re.S) if "benchmarl" in s]
    return snippet


def test_the_documented_iql_run_on_single_robot_rescue_rescues_more_than_the_random_policy(tmp_path, monkeypatch):
    # docs/ecosystem.md's copy-paste experiment, as printed: 800 frames of IQL, then the greedy policy against the
    # random one (within the mask) on the same five seeded test episodes.
    monkeypatch.chdir(tmp_path)  # BenchMARL writes its run folder (csv logs) in the current directory
    start = time.perf_counter()
    namespace: dict = {"__name__": "__snippet__"}
    exec(compile(_benchmarl_snippet(), "docs/ecosystem.md", "exec"), namespace)
    learnt, random = namespace["learnt"], namespace["random"]
    print(f"IQL: {learnt} objects, random: {random}, {time.perf_counter() - start:.0f} s in all")
    assert np.mean(learnt) > np.mean(random) + 1.0, (learnt, random)
