"""Run logs: one CSV row per episode and TensorBoard scalars (when TensorBoard is installed)."""

from __future__ import annotations

import csv
import os
from collections import deque
from pathlib import Path
from typing import Any

EPISODE_FIELDS = ("step", "worker", "episode", "objects", "simulated_ticks", "decisions", "robot_collisions",
                  "obstacle_collisions", "return", "epsilon", "loss", "td_error", "decisions_per_s")  # fmt: skip


class RunLogger:
    """Appends to ``episodes.csv`` in the run folder (kept across resumes) and writes TensorBoard events."""

    def __init__(self, run_dir: Path, tensorboard: bool = True, resume_step: int | None = None):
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
        self._tb = None
        if tensorboard:
            try:
                from torch.utils.tensorboard import SummaryWriter
            except ImportError:  # tensorboard is optional; the CSV has everything
                SummaryWriter = None  # noqa: N806
            if SummaryWriter is not None:
                self._tb = SummaryWriter(str(run_dir / "tensorboard"))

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
        if self._tb is not None:
            for key in ("objects", "simulated_ticks", "robot_collisions", "return", "epsilon", "loss", "td_error"):
                value = row.get(key)
                if isinstance(value, int | float):
                    self._tb.add_scalar(f"episode/{key}", value, row["step"])

    def replay_rows(self, rows: list[dict[str, str]]) -> None:
        """Show rows written before this logger (a run rebuilt from kept state) in TensorBoard and the progress."""
        for row in rows:
            self.recent_objects.append(float(row["objects"]))
            if self._tb is None:
                continue
            for key in ("objects", "simulated_ticks", "robot_collisions", "return", "epsilon", "loss", "td_error"):
                try:
                    self._tb.add_scalar(f"episode/{key}", float(row[key]), int(row["step"]))
                except (KeyError, ValueError):  # an empty cell (no loss before the first update)
                    continue

    def scalars(self, step: int, values: dict[str, float]) -> None:
        if self._tb is not None:
            for key, value in values.items():
                self._tb.add_scalar(key, value, step)

    def close(self) -> None:
        self._file.close()
        if self._tb is not None:
            self._tb.close()
