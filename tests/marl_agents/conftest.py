"""Fixtures of the learner's tests: a tiny trained run, made once per test session."""

from __future__ import annotations

from pathlib import Path

import pytest

INSPECTED_EXPERIMENT = "rescue_1-small_empty-base"


@pytest.fixture(scope="session")
def tiny_run(tmp_path_factory) -> Path:
    """A run folder of ``rescue_1-small_empty-base`` with the fast network after 8 decisions (four updates): a
    real policy snapshot to load, not one that has learned anything."""
    from marl_agents.config import train_config
    from marl_agents.trainer import Trainer

    run = tmp_path_factory.mktemp("tiny_run")
    config = train_config(INSPECTED_EXPERIMENT, network="fast", total_decisions=8, warmup_decisions=4, batch_size=4,
                          buffer_size=32, checkpoint_every=8, target_update_every=5)  # fmt: skip
    Trainer(config, run, progress=False, tracker=False).train()
    return run
