"""benchmarks.replay_composition: an exported buffer counted by hand, and the command on a real checkpoint."""

from __future__ import annotations

import numpy as np
import pytest

from benchmarks import replay_composition as rc
from marl_agents.config import train_config
from marl_agents.replay import add_transitions, export_buffer, make_replay_buffer
from marl_agents.trainer import Trainer
from marl_agents.transitions import MacroTransition


def _transition(carrying: bool, channel: int, reward: float) -> MacroTransition:
    state = np.zeros((5, 96, 96), np.float32)
    state[1, 44:52, 44:52] = 1.0 if carrying else 0.5
    return MacroTransition("lifting_0", state, channel * 96 * 96 + 17, reward, state, False, False, 30)


def test_an_exported_buffer_is_counted_by_carrying_state_channel_and_reward():
    buffer = make_replay_buffer(8, 2)
    add_transitions(buffer, [_transition(True, 1, 1.2), _transition(True, 0, 0.3), _transition(True, 1, -1.0),
                             _transition(False, 1, 0.0), _transition(False, 0, -1.25)])  # fmt: skip
    got = rc.count(export_buffer(buffer), agents_channel=1)
    assert got["transitions"] == 5
    assert got["carrying"] == {"transitions": 3, "lift_or_drop_share": pytest.approx(2 / 3),
                               "reward_mean": pytest.approx(0.5 / 3), "positive": 2, "deliveries": 1,
                               "robot_collisions": 1,
                               "target_distance_px": pytest.approx(np.hypot(48, 31))}  # fmt: skip
    assert got["empty"]["transitions"] == 2 and got["empty"]["robot_collisions"] == 1
    assert got["empty"]["lift_or_drop_share"] == 0.5 and got["empty"]["positive"] == 0


def _tiny_run(experiment: str, run_dir) -> None:
    """20 decisions of ``experiment`` with a 16-transition buffer, checkpointed: a run folder to read."""
    config = train_config(experiment, network="fast", total_decisions=20, warmup_decisions=6, batch_size=4,
                          buffer_size=16, checkpoint_every=10, torch_threads=1, env={"max_cycles": 12})  # fmt: skip
    trainer = Trainer(config, run_dir, progress=False, tracker=False)
    trainer.train()
    trainer.close()


def test_the_command_reads_a_run_folder_and_refuses_a_folder_without_a_checkpoint(tmp_path, capsys):
    _tiny_run("lifting_1-small_empty-base", tmp_path / "run")
    assert rc.main([str(tmp_path / "run")]) == 0
    rows = [line for line in capsys.readouterr().out.splitlines() if line.startswith("| lifting |")]
    assert len(rows) == 2 and all("| 16 |" in row for row in rows)
    assert rc.main([str(tmp_path / "nothing")]) == 2
    assert "no checkpoint at" in capsys.readouterr().err


def test_a_pushers_buffer_never_carries_though_its_own_pixel_is_one():
    buffer = make_replay_buffer(8, 2)
    add_transitions(buffer, [_transition(True, 0, 0.2), _transition(True, 0, -1.0)])  # a pusher's own pixel: 1.0
    got = rc.count(export_buffer(buffer), agents_channel=1, kind="pushing")
    assert got["carrying"]["transitions"] == 0 and got["empty"]["transitions"] == 2
    assert got["empty"]["robot_collisions"] == 1 and got["empty"]["positive"] == 1


def test_the_command_reads_a_pushing_run_as_empty_states_only(tmp_path, capsys):
    _tiny_run("pushing_1-small_empty-base", tmp_path / "run")
    assert rc.main([str(tmp_path / "run"), "--json", str(tmp_path / "c.json")]) == 0
    rows = [line for line in capsys.readouterr().out.splitlines() if line.startswith("| pushing |")]
    assert [row.split(" | ")[3:5] for row in rows] == [["carrying", "0"], ["empty", "16"]]
