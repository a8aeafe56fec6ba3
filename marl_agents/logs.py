"""Run logs: ``episodes.csv`` (one row per episode, the run's own record) and an experiment tracker through TorchRL's
loggers (``torchrl.record.loggers``): TensorBoard, Weights & Biases, MLflow or TorchRL's CSV files.

The tracker is chosen by the config's ``logger`` key; each lives in ``TRACKERS`` with the package it needs and the
extra that installs it, so a missing package is refused in one line naming the extra before a run starts.
``episodes.csv`` is written whatever the tracker (``marl-eval``, ``benchmarks.tables`` and the tests read it).
"""

from __future__ import annotations

import csv
import importlib.util
import os
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from marl_agents.errors import ConfigError
from sim_env.registry import Registry

EPISODE_FIELDS = ("step", "worker", "episode", "objects", "simulated_ticks", "decisions", "robot_collisions",
                  "obstacle_collisions", "return", "epsilon", "loss", "td_error", "decisions_per_s")  # fmt: skip
# The episode columns sent to the tracker as ``episode/<name>`` (the others are bookkeeping).
TRACKED_EPISODE_FIELDS = ("objects", "simulated_ticks", "robot_collisions", "obstacle_collisions", "return",
                          "epsilon", "loss", "td_error", "decisions_per_s")  # fmt: skip
PROJECT = "spatial-intention-maps"  # the W&B project when WANDB_PROJECT does not name one
WANDB_ID_FILE = "wandb_run_id"  # in the run folder: a resumed run goes on logging into the same W&B run


@dataclass(frozen=True)
class Tracker:
    """An experiment tracker: the module it imports, the extra that installs it, and how to open it for a run."""

    module: str
    """The import name whose absence refuses the tracker (checked with ``importlib.util.find_spec``)."""
    extra: str
    """The package extra that installs it (``pip install 'spatial-intention-maps[<extra>]'``)."""
    open: Callable[[Path, str, Mapping[str, Any]], Any]
    """``(run_dir, run_name, config) -> torchrl.record.loggers.Logger``."""
    close: Callable[[Any], None] = lambda logger: _close(logger)
    """Flush and close the logger at the end of the run."""


def _tensorboard(run_dir: Path, name: str, config: Mapping[str, Any]) -> Any:
    from torchrl.record.loggers import TensorboardLogger

    return TensorboardLogger(exp_name="tensorboard", log_dir=str(run_dir))  # events in <run>/tensorboard


def _csv(run_dir: Path, name: str, config: Mapping[str, Any]) -> Any:
    from torchrl.record.loggers import CSVLogger

    return CSVLogger(exp_name="csv", log_dir=str(run_dir))  # <run>/csv/scalars/<name>.csv


def _wandb(run_dir: Path, name: str, config: Mapping[str, Any]) -> Any:
    from torchrl.record.loggers import WandbLogger

    # W&B's own settings (WANDB_MODE=offline, WANDB_ENTITY, WANDB_PROJECT, an API key) stay the user's to set.
    id_file = run_dir / WANDB_ID_FILE
    run_id = id_file.read_text().strip() if id_file.is_file() else None
    project = os.environ.get("WANDB_PROJECT", PROJECT)
    logger = WandbLogger(exp_name=name, save_dir=str(run_dir), id=run_id, project=project, group=config["experiment"],
                         config=dict(config))  # fmt: skip
    if run_id is None:
        id_file.write_text(str(logger.experiment.id))
    return logger


def _mlflow(run_dir: Path, name: str, config: Mapping[str, Any]) -> Any:
    import mlflow
    from torchrl.record.loggers import MLFlowLogger

    # MLFLOW_TRACKING_URI (a server, a database) wins; else a local store in the run folder. MLflow 3.10 dropped the
    # plain-folder store, so the local one is an SQLite file (mlflow ui --backend-store-uri sqlite:///<that file>).
    uri = os.environ.get("MLFLOW_TRACKING_URI")
    local = {} if uri else {"artifact_location": (run_dir / "mlflow-artifacts").resolve().as_uri()}  # not ./mlruns
    uri = uri or f"sqlite:///{(run_dir / 'mlflow.db').resolve()}"
    logger = MLFlowLogger(exp_name=config["experiment"], tracking_uri=uri, tags={"run": name}, **local)
    # TorchRL's MLFlowLogger.log_hparams imports omegaconf, which MLflow does not install: MLflow's own call.
    mlflow.log_params({k: str(v) for k, v in config.items()})
    mlflow.set_tag("mlflow.runName", name)
    return logger


def _close_mlflow(logger: Any) -> None:
    import mlflow

    _close(logger)
    mlflow.end_run()  # TorchRL's MLFlowLogger leaves the run it started active (an ActiveRun has no close)


TRACKERS: Registry[Tracker | None] = Registry("logger", ConfigError)
TRACKERS.register("tensorboard", Tracker("tensorboard", "agents", _tensorboard))
TRACKERS.register("wandb", Tracker("wandb", "wandb", _wandb))
TRACKERS.register("mlflow", Tracker("mlflow", "mlflow", _mlflow, _close_mlflow))
TRACKERS.register("csv", Tracker("torchrl", "agents", _csv))
TRACKERS.register("none", None)  # episodes.csv only


def check_tracker(name: str) -> None:
    """Refuse a tracker whose package is not installed, in one line naming the extra that installs it."""
    tracker = TRACKERS[name]
    if tracker is not None and importlib.util.find_spec(tracker.module) is None:
        raise ConfigError(f"logger={name} needs the {tracker.module} package, which is not installed: "
                          f"pip install 'spatial-intention-maps[{tracker.extra}]'")  # fmt: skip


class RunLogger:
    """Appends to ``episodes.csv`` in the run folder (kept across resumes) and sends the same scalars to a tracker.

    ``tracker``: a ``TRACKERS`` name (``"none"``: the CSV only); ``config`` is what the tracker records as the run's
    hyperparameters (W&B's config, MLflow's params).
    """

    def __init__(self, run_dir: Path, tracker: str = "tensorboard", resume_step: int | None = None,
                 config: Mapping[str, Any] | None = None):  # fmt: skip
        check_tracker(tracker)
        self.path = run_dir / "episodes.csv"
        if resume_step is not None and self.path.exists():
            self._keep_rows_before(resume_step)
        new = not self.path.exists() or self.path.stat().st_size == 0  # a run killed before its header was written
        self._file = self.path.open("a", newline="")
        self._csv = csv.DictWriter(self._file, fieldnames=EPISODE_FIELDS)
        if new:
            self._csv.writeheader()
            self._file.flush()
        self.recent_objects: deque[float] = deque(maxlen=10)
        entry, self._tracker_name = TRACKERS[tracker], tracker
        config = dict(config or {"experiment": run_dir.name})
        try:
            self.tracker = None if entry is None else entry.open(run_dir, run_dir.name, config)
        except BaseException:
            self._file.close()
            raise

    def _keep_rows_before(self, step: int) -> None:
        """Drop the rows logged at or after ``step`` (after the checkpoint a run resumes from: it logs them again)."""
        with self.path.open(newline="") as f:
            rows = [row for row in csv.DictReader(f) if row.get("step", "").isdigit() and int(row["step"]) < step]
        tmp = self.path.with_name(f".{self.path.name}.tmp")
        with tmp.open("w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=EPISODE_FIELDS)
            writer.writeheader()
            writer.writerows({k: row.get(k, "") for k in EPISODE_FIELDS} for row in rows)
        os.replace(tmp, self.path)

    def episode(self, row: dict[str, Any]) -> None:
        self._csv.writerow({k: row.get(k, "") for k in EPISODE_FIELDS})
        self._file.flush()
        self.recent_objects.append(float(row["objects"]))
        self.scalars(row["step"], {f"episode/{key}": row.get(key) for key in TRACKED_EPISODE_FIELDS})

    def replay_rows(self, rows: list[dict[str, str]]) -> None:
        """Show rows written before this logger (a run rebuilt from kept state) in the tracker and the progress."""
        for row in rows:
            self.recent_objects.append(float(row["objects"]))
            values = {}
            for key in TRACKED_EPISODE_FIELDS:
                try:
                    values[f"episode/{key}"] = float(row[key])
                except (KeyError, ValueError):  # an empty cell (no loss before the first update)
                    continue
            self.scalars(int(row["step"]), values)

    def scalars(self, step: int, values: Mapping[str, Any]) -> None:
        """Numbers to the tracker at ``step`` (decisions); blanks (no update yet) are skipped."""
        if self.tracker is None:
            return
        for key, value in values.items():
            if isinstance(value, int | float) and not isinstance(value, bool):
                self.tracker.log_scalar(key, float(value), step=int(step))

    def close(self) -> None:
        self._file.close()
        if self.tracker is not None:
            TRACKERS[self._tracker_name].close(self.tracker)
            self.tracker = None


def _close(logger: Any) -> None:
    """Flush and close a TorchRL logger: its ``close()`` where it has one (TorchRL 0.15), else its experiment's own
    (W&B runs finish, TensorBoard writers and TorchRL's CSV files close)."""
    if callable(getattr(logger, "close", None)):
        logger.close()
        return
    for method in ("finish", "close"):
        if callable(getattr(logger.experiment, method, None)):
            getattr(logger.experiment, method)()
            return
