"""Smoke tests of the simulator benchmark on a tiny budget (figures are checked for shape, never for speed)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pybullet

ROOT = Path(__file__).resolve().parents[2]
if str(ROOT) not in sys.path:  # `benchmarks` is a top-level folder, not part of the installed distribution
    sys.path.insert(0, str(ROOT))

from benchmarks import bench_env  # noqa: E402

CONFIG = bench_env.CONFIGS["lifting_1-small_empty"]
RESULT_KEYS = (
    "decisions_per_s",
    "ticks_per_s",
    "ticks_per_decision",
    "physics_share",
    "outside_physics_share",
    "reset_s_mean",
    "rss_growth_mib",
    "maxrss_mib",
    "reference_decisions_per_s",
    "ratio_to_reference",
)


def test_run_pass_counts_decisions_ticks_and_physics_time_and_restores_step_simulation():
    original = pybullet.stepSimulation
    env = CONFIG.make_env()
    try:
        stats = bench_env.run_pass(env, np.random.default_rng(0), seconds=60.0, seed=0, max_decisions=20)
    finally:
        env.close()
    assert stats.decisions == 20
    assert stats.ticks > 0 and stats.physics_calls >= stats.ticks  # settling ticks of resets count too
    assert 0.0 < stats.physics_s <= stats.wall_s
    assert 0.0 < stats.physics_share <= 1.0
    assert pybullet.stepSimulation is original


def test_random_actions_cover_exactly_the_ready_agents():
    env = bench_env.CONFIGS["lifting_4-small_empty"].make_env()
    try:
        _, infos = env.reset(seed=0)
        actions = bench_env.random_actions(env, infos, np.random.default_rng(0))
        assert set(actions) == {a for a in env.agents if infos[a]["ready"]}
        for agent, action in actions.items():
            assert env.action_space(agent).contains(action)
    finally:
        env.close()


def test_benchmark_config_result_and_table():
    result = bench_env.benchmark_config(CONFIG, seconds=60.0, reset_samples=2, max_decisions=20)
    assert result.decisions == 20 and result.num_robots == 1
    assert result.meets_outside_physics_goal is None  # the goal only covers 4-robot teams
    assert abs(result.physics_share + result.outside_physics_share - 1.0) < 1e-9
    assert len(result.reset_s_samples) == 2 and result.reset_s_mean > 0
    assert result.ratio_to_reference == result.decisions_per_s / CONFIG.reference.decisions_per_s
    table = bench_env.format_table([result])
    assert CONFIG.name in table and "goal met" in table and "n/a" in table


def test_command_writes_json(tmp_path):
    output = tmp_path / "out" / "bench.json"
    argv = [
        "--seconds",
        "30",
        "--configs",
        CONFIG.name,
        "--output",
        str(output),
        "--max-decisions",
        "10",
        "--observations",
        "ground_truth",
    ]
    result = subprocess.run([sys.executable, "-m", "benchmarks.bench_env", *argv], cwd=ROOT, capture_output=True,
                            text=True, timeout=300)  # fmt: skip
    assert result.returncode == 0, result.stdout + result.stderr
    assert CONFIG.name in result.stdout
    payload = json.loads(output.read_text())
    assert {"timestamp", "machine", "settings", "results"} <= set(payload)
    assert {"platform", "python", "pybullet", "cpu_count"} <= set(payload["machine"])
    (row,) = payload["results"]
    assert row["observations"] == "ground_truth"
    assert row["config"] == CONFIG.name and row["decisions"] == 10
    assert set(RESULT_KEYS) <= set(row)


def test_time_profile_covers_the_camera_stages_and_adds_up():
    result = bench_env.benchmark_config(bench_env.CONFIGS["lifting_4-small_empty"], seconds=60.0, reset_samples=1,
                                        max_decisions=15, observations="raycast")  # fmt: skip
    shares = result.time_shares
    assert set(shares) == {"physics", *bench_env.SECTIONS, "resets", "rest"}
    assert shares["physics"] > 0 and shares["camera"] > 0 and shares["map_update"] > 0 and shares["observation"] > 0
    assert abs(sum(shares.values()) - 1.0) < 1e-6 and min(shares.values()) >= 0
    assert "camera %" in bench_env.format_profile([result])
