"""The README's main job runs end to end on a small budget and leaves its pictures and statistics."""

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_demo_writes_gif_observation_picture_and_statistics(tmp_path):
    out = tmp_path / "demo"
    result = subprocess.run(
        [sys.executable, "-m", "sim_env.demo", "--max-steps", "12", "--output", str(out)],
        cwd=ROOT, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert result.returncode == 0, result.stdout + result.stderr
    assert (out / "episode.gif").stat().st_size > 1000
    assert (out / "observation.png").stat().st_size > 1000
    stats = json.loads((out / "stats.json").read_text())
    assert stats["decisions"] == 12 and stats["team"] == "lifting_4"
    assert "objects_gathered" in result.stdout


def test_training_demo_writes_curves_gif_and_table(tmp_path):
    out = tmp_path / "marl_demo"
    result = subprocess.run(
        [sys.executable, "-m", "marl_agents.demo", "--experiment", "rescue_1-small_empty-base", "--decisions", "12",
         "--episodes", "1", "--output", str(out)],
        cwd=ROOT, capture_output=True, text=True, timeout=600, env={**os.environ},
    )  # fmt: skip
    assert result.returncode == 0, result.stdout + result.stderr
    assert (out / "curves.png").stat().st_size > 1000
    assert (out / "episode.gif").stat().st_size > 1000
    table = (out / "results.md").read_text()
    assert "| trained |" in table and "| random |" in table
    summaries = json.loads((out / "results.json").read_text())["summaries"]
    assert set(summaries) == {"trained", "random"} and summaries["trained"]["episodes"] == 1
    assert (out / "run" / "policies" / "policy_00000012.pt").is_file()
