"""Training runs end to end: exact resume, safe and checked checkpoints, warm-up, the commands in a subprocess."""

from __future__ import annotations

import csv
import os
import shutil
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
import torch

from marl_agents.checkpoint import CheckpointError, load_checked, save_atomic
from marl_agents.config import train_config
from marl_agents.trainer import Trainer

EXPERIMENT = "rescue_1-small_empty-base"


def _config(**overrides):
    values = dict(network="fast", total_decisions=24, warmup_decisions=6, batch_size=4, buffer_size=32,
                  checkpoint_every=12, target_update_every=5, env={"max_cycles": 8})  # fmt: skip
    values.update(overrides)
    return train_config(EXPERIMENT, **values)


def _record(trainer: Trainer, log: list) -> None:
    """Log every action sent and every loss computed, tagged with the step at which its batch was drawn.

    Updates may run in the background thread, so each loss is paired with its batch's step (drawn in the loop's
    thread, in order) when it is logged; the log of a run is then the same whatever the threads' timing.
    """
    send = trainer.pool.send

    def recording_send(k, actions):
        log.append(("action", trainer.step, k, dict(actions)))
        send(k, actions)

    trainer.pool.send = recording_send
    for kind, learner in trainer.policy.learners.items():
        sample, update, drawn = learner.sample, learner.update, []

        def recording_sample(sample=sample, drawn=drawn):
            drawn.append(trainer.step)
            return sample()

        def recording_update(batch=None, update=update, kind=kind, drawn=drawn):
            stats = update(batch)
            log.append(("loss", drawn.pop(0), kind, round(stats["loss"], 7)))
            return stats

        learner.sample, learner.update = recording_sample, recording_update


@pytest.mark.parametrize("workers", [1, 2])
def test_resume_gives_the_same_next_actions_and_losses(tmp_path, workers):
    config = _config(num_workers=workers)
    run, copy = tmp_path / "run", tmp_path / "resumed"
    trainer = Trainer(config, run, progress=False, tracker=False)
    save = trainer.save_checkpoint

    def save_and_keep_the_first(save=save):
        path = save()
        if trainer.step == 12:
            shutil.copytree(run, copy)
        return path

    trainer.save_checkpoint = save_and_keep_the_first
    log: list = []
    _record(trainer, log)
    trainer.train()
    trainer.close()
    assert any(kind == "loss" for kind, *_ in log), "the run made no update"

    resumed = Trainer.resume(copy, progress=False, tracker=False)
    assert resumed.step == 12
    log2: list = []
    _record(resumed, log2)
    resumed.train()
    resumed.close()
    after = [entry for entry in log if entry[1] >= 12]
    assert sorted(log2, key=repr) == sorted(after, key=repr)  # losses are logged when their update finishes
    assert [e for e in log2 if e[0] == "action"] == [e for e in after if e[0] == "action"]
    assert (copy / "policies" / "policy_00000030.pt").is_file()
    # The episode log continues as the uninterrupted one, loss statistics of updates before the checkpoint included.
    assert _episode_rows(copy) == _episode_rows(run) and len(_episode_rows(run)) >= 2


def _episode_rows(run: Path) -> list[dict]:
    """episodes.csv without its timing column (wall-clock rates differ between runs)."""
    with (run / "episodes.csv").open() as f:
        return [{k: v for k, v in row.items() if k != "decisions_per_s"} for row in csv.DictReader(f)]


def test_no_update_during_warmup(tmp_path):
    trainer = Trainer(_config(total_decisions=4, warmup_decisions=10, checkpoint_every=100), tmp_path,
                      progress=False, tracker=False)  # fmt: skip
    log: list = []
    _record(trainer, log)
    trainer.train()
    trainer.close()
    assert len(trainer.policy.learners["rescue"].buffer) > 4  # transitions were stored from the first steps...
    assert [step for kind, step, *_ in log if kind == "loss"] == [10, 11, 12, 13]  # ...updates only after warm-up


class _Exploit:
    def __reduce__(self):
        return (os.system, ("echo pwned",))


def test_unsafe_corrupt_and_foreign_checkpoints_are_refused(tmp_path):
    unsafe = tmp_path / "unsafe.pt"
    torch.save({"format": "marl_agents.checkpoint/1", "kind": "policy", "payload": _Exploit()}, unsafe)
    with pytest.raises(CheckpointError, match="weights_only"):
        load_checked(unsafe, kind="policy")
    corrupt = tmp_path / "corrupt.pt"
    corrupt.write_bytes(b"\x00not a checkpoint" * 50)
    with pytest.raises(CheckpointError, match="corrupt"):
        load_checked(corrupt, kind="policy")
    other = tmp_path / "other.pt"
    save_atomic({"kind": "policy", "experiment": "lifting_4-small_empty-ours"}, other)
    with pytest.raises(CheckpointError, match="belongs to experiment 'lifting_4-small_empty-ours'"):
        load_checked(other, kind="policy", experiment=EXPERIMENT)
    with pytest.raises(CheckpointError, match="is a 'policy' checkpoint, not a 'train' one"):
        load_checked(other, kind="train")
    torch.save({"weights": torch.zeros(2)}, tmp_path / "plain.pt")
    with pytest.raises(CheckpointError, match="not a marl_agents checkpoint"):
        load_checked(tmp_path / "plain.pt", kind="policy")
    with pytest.raises(CheckpointError, match="no checkpoint"):
        load_checked(tmp_path / "missing.pt", kind="policy")
    assert not list(tmp_path.glob(".*.tmp"))  # atomic writes leave no temporary files


def test_resume_refuses_a_changed_config(tmp_path):
    trainer = Trainer(_config(total_decisions=4, warmup_decisions=2, checkpoint_every=100), tmp_path,
                      progress=False, tracker=False)  # fmt: skip
    trainer.train()
    trainer.close()
    text = (tmp_path / "config.yaml").read_text().replace("batch_size: 4", "batch_size: 8")
    (tmp_path / "config.yaml").write_text(text)
    with pytest.raises(CheckpointError, match="differs from its checkpoint in batch_size"):
        Trainer.resume(tmp_path, progress=False)


def _run(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, MPLBACKEND="Agg")
    return subprocess.run([sys.executable, "-m", *args], cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=600, check=False)  # fmt: skip


def test_marl_train_then_marl_eval_and_enjoy_in_a_subprocess(tmp_path):
    run = tmp_path / "run"
    train = _run("marl_agents.train", EXPERIMENT, "network=fast", "total_decisions=16", "warmup_decisions=4",
                 "batch_size=4", "buffer_size=16", "checkpoint_every=8", "env.max_cycles=12", "--run-dir", str(run),
                 "--no-progress", cwd=tmp_path)  # fmt: skip
    assert train.returncode == 0, train.stderr
    assert "trained rescue_1-small_empty-base for 20 decisions" in train.stdout
    assert (run / "checkpoint.pt").is_file() and (run / "config.yaml").is_file()
    rows = list(csv.DictReader((run / "episodes.csv").open()))
    assert rows and all(float(row["decisions_per_s"]) > 0 for row in rows)  # at least one 12-step episode
    assert "No target network updater" not in train.stderr  # HardUpdate exists before the target is read
    evaluation = _run("marl_agents.evaluate", str(run), "--episodes", "2", "--no-progress", cwd=tmp_path)
    assert evaluation.returncode == 0, evaluation.stderr
    assert "objects over 2 episodes" in evaluation.stdout
    assert (run / "eval" / "policy.json").is_file() and (run / "eval" / "policy.png").is_file()
    enjoy = _run("marl_agents.enjoy", str(run), "--max-steps", "3", cwd=tmp_path)
    assert enjoy.returncode == 0, enjoy.stderr
    assert (run / "eval" / "episode.gif").stat().st_size > 1000
    bad = _run("marl_agents.train", EXPERIMENT, "learning_rate=1", cwd=tmp_path)
    assert bad.returncode == 2 and "unknown config key 'learning_rate'" in bad.stderr


def test_replay_buffer_export_round_trip_keeps_slots_and_cursor():
    from marl_agents.replay import add_transitions, export_buffer, import_buffer, make_replay_buffer, sample_batch
    from marl_agents.transitions import MacroTransition

    rng = np.random.default_rng(0)
    buffer = make_replay_buffer(8, 2)
    for i in range(11):
        state, next_state = np.zeros((2, 2, 96, 96), np.float32)
        state[0, : i + 1], next_state[1, :, : i + 2] = rng.random(), rng.random()  # map-like: flat regions
        t = MacroTransition("a", state, i, float(i), next_state, i % 3 == 0, False, 10 + i)
        add_transitions(buffer, [t])
    restored = make_replay_buffer(8, 2)
    import_buffer(restored, export_buffer(buffer))
    assert restored.writer.state_dict() == buffer.writer.state_dict()  # TorchRL >= 0.13 also keeps _write_count
    assert restored.writer.state_dict()["_cursor"] == 3
    a, b = torch.stack(buffer.storage.get(list(range(8)))), torch.stack(restored.storage.get(list(range(8))))
    assert all(torch.equal(a[k], b[k]) for k in a.keys(True, True))
    assert a["observation"].dtype == torch.float16
    # Every tensor is compressed, the next state included (the storage keeps nested tensordicts as they are).
    stored = buffer.storage._storage[0]
    assert all(isinstance(v, torch.Tensor) and v.dtype == torch.uint8 for v in stored.values())
    assert stored["next.observation"].numel() < 2 * 96 * 96 * 2 / 4
    batch = sample_batch(buffer, torch.device("cpu"))
    assert batch["next", "observation"].shape == (2, 2, 96, 96) and batch["next", "reward"].shape == (2, 1)


def test_predicted_intention_trains_a_predictor_and_acts_on_it_late(tmp_path):
    config = train_config(
        "lifting_4-small_empty-predicted",
        network="fast",
        total_decisions=12,
        warmup_decisions=4,
        batch_size=2,
        buffer_size=16,
        checkpoint_every=100,
        train_every=2,
        final_epsilon=0.0,
        exploration_fraction=0.01,
    )  # fmt: skip  (greedy right after the warm-up)
    trainer = Trainer(config, tmp_path, progress=False, tracker=False)
    learner = trainer.policy.learners["lifting"]
    assert learner.intention_network is not None
    assert learner.in_channels == len(trainer.channel_names) + 1  # the ground-truth map is stored as the last channel
    calls = []
    predict = learner.predict_intention
    learner.predict_intention = lambda obs: calls.append(trainer.step) or predict(obs)
    drawn, intention_updates = [], []
    sample, intention_step = learner.sample, learner._intention_step
    learner.sample = lambda: drawn.append(trainer.step) or sample()  # batches are drawn in the loop's thread
    learner._intention_step = lambda batch: intention_updates.append(1) or intention_step(batch)
    before = {k: v.clone() for k, v in learner.intention_network.state_dict().items()}
    trainer.train()
    trainer.close()
    assert drawn == [5, 7, 9, 11, 13, 15]
    assert len(intention_updates) == len(drawn)  # one predictor update with every DQN update
    assert any(not torch.equal(v, before[k]) for k, v in learner.intention_network.state_dict().items())
    # Greedy decisions act on the prediction only after 9/10 of the budget: (step - 4) / 12 > 0.9.
    assert calls == [15]


def test_heterogeneous_team_trains_two_learners(tmp_path):
    config = train_config("lifting_2_pushing_2-large_empty-ours", network="fast", total_decisions=8,
                          warmup_decisions=4, batch_size=2, buffer_size=16, checkpoint_every=100)  # fmt: skip
    trainer = Trainer(config, tmp_path, progress=False, tracker=False)
    log: list = []
    _record(trainer, log)
    trainer.train()
    trainer.close()
    updated = {kind for entry, _, kind, *_ in log if entry == "loss"}
    assert updated == {"lifting", "pushing"}
    sent = {agent for entry, _, _, actions in log if entry == "action" for agent in actions}
    assert {a.rsplit("_", 1)[0] for a in sent} == {"lifting", "pushing"}


@pytest.mark.parametrize("overlap", [False, True])
def test_training_is_reproducible_with_and_without_overlapped_updates(tmp_path, overlap):
    """Two runs give the same actions and losses, whatever the update thread's timing; both loops draw a batch at
    every step after the warm-up (rescue_1 updates every decision)."""
    logs = []
    for run in ("a", "b"):
        trainer = Trainer(_config(overlap_updates=overlap, checkpoint_every=100), tmp_path / run, progress=False,
                          tracker=False)  # fmt: skip
        log: list = []
        _record(trainer, log)
        trainer.train()
        trainer.close()
        logs.append(sorted(log, key=repr))
    assert logs[0] == logs[1]
    assert sorted(e[1] for e in logs[0] if e[0] == "loss") == list(range(6, 30))


def test_no_target_updater_warning_from_the_learner():
    from marl_agents.learner import TypeLearner

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        learner = TypeLearner("rescue", 3, 2, _config(), torch.device("cpu"))
        learner.step_target()
    assert not [w for w in caught if "target network updater" in str(w.message)]


def test_help_is_instant_and_lists_every_config_key(tmp_path):
    from marl_agents.config import TrainConfig

    for module in ("marl_agents.train", "marl_agents.evaluate", "marl_agents.enjoy"):
        code = (f"import runpy, sys; sys.argv = ['x', '--help']\ntry: runpy.run_module('{module}', run_name='__main__')"
                "\nexcept SystemExit: pass\nprint('torch imported:', 'torch' in sys.modules)")  # fmt: skip
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
        assert "torch imported: False" in out, module
    out = _run("marl_agents.train", "--help", cwd=tmp_path).stdout
    for field in TrainConfig.__dataclass_fields__:
        if field != "experiment":
            assert f"  {field}=" in out


def test_ctrl_c_saves_a_checkpoint_and_exits_without_a_traceback(tmp_path):
    run = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "marl_agents.train", EXPERIMENT, "network=fast",
                             "total_decisions=5000", "warmup_decisions=4", "batch_size=4", "buffer_size=16",
                             "checkpoint_every=10", "--run-dir", str(run), "--no-progress"], cwd=tmp_path,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip
    deadline = time.monotonic() + 300
    while not (run / "policies" / "policy_00000010.pt").is_file():  # the loop is running
        assert proc.poll() is None and time.monotonic() < deadline, proc.stderr.read() if proc.stderr else ""
        time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "checkpoint saved" in err and "--resume" in err
    payload = load_checked(run / "checkpoint.pt", kind="train", experiment=EXPERIMENT)
    assert 10 <= payload["step"] < 5004
    resumed = Trainer.resume(run, progress=False, tracker=False)
    assert resumed.step == payload["step"]
    resumed.close()
