"""The env imports and runs from a read-only package tree with a read-only home (numba's cache moves elsewhere)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ("import sim_env; env = sim_env.parallel_env(team='lifting_1', layout='small_empty'); env.reset(seed=0); "
          "env.step({'lifting_0': 5000}); print(sim_env.__file__)")  # fmt: skip


def _can_mount_read_only() -> bool:
    if not shutil.which("unshare") or sys.platform != "linux":
        return False
    probe = subprocess.run(["unshare", "-m", "--propagation", "private", "true"], capture_output=True, check=False)
    return probe.returncode == 0


@pytest.mark.skipif(not _can_mount_read_only(), reason="needs unshare -m (a mount namespace) to make a read-only tree")
def test_imports_from_a_read_only_tree_with_a_read_only_home(tmp_path):
    tree, home, scratch = tmp_path / "tree", tmp_path / "home", tmp_path / "scratch"
    shutil.copytree(ROOT / "sim_env", tree / "sim_env", ignore=shutil.ignore_patterns("__pycache__"))
    home.mkdir()
    scratch.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("XDG_CACHE_HOME", "NUMBA_CACHE_DIR")}
    env.update(HOME=str(home), PYTHONPATH=str(tree), PYTHONDONTWRITEBYTECODE="1", TMPDIR=str(scratch))
    # Read-only bind mounts of the tree and the home, inside a private mount namespace (gone when the shell exits).
    shell = (f"mount --bind {tree} {tree} && mount -o remount,bind,ro {tree} && "
             f"mount --bind {home} {home} && mount -o remount,bind,ro {home} && "
             f"cd / && {sys.executable} -c \"{SCRIPT}\"")  # fmt: skip
    result = subprocess.run(["unshare", "-m", "--propagation", "private", "sh", "-c", shell], capture_output=True,
                            text=True, timeout=600, env=env, check=False)  # fmt: skip
    assert result.returncode == 0, result.stderr[-3000:]
    assert result.stdout.strip().endswith(str(tree / "sim_env" / "__init__.py"))
    assert not list(tree.rglob("*.nbi")) and not list(home.rglob("*.nbi"))  # nothing written there
    assert list(scratch.glob("sim_env-numba-cache-*/**/*.nbi"))  # the cache went to the temporary directory
