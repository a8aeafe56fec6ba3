"""Fixtures shared by every test package (the scenario helpers themselves are ``sim_env.testing``'s)."""

from __future__ import annotations

import os

import pytest

from sim_env.testing import Scenario


def pytest_configure(config):
    """Under pytest-xdist, pin each worker to its share of the cores before anything imports torch: the trainer
    and PyTorch size their thread pools from the affinity, so two workers on two cores run one thread each instead
    of oversubscribing them (PyTorch's threads collapse when cores are shared)."""
    worker, count = os.environ.get("PYTEST_XDIST_WORKER"), os.environ.get("PYTEST_XDIST_WORKER_COUNT")
    if worker is None or count is None or not hasattr(os, "sched_setaffinity"):
        return
    cores = sorted(os.sched_getaffinity(0))
    index, count = int(worker.removeprefix("gw")), int(count)
    if count <= len(cores):
        mine = cores[index::count]
        os.sched_setaffinity(0, mine)
        os.environ["OMP_NUM_THREADS"] = str(len(mine))  # for the OpenMP runtime and any subprocess


@pytest.fixture
def scenario():
    made = []

    def make(*args, **kwargs) -> Scenario:
        s = Scenario(*args, **kwargs)
        made.append(s)
        return s

    yield make
    for s in made:
        s.env.close()
