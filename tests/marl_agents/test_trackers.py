"""Experiment trackers (``logger=``) through TorchRL's loggers, each read back offline and held to ``episodes.csv``;
a tracker whose package is missing is refused in one line naming the extra."""

from __future__ import annotations

import csv
import importlib.util
from pathlib import Path

import pytest

from marl_agents import train as train_cli
from marl_agents.config import ConfigError, train_config
from marl_agents.logs import TRACKERS
from marl_agents.trainer import Trainer

EXPERIMENT = "rescue_1-small_empty-base"


def _train(run: Path, logger: str, before_close=None) -> list[dict[str, str]]:
    """A tiny run (several episodes of 8 decisions) with ``logger``; returns its episodes.csv rows.

    ``before_close(trainer)`` looks at the live tracker after training, before the run closes it."""
    config = train_config(EXPERIMENT, network="fast", total_decisions=24, warmup_decisions=6, batch_size=4,
                          buffer_size=32, checkpoint_every=24, logger=logger, env={"max_cycles": 8})  # fmt: skip
    trainer = Trainer(config, run, progress=False)
    try:
        trainer.train()
        if before_close is not None:
            before_close(trainer)
    finally:
        trainer.close()
    with (run / "episodes.csv").open(newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) >= 3
    return rows


def _column(rows, key):
    return [(int(r["step"]), float(r[key])) for r in rows if r[key] != ""]


def test_csv_logger_writes_torchrl_scalar_files_that_match_episodes_csv(tmp_path):
    rows = _train(tmp_path / "run", "csv")
    scalars = tmp_path / "run" / "csv" / "scalars"
    for key in ("objects", "return", "simulated_ticks"):
        with (scalars / "episode" / f"{key}.csv").open() as f:
            logged = [(int(step), float(value)) for step, value in csv.reader(f)]
        assert logged == _column(rows, key)
    assert (scalars / "train" / "rescue" / "loss.csv").is_file()  # the per-type update losses


def test_tensorboard_logger_writes_events_that_match_episodes_csv(tmp_path):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    rows = _train(tmp_path / "run", "tensorboard")
    events = EventAccumulator(str(tmp_path / "run" / "tensorboard"))
    events.Reload()
    logged = [(e.step, e.value) for e in events.Scalars("episode/objects")]
    assert logged == _column(rows, "objects")
    assert "train/rescue/loss" in events.Tags()["scalars"]


def test_wandb_offline_run_records_the_episodes_and_a_resume_reuses_the_run(tmp_path, monkeypatch):
    pytest.importorskip("wandb", reason="the wandb extra is not installed")
    from marl_agents.logs import WANDB_ID_FILE, RunLogger

    monkeypatch.setenv("WANDB_MODE", "offline")
    monkeypatch.setenv("WANDB_SILENT", "true")
    run = tmp_path / "run"
    seen = {}

    def read_the_run(trainer):  # W&B 0.32 has no Python reader of its offline files: its live run's summary
        experiment = trainer.logger.tracker.experiment
        seen.update(summary=dict(experiment.summary), config=dict(experiment.config), id=experiment.id)

    rows = _train(run, "wandb", read_the_run)
    assert seen["summary"]["episode/objects"] == float(rows[-1]["objects"])
    assert seen["summary"]["episode/return"] == float(rows[-1]["return"])
    assert seen["config"]["experiment"] == EXPERIMENT and seen["config"]["network"] == "fast"
    (offline,) = (run / "wandb").glob("offline-run-*")
    assert offline.name.endswith(seen["id"]) and (offline / f"run-{seen['id']}.wandb").stat().st_size > 0
    assert (run / WANDB_ID_FILE).read_text() == seen["id"]
    again = RunLogger(run, "wandb", resume_step=24, config={"experiment": EXPERIMENT})
    try:
        assert again.tracker.experiment.id == seen["id"]  # a resumed run logs into the same W&B run
    finally:
        again.close()


def test_mlflow_local_store_records_every_episode_and_the_config(tmp_path, monkeypatch):
    pytest.importorskip("mlflow", reason="the mlflow extra is not installed")
    from mlflow.tracking import MlflowClient

    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    run = tmp_path / "run"
    rows = _train(run, "mlflow")
    client = MlflowClient(tracking_uri=f"sqlite:///{(run / 'mlflow.db').resolve()}")
    (experiment,) = [e for e in client.search_experiments() if e.name == EXPERIMENT]
    (logged_run,) = client.search_runs([experiment.experiment_id])
    history = client.get_metric_history(logged_run.info.run_id, "episode/objects")
    assert [(m.step, m.value) for m in history] == _column(rows, "objects")
    assert logged_run.data.params["network"] == "fast"
    assert logged_run.info.status == "FINISHED"


@pytest.mark.parametrize(("logger", "extra"), [("wandb", "wandb"), ("mlflow", "mlflow"), ("tensorboard", "agents")])
def test_a_missing_tracker_package_is_refused_in_one_line_naming_the_extra(tmp_path, monkeypatch, capsys, logger,
                                                                          extra):  # fmt: skip
    module = TRACKERS[logger].module
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == module else real(name, *a))
    run = tmp_path / "run"
    status = train_cli.main([EXPERIMENT, f"logger={logger}", "--run-dir", str(run), "--no-progress"])
    err = capsys.readouterr().err.strip()
    assert status == 2
    assert err.count("\n") == 0 and f"logger={logger}" in err and f"spatial-intention-maps[{extra}]" in err
    assert not run.exists()  # refused before anything was built


def test_an_unknown_logger_lists_the_valid_ones():
    with pytest.raises(ConfigError, match=r"unknown logger 'wandbb'.*valid: tensorboard, wandb, mlflow, csv, none"):
        train_config(EXPERIMENT, logger="wandbb")
