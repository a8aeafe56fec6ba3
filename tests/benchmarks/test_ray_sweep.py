"""The paper's sweep on a real local Ray cluster (a head and a second node on this machine): the second node dies
mid-run, Ray retries its run on the head, the run resumes from its checkpoint, and every result arrives once; then a
short training whose env workers are Ray actors on two nodes."""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path

import pytest

ray = pytest.importorskip("ray")

from ray.cluster_utils import Cluster  # noqa: E402

from benchmarks import ray_sweep  # noqa: E402
from marl_agents.config import parse_overrides, train_config  # noqa: E402
from marl_agents.trainer import Trainer  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
JOBS = [("rescue_4-small_empty-base", 0), ("rescue_4-small_empty-ours", 0)]
TINY = parse_overrides(["network=fast", "total_decisions=120", "warmup_decisions=8", "batch_size=4",
                        "buffer_size=64", "checkpoint_every=8", "torch_threads=1", "env.max_cycles=40"])  # fmt: skip


def test_resources_follow_the_run_settings():
    config = train_config("rescue_4-small_empty-ours", **TINY)
    assert ray_sweep.run_resources(config) == {"num_cpus": 1.0, "num_gpus": 0.0}
    workers = train_config("rescue_4-small_empty-ours", **{**TINY, "num_workers": 3, "torch_threads": 2})
    assert ray_sweep.run_resources(workers) == {"num_cpus": 5.0, "num_gpus": 0.0}
    gpu = train_config("rescue_4-small_empty-ours", **{**TINY, "device": "cuda"})
    assert ray_sweep.run_resources(gpu)["num_gpus"] == 1.0


def test_a_sweep_survives_its_second_node_dying(tmp_path, monkeypatch):
    monkeypatch.setenv("PYTHONPATH", str(ROOT))  # the nodes' workers import benchmarks from this checkout
    runs, results = tmp_path / "runs", tmp_path / "results"
    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1})
    second = cluster.add_node(num_cpus=1)
    ray.init(address=cluster.address, include_dashboard=False, log_to_driver=False)
    reports: list = []
    try:
        sweep = threading.Thread(target=lambda: reports.append(
            ray_sweep.run_sweep(JOBS, TINY, runs, results, episodes=1, progress_every_s=1.0)))  # fmt: skip
        sweep.start()
        victim = None
        deadline = time.monotonic() + 240
        while victim is None and time.monotonic() < deadline:  # the run on the second node, once it checkpointed
            for (experiment, seed), node in ray_sweep.attempt_nodes(runs, JOBS, TINY).items():
                if node == second.node_id and (runs / experiment / "fast" / f"seed_{seed}" / "checkpoint.pt").is_file():
                    victim = experiment
            time.sleep(0.2)
        assert victim is not None, "no run checkpointed on the second node in time"
        cluster.remove_node(second)  # kills the node's raylet and its workers mid-run
        sweep.join(timeout=600)
        assert not sweep.is_alive()
        # A short training whose two env workers are Ray actors, one on the head and one on a new second node.
        third = cluster.add_node(num_cpus=1)
        cluster.wait_for_nodes()
        config = train_config("rescue_1-small_empty-base", **{**TINY, "total_decisions": 16, "num_workers": 2,
                                                                "workers_backend": "ray"})  # fmt: skip
        trainer = Trainer(config, tmp_path / "ray_workers", progress=False, tracker=False)
        try:
            nodes = set(trainer.pool.workers.nodes)
            trainer.train()
        finally:
            trainer.close()
        assert nodes == {cluster.head_node.node_id, third.node_id}
        assert (tmp_path / "ray_workers" / "policies").is_dir()
    finally:
        ray.shutdown()
        cluster.shutdown()
    (report,) = reports
    assert report.failed == [] and report.skipped == []
    assert sorted(p.name for p in report.written) == ["seed_0.json", "seed_0.json"]  # each run written once
    assert sorted(p.parent.parent.name for p in report.written) == sorted(e for e, _ in JOBS)
    assert {p.parent.name for p in report.written} == {"fast"}
    retried = json.loads((results / victim / "fast" / "seed_0.json").read_text())
    assert retried["train"]["action"] == "resumed"  # the retry continued from the dead attempt's checkpoint
    assert retried["ray"]["node_id"] != second.node_id
    assert retried["train"]["decisions"] == 128
    assert ray_sweep.attempt_nodes(runs, JOBS, TINY)[(victim, 0)] != second.node_id  # its last attempt ran elsewhere
