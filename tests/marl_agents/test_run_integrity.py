"""Run folders a crash cannot corrupt: verified checkpoints, stale temporaries removed, kill -9 at any instant."""

from __future__ import annotations

import csv
import os
import shutil
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest
import torch

from marl_agents.checkpoint import CheckpointError, content_digest, load_checked, save_atomic
from marl_agents.config import train_config
from marl_agents.trainer import Trainer, remove_stale_temporaries

EXPERIMENT = "rescue_1-small_empty-base"


def _tiny(**overrides):
    values = dict(network="fast", total_decisions=12, warmup_decisions=4, batch_size=4, buffer_size=16,
                  checkpoint_every=6, target_update_every=5, env={"max_cycles": 8})  # fmt: skip
    values.update(overrides)
    return train_config(EXPERIMENT, **values)


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory) -> Path:
    run = tmp_path_factory.mktemp("integrity") / "run"
    trainer = Trainer(_tiny(), run, progress=False, tracker=False)
    trainer.train()
    trainer.close()
    return run


def _flip_bytes_inside_a_tensor(path: Path, count: int = 64) -> str:
    """Flip ``count`` bytes in the middle of the largest tensor record (torch.load does not check the CRCs)."""
    with zipfile.ZipFile(path) as archive:
        info = max((i for i in archive.infolist() if "/data/" in i.filename), key=lambda i: i.file_size)
    data = bytearray(path.read_bytes())
    # The record's data starts after its local header (30 bytes, the name and the extra field).
    name_length = int.from_bytes(data[info.header_offset + 26 : info.header_offset + 28], "little")
    extra_length = int.from_bytes(data[info.header_offset + 28 : info.header_offset + 30], "little")
    start = info.header_offset + 30 + name_length + extra_length + info.file_size // 2 - count // 2
    for i in range(start, start + count):
        data[i] ^= 0xFF
    path.write_bytes(bytes(data))
    return info.filename


def test_digest_covers_every_value_and_ignores_container_order():
    a = {"x": torch.arange(4), "y": [1, 2.5, "s", None, True], "z": {3: torch.zeros(2, dtype=torch.bfloat16)}}
    b = {"z": {3: torch.zeros(2, dtype=torch.bfloat16)}, "y": (1, 2.5, "s", None, True), "x": torch.arange(4)}
    assert content_digest(a) == content_digest(b)
    for changed in ({**a, "x": torch.tensor([0, 1, 2, 4])}, {**a, "x": torch.arange(4).reshape(2, 2)},
                    {**a, "x": torch.arange(4).float()}, {**a, "y": [1, 2.5, "s", None, 1]},
                    {**a, "y": [1, 2.5, "t", None, True]}, {**a, "w": 0}):  # fmt: skip
        assert content_digest(changed) != content_digest(a)


@pytest.mark.parametrize("name", ["checkpoint.pt", "policy"])
def test_flipped_bytes_in_a_checkpoint_are_refused(finished_run, tmp_path, name):
    run = tmp_path / "run"
    shutil.copytree(finished_run, run)
    path = run / name if name == "checkpoint.pt" else sorted((run / "policies").glob("*.pt"))[-1]
    kind = "train" if name == "checkpoint.pt" else "policy"
    load_checked(path, kind=kind)  # intact
    record = _flip_bytes_inside_a_tensor(path)
    payload = torch.load(path, weights_only=True)  # torch itself reads the damaged file without complaint
    assert payload["format"], record
    with pytest.raises(CheckpointError, match="is damaged"):
        load_checked(path, kind=kind)
    if kind == "train":
        with pytest.raises(CheckpointError, match="is damaged"):
            Trainer.resume(run, progress=False, tracker=False)


def test_files_of_the_previous_format_are_refused_with_the_reason(tmp_path):
    torch.save({"format": "marl_agents.checkpoint/1", "kind": "policy", "experiment": EXPERIMENT}, tmp_path / "a.pt")
    with pytest.raises(CheckpointError, match="format 'marl_agents.checkpoint/1'.*integrity digest"):
        load_checked(tmp_path / "a.pt", kind="policy")


def test_stale_temporary_files_are_removed_on_the_next_start(finished_run, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(finished_run, run)
    stale = [run / ".checkpoint.pt.abc123.tmp", run / "policies" / ".policy_00000006.pt.x1.tmp"]
    for path in stale:
        path.write_bytes(b"half a write")
    keep = run / "notes.tmp"  # not a name our writes use
    keep.write_text("mine")
    assert sorted(remove_stale_temporaries(run)) == sorted(stale)
    for path in stale:
        path.write_bytes(b"half a write")
    Trainer.resume(run, progress=False, tracker=False).close()
    assert not any(path.exists() for path in stale) and keep.exists()


def test_a_refused_resume_leaves_the_folder_as_it_was(finished_run, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(finished_run, run)
    save_atomic({"kind": "train", "experiment": EXPERIMENT}, run / "checkpoint.pt")
    before = sorted(p.relative_to(run) for p in run.rglob("*"))
    with pytest.raises(CheckpointError, match="incomplete train checkpoint"):
        Trainer.resume(run, progress=False, tracker=False)
    assert sorted(p.relative_to(run) for p in run.rglob("*")) == before


# -- kill -9 at random instants -------------------------------------------------------------------------------
def _train_command(run: Path, overrides: list[str]) -> list[str]:
    if (run / "checkpoint.pt").is_file():
        return [sys.executable, "-m", "marl_agents.train", "--resume", str(run), "--no-progress"]
    return [sys.executable, "-m", "marl_agents.train", EXPERIMENT, *overrides, "--run-dir", str(run), "--no-progress"]


def _final_policy(run: Path, total_steps: int) -> dict:
    payload = load_checked(run / "policies" / f"policy_{total_steps:08d}.pt", kind="policy", experiment=EXPERIMENT)
    return payload["policy"]


def _episode_rows(run: Path) -> list[dict]:
    with (run / "episodes.csv").open(newline="") as f:
        return [{k: v for k, v in row.items() if k != "decisions_per_s"} for row in csv.DictReader(f)]


def _assert_same_tensors(a, b, where=""):
    if isinstance(a, torch.Tensor):
        assert torch.equal(a, b), where
    elif isinstance(a, dict):
        assert a.keys() == b.keys(), where
        for key in a:
            _assert_same_tensors(a[key], b[key], f"{where}/{key}")
    else:
        assert a == b, where


def _started_at(run: Path, since: float, proc: subprocess.Popen) -> bool:
    """Whether this attempt has built its trainer (it writes config.yaml just before the loop starts)."""
    while proc.poll() is None:
        config = run / "config.yaml"
        if config.is_file() and config.stat().st_mtime >= since:
            return True
        time.sleep(0.02)
    return False


@pytest.mark.slow
def test_kill_9_at_random_instants_leaves_a_resumable_folder_and_the_same_final_policy(tmp_path):
    """A property over drawn configs and kill instants (seeded, so a failing draw can be replayed): whatever instant
    of the loop a run is killed at, possibly several times, what is left resumes (or starts again, before the first
    checkpoint) to the uninterrupted run's final policy, bit for bit, with the same episode log."""
    rng = np.random.default_rng(2026)
    env = dict(os.environ, OMP_NUM_THREADS="1")
    for example in range(6):
        total = int(rng.integers(30, 60))
        overrides = ["network=fast", f"total_decisions={total}", "warmup_decisions=4", "batch_size=4",
                     "buffer_size=16", f"checkpoint_every={int(rng.integers(4, 25))}", "target_update_every=5",
                     f"seed={int(rng.integers(0, 1000))}", f"env.max_cycles={int(rng.integers(4, 10))}",
                     "torch_threads=1"]  # fmt: skip
        total_steps = total + 4
        reference = tmp_path / f"reference_{example}"
        proc = subprocess.Popen(_train_command(reference, overrides), env=env, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL)  # fmt: skip
        start = time.time()
        assert _started_at(reference, start - 1.0, proc)
        loop_start = time.monotonic()
        assert proc.wait(timeout=600) == 0
        loop_seconds = time.monotonic() - loop_start
        killed = tmp_path / f"killed_{example}"
        for delay in rng.uniform(0.0, loop_seconds, size=int(rng.integers(1, 4))):
            attempt = time.time()
            proc = subprocess.Popen(_train_command(killed, overrides), env=env, stdout=subprocess.DEVNULL,
                                    stderr=subprocess.DEVNULL)  # fmt: skip
            if _started_at(killed, attempt - 1.0, proc):
                try:
                    proc.wait(timeout=delay)
                except subprocess.TimeoutExpired:
                    proc.send_signal(signal.SIGKILL)
            proc.wait()
        finish = subprocess.run(_train_command(killed, overrides), env=env, capture_output=True, text=True,
                                timeout=600, check=False)  # fmt: skip
        assert finish.returncode == 0, finish.stderr
        assert not list(killed.rglob(".*.tmp")), "a stale temporary file survived the restart"
        _assert_same_tensors(_final_policy(killed, total_steps), _final_policy(reference, total_steps), "policy")
        assert _episode_rows(killed) == _episode_rows(reference), f"example {example}"


def _clean_checkout() -> bool:
    root = Path(__file__).resolve().parents[2]
    done = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=root, capture_output=True,
                          text=True, check=False)  # fmt: skip
    return done.returncode == 0 and not done.stdout.strip()


@pytest.mark.slow
@pytest.mark.skipif(not _clean_checkout(), reason="needs a git checkout without uncommitted changes to clone")
def test_kill_9_then_only_the_kept_state_in_a_fresh_clone_resumes_to_the_same_final_policy(tmp_path):
    """Killed at drawn instants after its first checkpoint, the run folder then lost: the kept folder alone, resumed
    in a fresh folder of a fresh clone of this commit, ends with the uninterrupted run's policy and episode log."""
    root = Path(__file__).resolve().parents[2]
    clone = tmp_path / "clone"
    subprocess.run(["git", "clone", "--quiet", str(root), str(clone)], check=True)
    rng = np.random.default_rng(2027)
    env = dict(os.environ, OMP_NUM_THREADS="1", PYTHONPATH=str(clone))
    for example in range(3):
        total = int(rng.integers(30, 50))
        overrides = ["network=fast", f"total_decisions={total}", "warmup_decisions=4", "batch_size=4",
                     "buffer_size=12", f"checkpoint_every={int(rng.integers(5, 12))}", "target_update_every=5",
                     f"seed={int(rng.integers(0, 1000))}", f"env.max_cycles={int(rng.integers(4, 10))}",
                     "torch_threads=1"]  # fmt: skip
        total_steps = total + 4
        reference, killed, kept = (tmp_path / f"{name}_{example}" for name in ("reference", "killed", "kept"))
        subprocess.run(_train_command(reference, overrides), env=env, check=True, capture_output=True)
        proc = subprocess.Popen([*_train_command(killed, overrides), "--keep-to", str(kept)], env=env,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
        while proc.poll() is None and not (kept / "kept_state.pt").is_file():
            time.sleep(0.02)
        time.sleep(float(rng.uniform(0.0, 2.0)))
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        shutil.rmtree(killed)
        fresh = tmp_path / f"fresh_{example}"
        done = subprocess.run([sys.executable, "-m", "marl_agents.train", "--resume-kept", str(kept), "--run-dir",
                               str(fresh), "--no-progress"], cwd=clone, env=env, capture_output=True, text=True,
                              timeout=600, check=False)  # fmt: skip
        assert done.returncode == 0, done.stderr
        _assert_same_tensors(_final_policy(fresh, total_steps), _final_policy(reference, total_steps), "policy")
        assert _episode_rows(fresh) == _episode_rows(reference), f"example {example}"


def test_a_fresh_start_in_a_folder_left_before_its_first_checkpoint_logs_from_the_start(tmp_path):
    clean, left = tmp_path / "clean", tmp_path / "left"
    for run in (clean, left):
        if run is left:  # what a run killed after its first episode and before its first checkpoint leaves
            run.mkdir()
            (run / "episodes.csv").write_text("step,worker,episode,objects\n9,0,0,1\n")
        trainer = Trainer(_tiny(checkpoint_every=100), run, progress=False, tracker=False)
        trainer.train()
        trainer.close()
    assert _episode_rows(left) == _episode_rows(clean) and _episode_rows(clean)


def test_resuming_a_run_with_another_config_is_refused_before_anything_runs(finished_run, tmp_path):
    from marl_agents.trainer import train_or_resume

    run = tmp_path / "run"
    shutil.copytree(finished_run, run)
    with pytest.raises(CheckpointError, match=r"another config, which differs in lr \(0.01 there, 0.001 asked\)"):
        train_or_resume(_tiny(lr=0.001), run, progress=False)  # finished: not skipped as if it were this config
    shutil.rmtree(run / "policies")  # now an interrupted run with its checkpoint
    before = {p.name: p.stat().st_mtime_ns for p in run.iterdir()}
    with pytest.raises(CheckpointError, match=r"differs in env \(.*\), seed \(0 there, 3 asked\)"):
        train_or_resume(_tiny(seed=3, env={"max_cycles": 9}), run, progress=False)
    assert {p.name: p.stat().st_mtime_ns for p in run.iterdir()} == before
