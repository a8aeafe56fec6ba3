"""Runs that survive a new machine: resumed from a few-MB kept state alone, exactly, and bad kept state refused."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from marl_agents import kept_state
from marl_agents.checkpoint import DIGEST_KEY, CheckpointError, load_checked, save_atomic
from marl_agents.config import train_config
from marl_agents.decision_log import DecisionLog
from marl_agents.kept_state import CLAIM_NAME, KEPT_NAME, pack_tensors, unpack_tensors
from marl_agents.train import main as marl_train
from marl_agents.trainer import Trainer, train_or_resume
from tests.marl_agents.test_run_integrity import _assert_same_tensors as _assert_same
from tests.marl_agents.test_run_integrity import _episode_rows as _rows

EXPERIMENT = "rescue_1-small_empty-base"


def _config(**overrides):
    # Episodes of 9 decisions and a buffer of 20: the replay window starts mid-episode and wraps the FIFO.
    values = dict(network="fast", total_decisions=44, warmup_decisions=6, batch_size=4, buffer_size=20,
                  checkpoint_every=10, target_update_every=7, torch_threads=1, env={"max_cycles": 9})  # fmt: skip
    values.update(overrides)
    return train_config(EXPERIMENT, **values)


def _policy(run: Path, step: int) -> dict:
    return load_checked(run / "policies" / f"policy_{step:08d}.pt", kind="policy")["policy"]


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """An uninterrupted run, and one killed between checkpoints whose run folder was then lost (only its kept
    folder survives)."""
    root = tmp_path_factory.mktemp("kept")
    config = _config()
    reference = Trainer(config, root / "reference", progress=False, tracker=False)
    reference.train()
    reference.close()
    killed = Trainer(config, root / "killed", progress=False, tracker=False, keep_to=root / "kept")
    while killed.step < 37:  # checkpoints at 10, 20 and 30; killed at 37, so 7 decisions are done again
        killed._one_step()
        if killed.step % config.checkpoint_every == 0:
            killed.save_checkpoint()
    killed.close()
    shutil.rmtree(root / "killed")
    return {"root": root, "config": config, "reference": root / "reference", "kept": root / "kept"}


def test_a_run_resumed_from_only_its_kept_state_ends_with_the_uninterrupted_policy(runs, tmp_path):
    kept = tmp_path / "kept"
    shutil.copytree(runs["kept"], kept)
    assert sorted(p.name for p in kept.iterdir()) == [CLAIM_NAME, KEPT_NAME]
    trainer = Trainer.resume_from_kept(kept, tmp_path / "fresh", progress=False, tracker=False)
    assert trainer.step == 30
    report = trainer.rebuild_report
    assert report.same_platform and report.differing == {"rescue": 0} and report.transitions == {"rescue": 20}
    trainer.train()
    trainer.close()
    total = runs["config"].total_steps
    _assert_same(_policy(tmp_path / "fresh", total), _policy(runs["reference"], total), "policy")
    assert _rows(tmp_path / "fresh") == _rows(runs["reference"])
    lineage = load_checked(tmp_path / "fresh" / KEPT_NAME, kind="kept")["run"]["segments"]
    assert [s["from_step"] for s in lineage] == [0, 30] and lineage[1]["rebuilt"]["decisions_replayed"] > 0


def test_the_rebuilt_buffer_is_the_original_slot_for_slot(runs, tmp_path):
    config = runs["config"]
    original = Trainer(config, tmp_path / "original", progress=False, tracker=False)
    while original.step < 30:
        original._one_step()
    original.save_checkpoint()
    rebuilt = Trainer.resume_from_kept(original.run_dir, tmp_path / "rebuilt", progress=False, tracker=False)
    a, b = original.policy.learners["rescue"].buffer, rebuilt.policy.learners["rescue"].buffer
    assert len(a) == len(b) == 20
    for slot in range(20):
        _assert_same(a.storage.get(slot).to_dict(), b.storage.get(slot).to_dict(), f"slot {slot}")
    assert a.writer.state_dict() == b.writer.state_dict()
    for x, y in zip(original.stitchers, rebuilt.stitchers, strict=True):
        assert x.state_dict().keys() == y.state_dict().keys()
        for agent, value in x.state_dict().items():
            assert np.array_equal(value["state"], y.state_dict()[agent]["state"])
            assert (value["action"], value["reward"]) == (
                y.state_dict()[agent]["action"],
                y.state_dict()[agent]["reward"],
            )
    assert original.returns == rebuilt.returns
    original.close()
    rebuilt.close()


def test_kept_state_is_the_learners_tensors_and_a_few_kb_more(runs):
    """No replay buffer in it: what it holds beyond the learners' distinct tensors (the decision log, the digests,
    RNG states, logs) is a few KB here; the replay buffers are rebuilt."""
    kept = load_checked(runs["kept"] / KEPT_NAME, kind="kept")
    tensor_bytes = sum(int(np.prod(e["shape"])) * torch.empty((), dtype=getattr(torch, e["dtype"])).element_size()
                       for e in kept["tensors"])  # fmt: skip
    size = (runs["kept"] / KEPT_NAME).stat().st_size
    assert size < tensor_bytes + 64_000, (size, tensor_bytes)
    assert "buffers" not in kept and (runs["reference"] / "checkpoint.pt").stat().st_size > size


def _copy_kept(runs, tmp_path) -> Path:
    kept = tmp_path / "kept"
    shutil.copytree(runs["kept"], kept)
    return kept


def _claim(kept: Path, **changes) -> None:
    claim = json.loads((kept / CLAIM_NAME).read_text())
    claim.update(changes)
    (kept / CLAIM_NAME).write_text(json.dumps(claim))


def _truncate(kept: Path) -> None:
    data = (kept / KEPT_NAME).read_bytes()
    (kept / KEPT_NAME).write_bytes(data[: len(data) // 2])


def _flip(kept: Path) -> None:
    data = bytearray((kept / KEPT_NAME).read_bytes())
    for i in range(len(data) // 2, len(data) // 2 + 64):
        data[i] ^= 0xFF
    (kept / KEPT_NAME).write_bytes(bytes(data))


@pytest.mark.parametrize(
    ("damage", "message"),
    [
        (_truncate, "corrupt or truncated|is damaged"),
        (_flip, "corrupt or truncated|is damaged"),
        (lambda kept: _claim(kept, step=40), "moved on to 40 .* this kept state is stale"),
        (lambda kept: _claim(kept, machine="elsewhere/0123"), "claimed by machine elsewhere/0123"),
        (lambda kept: _claim(kept, run_id="0" * 32), "the folder mixes two runs"),
    ],
    ids=["truncated", "edited", "moved_on_elsewhere", "claimed_elsewhere", "another_run"],
)
def test_bad_kept_state_is_refused_in_one_line_before_any_training(runs, tmp_path, damage, message):
    kept = _copy_kept(runs, tmp_path)
    damage(kept)
    with pytest.raises(CheckpointError, match=message) as refused:
        Trainer.resume_from_kept(kept, tmp_path / "fresh", progress=False, tracker=False)
    assert "\n" not in str(refused.value)
    assert not (tmp_path / "fresh").exists()


def test_kept_state_of_another_commit_or_config_is_refused(runs, tmp_path, monkeypatch):
    kept = _copy_kept(runs, tmp_path)
    with pytest.raises(CheckpointError, match=r"kept for another config \(differs in lr\)"):
        Trainer.resume_from_kept(kept, tmp_path / "fresh", _config(lr=0.5), progress=False, tracker=False)
    monkeypatch.setattr(kept_state, "git_commit", lambda: {"commit": "f" * 40, "dirty": False})
    with pytest.raises(CheckpointError, match="was written by commit .* this checkout is f{40}"):
        Trainer.resume_from_kept(kept, tmp_path / "fresh", progress=False, tracker=False)
    assert not (tmp_path / "fresh").exists()


def test_another_commit_carries_a_kept_state_on_only_when_asked_and_the_lineage_says_so(runs, tmp_path, monkeypatch):
    kept = _copy_kept(runs, tmp_path)
    monkeypatch.setattr(kept_state, "git_commit", lambda: {"commit": "e" * 40, "dirty": False})
    with pytest.raises(CheckpointError, match="--other-commit"):
        Trainer.resume_from_kept(kept, tmp_path / "fresh", progress=False, tracker=False)
    trainer = Trainer.resume_from_kept(kept, tmp_path / "fresh", other_commit=True, progress=False, tracker=False)
    assert trainer.run_info["segments"][-1]["commit"] == "e" * 40
    assert trainer.run_info["segments"][0]["commit"] != "e" * 40
    trainer.close()


def _as_if_simulated_elsewhere(runs, tmp_path, shifts: dict[int, int | None], name: str = "kept") -> Path:
    """The fixture's kept state as another platform would have logged it: its segments on platform
    ``elsewhere``, and episode ``e``'s logged start moved by ``shifts[e]`` decisions, or not yet logged for None
    (where that platform's physics ended the episode before at another decision, or not yet)."""
    kept = tmp_path / name
    shutil.copytree(runs["kept"], kept)
    payload = load_checked(kept / KEPT_NAME, kind="kept")
    starts = payload["decisions"]["starts"].clone()
    for row in starts:
        row[2] += shifts.get(int(row[1])) or 0
    keep = [i for i, row in enumerate(starts) if shifts.get(int(row[1]), 0) is not None]
    payload["decisions"]["starts"] = starts[keep]
    for segment in payload["run"]["segments"]:
        segment["platform"] = "elsewhere"
    body = {k: v for k, v in payload.items() if k not in ("format", DIGEST_KEY)}
    save_atomic(body, kept / KEPT_NAME)
    return kept


SHIFTS = {2: +2, 3: -2}  # episode 1 ends 2 decisions later there (idle here), episode 2 2 decisions sooner (cut)


def test_a_log_from_another_platform_is_realigned_where_its_episodes_end_elsewhere(runs, tmp_path):
    logged = DecisionLog.from_state_dict(load_checked(runs["kept"] / KEPT_NAME, kind="kept")["decisions"])
    assert [s.step for s in logged.starts if s.episode in SHIFTS] == [18, 27]  # episodes of 9 decisions
    kept = _as_if_simulated_elsewhere(runs, tmp_path, SHIFTS)
    trainer = Trainer.resume_from_kept(kept, tmp_path / "fresh", progress=False, tracker=False)
    report = trainer.rebuild_report
    assert not report.same_platform and report.realigned == 2
    assert report.transitions == {"rescue": 20} and len(trainer.policy.learners["rescue"].buffer) == 20
    assert trainer.run_info["segments"][-1]["rebuilt"]["realigned_episodes"] == 2
    trainer.train()
    trainer.close()
    # The same edited log on the platform that (supposedly) wrote it is a diverged replay: refused.
    same = _as_if_simulated_elsewhere(runs, tmp_path, SHIFTS, name="same")
    payload = load_checked(same / KEPT_NAME, kind="kept")
    for segment in payload["run"]["segments"]:
        segment["platform"] = kept_state.numerics_platform()
    save_atomic({k: v for k, v in payload.items() if k not in ("format", DIGEST_KEY)}, same / KEPT_NAME)
    with pytest.raises(CheckpointError, match="the replay diverged from the run's log"):
        Trainer.resume_from_kept(same, tmp_path / "refused", progress=False, tracker=False)


# The log's episode 2 still running at the kept decision 30, where the replay's ended at 27: the worker waits at
# episode 3's start, which the resumed run must then log itself.
STILL_RUNNING = {3: None}


def test_a_replayed_episode_that_ends_before_the_kept_decision_waits_for_the_run_to_start_the_next(runs, tmp_path):
    kept = _as_if_simulated_elsewhere(runs, tmp_path, STILL_RUNNING)
    trainer = Trainer.resume_from_kept(kept, tmp_path / "fresh", progress=False, tracker=False)
    assert trainer.rebuild_report.realigned == 1 and trainer.rebuild_report.acted_episodes == (2,)
    trainer._one_step()
    assert [(s.episode, s.step) for s in trainer.decisions.starts][-1] == (3, 30)
    trainer.close()


@pytest.mark.parametrize("shifts", [SHIFTS, STILL_RUNNING], ids=["shifted", "still_running"])
def test_after_a_move_to_another_platform_the_run_is_exact_again_there(runs, tmp_path, shifts):
    """Realigned once, a run's next kept state (whose replay window still reaches back into the other platform's
    decisions) rebuilds the same buffers here, and the run ends with the same policy as without that second stop."""
    kept = _as_if_simulated_elsewhere(runs, tmp_path, shifts)
    straight = Trainer.resume_from_kept(kept, tmp_path / "straight", progress=False, tracker=False)
    straight.train()
    straight.close()
    stopped = Trainer.resume_from_kept(kept, tmp_path / "stopped", progress=False, tracker=False,
                                       keep_to=tmp_path / "kept_40")  # fmt: skip
    while stopped.step < 40:
        stopped._one_step()
    stopped.save_checkpoint()
    stopped.close()
    again = Trainer.resume_from_kept(tmp_path / "kept_40", tmp_path / "again", progress=False, tracker=False)
    assert not again.rebuild_report.same_platform and again.rebuild_report.differing == {"rescue": 0}
    again.train()
    again.close()
    total = runs["config"].total_steps
    _assert_same(_policy(tmp_path / "again", total), _policy(tmp_path / "straight", total), "policy")
    assert _rows(tmp_path / "again") == _rows(tmp_path / "straight")


def test_a_run_claimed_elsewhere_is_taken_over_only_when_asked(runs, tmp_path):
    kept = _copy_kept(runs, tmp_path)
    _claim(kept, machine="gone/0123")
    trainer = Trainer.resume_from_kept(kept, tmp_path / "fresh", take_over=True, progress=False, tracker=False)
    trainer.close()
    _claim(kept, machine="gone/0123", released=True)  # a clean stop there releases it: no take-over needed
    Trainer.resume_from_kept(kept, tmp_path / "again", progress=False, tracker=False).close()


def test_a_clone_of_this_machine_with_another_boot_is_another_machine(runs, tmp_path):
    # Virtual machines cloned from one image share the host name and /etc/machine-id; only the boot id tells a
    # replacement machine from the one whose unreleased claim it finds.
    boot = Path("/proc/sys/kernel/random/boot_id")
    if not boot.is_file():
        pytest.skip("no /proc/sys/kernel/random/boot_id on this platform")
    this = kept_state.machine_id()
    assert this.endswith("/" + boot.read_text().strip().replace("-", "")[:12])
    kept = _copy_kept(runs, tmp_path)
    _claim(kept, machine=this.rsplit("/", 1)[0] + "/000000000000", released=False)  # same image, another boot
    with pytest.raises(CheckpointError, match="is claimed by machine .* take it over if that machine is gone"):
        Trainer.resume_from_kept(kept, tmp_path / "fresh", progress=False, tracker=False)
    Trainer.resume_from_kept(kept, tmp_path / "fresh", take_over=True, progress=False, tracker=False).close()


def test_a_local_checkpoint_behind_the_kept_state_is_refused(runs, tmp_path):
    config = runs["config"]
    run, kept = tmp_path / "run", tmp_path / "kept"
    trainer = Trainer(config, run, progress=False, tracker=False, keep_to=kept)
    while trainer.step < 10:
        trainer._one_step()
    trainer.save_checkpoint()
    trainer.close()
    _claim(kept, step=20)  # the run went on to 20 elsewhere and its newer claim came back through git
    with pytest.raises(CheckpointError, match="moved on to 20"):
        train_or_resume(config, run, progress=False, keep_to=kept)


def test_train_or_resume_rebuilds_when_the_run_folder_is_gone(runs, tmp_path):
    kept = _copy_kept(runs, tmp_path)
    _, action = train_or_resume(runs["config"], tmp_path / "run", progress=False, keep_to=kept)
    assert action == "rebuilt"
    total = runs["config"].total_steps
    _assert_same(_policy(tmp_path / "run", total), _policy(runs["reference"], total), "policy")


def test_marl_train_resume_kept_needs_a_run_dir_and_refuses_in_one_line(runs, tmp_path, capsys):
    assert marl_train(["--resume-kept", str(runs["kept"])]) == 2
    assert "--resume-kept needs --run-dir" in capsys.readouterr().err
    kept = _copy_kept(runs, tmp_path)
    _truncate(kept)
    assert marl_train(["--resume-kept", str(kept), "--run-dir", str(tmp_path / "x"), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("marl-train:") and len(err.splitlines()) == 1 and not (tmp_path / "x").exists()


def test_tensors_are_stored_once_and_come_back_bit_for_bit():
    weights = torch.randn(300, 7)
    tree = {"online": weights, "target": weights.clone(), "steps": torch.tensor([3, -1], dtype=torch.int64),
            "half": torch.randn(5).to(torch.bfloat16), "nested": [{"w": weights}, 0.5, "name"]}  # fmt: skip
    packed, pool = pack_tensors(tree)
    assert len(pool) == 3  # the three copies of weights are one entry
    back = unpack_tensors(packed, pool)
    _assert_same(back["online"], weights)
    _assert_same(back["half"], tree["half"])
    _assert_same(back["steps"], tree["steps"])
    assert back["nested"][1:] == [0.5, "name"] and back["online"] is not back["target"]


def test_the_replay_plan_starts_each_worker_at_an_episode_before_the_window():
    log = DecisionLog()
    # Two workers; counts of stored transitions after each start.
    for worker, episode, step, stored in [(0, 0, 0, 0), (1, 0, 1, 0), (0, 1, 10, 8), (1, 1, 15, 12), (0, 2, 30, 27)]:
        log.record_start(worker, episode, step, {"lifting": stored})
    plan = log.plan({"lifting": 35}, capacity=24, workers=2)  # the window starts at transition 11
    assert plan.threshold == 10 and plan.first_index == {"lifting": 8}
    assert [(s.worker, s.episode) for s in plan.starts] == [(0, 1), (1, 0)]
    with pytest.raises(ValueError, match="holds 0 actions; got one for step 1"):
        log.record_action(1, 5)
    log.record_action(0, 5)
    again = DecisionLog.from_state_dict(log.state_dict())
    assert list(again.actions) == [5] and again.starts == log.starts
