"""Run logs: one CSV row per episode and TensorBoard scalars (when TensorBoard is installed)."""

from __future__ import annotations

import csv
from collections import deque
from pathlib import Path
from typing import Any

EPISODE_FIELDS = ("step", "worker", "episode", "objects", "simulated_ticks", "decisions", "robot_collisions",
                  "obstacle_collisions", "return", "epsilon", "loss", "td_error", "decisions_per_s")  # fmt: skip


class RunLogger:
    """Appends to ``episodes.csv`` in the run folder (kept across resumes) and writes TensorBoard events."""

    def __init__(self, run_dir: Path, tensorboard: bool = True):
        self.path = run_dir / "episodes.csv"
        new = not self.path.exists()
        self._file = self.path.open("a", newline="")
        self._csv = csv.DictWriter(self._file, fieldnames=EPISODE_FIELDS)
        if new:
            self._csv.writeheader()
        self.recent_objects: deque[float] = deque(maxlen=10)
        self._tb = None
        if tensorboard:
            try:
                from torch.utils.tensorboard import SummaryWriter
            except ImportError:  # tensorboard is optional; the CSV has everything
                SummaryWriter = None  # noqa: N806
            if SummaryWriter is not None:
                self._tb = SummaryWriter(str(run_dir / "tensorboard"))

    def episode(self, row: dict[str, Any]) -> None:
        self._csv.writerow({k: row.get(k, "") for k in EPISODE_FIELDS})
        self._file.flush()
        self.recent_objects.append(float(row["objects"]))
        if self._tb is not None:
            for key in ("objects", "simulated_ticks", "robot_collisions", "return", "epsilon", "loss", "td_error"):
                value = row.get(key)
                if isinstance(value, int | float):
                    self._tb.add_scalar(f"episode/{key}", value, row["step"])

    def scalars(self, step: int, values: dict[str, float]) -> None:
        if self._tb is not None:
            for key, value in values.items():
                self._tb.add_scalar(key, value, step)

    def close(self) -> None:
        self._file.close()
        if self._tb is not None:
            self._tb.close()
