"""The README's main job runs end to end on a small budget and leaves its pictures and statistics."""

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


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
