"""``python -m benchmarks.communication``: a tiny run, trained here under a noisy radio, evaluated over a grid."""

from __future__ import annotations

import json

import pytest

import sim_env
from benchmarks import communication
from marl_agents.config import ConfigError, parse_overrides, train_config
from marl_agents.trainer import Trainer
from sim_env.intention import CommunicationConfig

EXPERIMENT = "rescue_4-small_empty-ours"
TRAINED_RADIO = "env.communication={drop: 0.5, latency: 12}"


def test_training_under_a_noisy_channel_is_one_override_away():
    config = train_config(EXPERIMENT, network="fast", **parse_overrides([TRAINED_RADIO]))
    radio = sim_env.env_config(config.experiment, **config.env).communication
    assert radio == CommunicationConfig(drop=0.5, latency=12)
    with pytest.raises(ConfigError, match="unknown communication key 'drp'"):
        train_config(EXPERIMENT, **parse_overrides(["env.communication={drp: 0.3}"]))


def _tiny_run(run_dir, experiment, *overrides):
    values = parse_overrides([*overrides, "env.max_cycles=8", "env.partial_observations=false"])
    config = train_config(experiment, network="fast", total_decisions=12, warmup_decisions=4, batch_size=4,
                          buffer_size=16, checkpoint_every=8, **values)  # fmt: skip
    trainer = Trainer(config, run_dir, progress=False, tracker=False)
    try:
        trainer.train()
    finally:
        trainer.close()
    return run_dir


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    return _tiny_run(tmp_path_factory.mktemp("study") / "run", EXPERIMENT, TRAINED_RADIO)


def test_the_study_evaluates_a_run_over_the_grid_and_writes_json_table_and_figure(run, tmp_path):
    out = tmp_path / "study"
    argv = [str(run), "--drops", "0", "1", "--ranges", "inf", "0.5", "--radio", "{rebroadcast_period: 100}",
            "--episodes", "1", "--output", str(out), "--no-progress"]  # fmt: skip
    assert communication.main(argv) == 0
    result = json.loads((out / "communication.json").read_text())
    points = {(p["drop"], p["range"]): p for p in result["points"]}
    assert sorted(points, key=str) == sorted([(0.0, None), (0.0, 0.5), (1.0, None), (1.0, 0.5)], key=str)
    for (drop, range_m), p in points.items():
        # The run's training radio is kept (latency), the grid's drop and range and --radio set on top.
        assert p["radio"]["latency"] == 12 and p["radio"]["rebroadcast_period"] == 100
        assert p["radio"]["drop"] == drop and p["radio"]["range"] == range_m
        assert p["method"] == f"{EXPERIMENT} (trained: drop=0.5, latency=12)"
        assert p["objects_at_cutoff"] >= 0 and p["cutoff_ticks"] == result["cutoffs"]["rescue_4-small_empty"]
    assert points[(1.0, None)]["messages_received"] == 0 and points[(1.0, None)]["messages_lost"] > 0
    assert points[(0.0, None)]["messages_lost"] == 0 and points[(0.0, None)]["messages_received"] > 0
    table = (out / "communication.md").read_text()
    assert table.count(f"| {EXPERIMENT} (trained") == 4 and "| 0 | unlimited |" in table and "0.0 %" in table
    assert (out / "communication.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_radio_that_loses_every_message_is_evaluated_once_for_all_its_ranges(run, tmp_path, monkeypatch):
    calls = []
    real = communication.run_episodes
    monkeypatch.setattr(
        communication, "run_episodes", lambda config, *a, **k: calls.append(config) or real(config, *a, **k)
    )
    points = communication.evaluate_grid([run], [0.0, 1.0], [float("inf"), 0.5], {}, episodes=1, progress=False)
    radios = [c.env["communication"] for c in calls]
    assert [(r["drop"], r["range"]) for r in radios] == [(0.0, None), (0.0, 0.5), (1.0, None)]
    silent = [p for p in points if p["drop"] == 1.0]
    assert [p["range"] for p in silent] == [float("inf"), 0.5] and silent[0]["episodes"] == silent[1]["episodes"]
    assert silent[1]["radio"]["range"] == 0.5  # each point still names its own radio
    # Sharing is exact: evaluated on its own, the shorter range's point gives the same episodes.
    config = calls[-1].replace(env={**calls[-1].env, "communication": silent[1]["radio"]})
    _, policy, _ = communication.load_policy(run)
    assert real(config, policy, 1, 0, progress=False) == silent[0]["episodes"]


def test_only_what_cannot_change_a_delivery_is_left_out_of_the_key():
    lossy = CommunicationConfig(drop=0.5, range=0.5, line_of_sight=True).to_dict()
    assert communication.delivery_key(lossy) == lossy
    deaf = CommunicationConfig(drop=1.0, range=0.5, line_of_sight=True, latency=3).to_dict()
    assert communication.delivery_key(deaf) == {**deaf, "range": None, "line_of_sight": False}
    assert communication.delivery_key(deaf)["latency"] == 3


def test_the_study_refuses_bad_radio_fields(run, tmp_path, capsys):
    assert communication.main([str(run), "--radio", "{latncy: 3}", "--output", str(tmp_path)]) == 2
    assert "unknown communication key 'latncy'" in capsys.readouterr().err
    assert communication.main([str(run), "--radio", "{drop: 0.2}", "--output", str(tmp_path)]) == 2
    assert "use --drops" in capsys.readouterr().err


def test_a_run_that_cannot_hear_the_radio_is_evaluated_once_as_the_reference_line(run, tmp_path):
    base = _tiny_run(tmp_path / "base", "rescue_4-small_empty-base")
    assert communication.hears_the_radio(train_config(EXPERIMENT)) and communication.hears_the_radio(
        train_config("lifting_4-small_empty-history")
    )
    assert not communication.hears_the_radio(train_config("rescue_4-small_empty-base"))
    out = tmp_path / "study"
    argv = [str(run), str(base), "--drops", "0", "1", "--ranges", "inf", "0.5", "--episodes", "1",
            "--output", str(out), "--no-progress"]  # fmt: skip
    assert communication.main(argv) == 0
    result = json.loads((out / "communication.json").read_text())
    deaf = [p for p in result["points"] if p["experiment"] == "rescue_4-small_empty-base"]
    assert len(deaf) == 1 and len(result["points"]) == 5  # ours at 4 points, base once
    assert deaf[0]["hears_radio"] is False and deaf[0]["drop"] is None and deaf[0]["radio"] is None
    assert all(p["hears_radio"] for p in result["points"] if p is not deaf[0])
    # One cutoff per team and layout, over both methods (the paper's rule).
    assert list(result["cutoffs"]) == ["rescue_4-small_empty"]
    assert {p["cutoff_ticks"] for p in result["points"]} == {result["cutoffs"]["rescue_4-small_empty"]}
    table = (out / "communication.md").read_text()
    assert table.count("| rescue_4-small_empty-base | any | any |") == 1
    assert (out / "communication.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_written_study_is_redrawn_without_evaluating(run, tmp_path, capsys, monkeypatch):
    out = tmp_path / "study"
    argv = [
        str(run),
        "--drops",
        "0",
        "--ranges",
        "inf",
        "0.5",
        "--episodes",
        "1",
        "--output",
        str(out),
        "--no-progress",
    ]
    assert communication.main(argv) == 0
    table = (out / "communication.md").read_text()
    (out / "communication.md").unlink()
    (out / "communication.png").unlink()
    monkeypatch.setattr(communication, "run_episodes", lambda *a, **k: pytest.fail("redraw evaluated an episode"))
    assert communication.main(["--redraw", str(out / "communication.json")]) == 0
    assert (out / "communication.md").read_text() == table  # the unlimited range is read back as unlimited
    assert (out / "communication.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    capsys.readouterr()
    assert communication.main(["--redraw", str(out / "nothing.json")]) == 2
    assert "not a communication.json this tool wrote" in capsys.readouterr().err
    for wrong in (["--redraw", str(out / "communication.json"), str(run)], []):
        with pytest.raises(SystemExit):
            communication.main(wrong)
    err = capsys.readouterr().err
    assert "give no run folders with it" in err and "give run folders to evaluate, or --redraw JSON" in err
