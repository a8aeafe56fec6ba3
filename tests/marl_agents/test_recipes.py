"""The DQN recipes: every config is valid, the four families cover the paper's 91 experiments, the script runs."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

import sim_env
from marl_agents.config import ConfigError

ROOT = Path(__file__).resolve().parents[2]
CONFIGS = sorted((ROOT / "recipes" / "dqn" / "config").glob("*.yaml"))
sys.path.insert(0, str(ROOT / "recipes" / "dqn"))
import dqn  # noqa: E402


def test_recipe_configs_cover_the_whole_matrix_once():
    assert {c.stem for c in CONFIGS} == {"single_robot", "foraging", "rescue", "comparisons"}
    names = [e for c in CONFIGS for e in dqn.load_recipe(c)["experiments"]]
    assert sorted(names) == sorted(sim_env.experiments())


def test_bad_recipe_keys_are_refused(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("experiments: [rescue_1-small_empty-base]\nepochs: 3\n")
    with pytest.raises(ConfigError, match="unknown recipe key"):
        dqn.load_recipe(bad)
    bad.write_text("experiments: [rescue_1-small_empty-base]\ntrain: {lr: -1}\n")
    with pytest.raises(ConfigError, match="lr must be positive"):
        dqn.load_recipe(bad)


def test_recipe_trains_evaluates_and_skips_finished_runs(tmp_path):
    recipe = ROOT / "recipes" / "dqn"
    cmd = [sys.executable, str(recipe / "dqn.py"), "--config", str(recipe / "config" / "single_robot.yaml"),
           "--experiments", "rescue_1-small_empty-base", "--runs-root", str(tmp_path), "network=fast", "num_workers=1",
           "total_decisions=6", "warmup_decisions=2", "batch_size=2", "buffer_size=8", "env.max_cycles=6"]  # fmt: skip
    env = dict(os.environ, MPLBACKEND="Agg")
    first = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=600, check=False)
    assert first.returncode == 0, first.stderr
    run = tmp_path / "rescue_1-small_empty-base" / "seed_0"
    assert (run / "policies" / "policy_00000008.pt").is_file() and (run / "eval" / "policy.json").is_file()
    again = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=600, check=False)
    assert again.returncode == 0 and "[skipped]" in again.stdout and "exists" in again.stdout
