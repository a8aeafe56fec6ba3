"""The paper's sweep on Ray: each (experiment, seed) is a Ray task with declared resources; results gather here.

    python -m benchmarks.paper --preset rescue --seeds 5 network=fast --backend ray              # Ray on this machine
    python -m benchmarks.paper --preset rescue --seeds 5 network=fast --backend ray --address auto   # a running cluster

Storage: the run folders (``--runs-root``) must be a path every node sees, a shared filesystem (NFS, a cloud
volume; on one machine, any folder). A task whose worker or node dies is retried by Ray (``--retries``) on any node
and resumes from the checkpoint the dead attempt left there. Result files come back to the driver through Ray and are
written only by the driver, once per (experiment, seed), into ``--results``; runs whose result file exists are not
submitted at all. Every node must run the driver's commit of this repository (a task that finds another commit fails
with an error that says so).

Resources per task: ``num_cpus`` = the run's torch threads (at least 1; Ray sets ``OMP_NUM_THREADS`` to the task's
CPUs, which ``torch_threads=0`` then follows) plus its env worker processes, ``num_gpus`` = 1 when the run's device is
``cuda``. Progress lines say how many runs are done, running (and on which nodes), waiting
and failed.
"""

from __future__ import annotations

import json
import os
import time
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import ray

from benchmarks.paper_layout import result_path
from benchmarks.paper_runs import git_commit, network_for, refuse_another_method, train_and_evaluate, write_result
from marl_agents.config import TrainConfig, train_config
from marl_agents.trainer import uses_worker_processes

PROGRESS_EVERY_S = 30.0


def run_resources(config: TrainConfig) -> dict[str, float]:
    """The Ray resources one training run declares: its torch threads and env workers, and a GPU if it uses one."""
    # A single env steps in the learner's process; Ray-actor workers declare their own CPUs.
    local = uses_worker_processes(config) and config.workers_backend == "process"
    workers = config.num_workers if local else 0
    return {
        "num_cpus": float(max(1, config.torch_threads) + workers),
        "num_gpus": 1.0 if str(config.device).startswith("cuda") else 0.0,
    }


def attempt_path(runs_root: Path, experiment: str, network: str, seed: int) -> Path:
    """Where a task records the node its latest attempt runs on (beside the run folders, on the shared storage)."""
    return Path(runs_root) / ".ray" / f"{experiment}.{network}.seed_{seed}.json"


@ray.remote
def _run(experiment: str, seed: int, overrides: dict[str, Any], runs_root: str, episodes: int | None,
         driver_commit: str | None) -> dict[str, Any]:  # fmt: skip
    commit = git_commit()["commit"]
    node = ray.get_runtime_context().get_node_id()
    if driver_commit and commit and commit != driver_commit:
        raise RuntimeError(f"node {node} runs commit {commit}, the driver {driver_commit}: install the same commit "
                           "on every node")  # fmt: skip
    marker = attempt_path(Path(runs_root), experiment, network_for(experiment, overrides), seed)
    marker.parent.mkdir(parents=True, exist_ok=True)
    attempt = {"node_id": node, "node_ip": ray.util.get_node_ip_address(), "pid": os.getpid(), "started": time.time()}
    marker.write_text(json.dumps(attempt) + "\n")
    result = train_and_evaluate(experiment, seed, overrides, Path(runs_root), episodes, progress=False)
    result["ray"] = {"node_id": node, "node_ip": ray.util.get_node_ip_address()}
    return result


@dataclass
class SweepReport:
    """What a sweep did: result files written, runs skipped as already finished, runs that failed (with why)."""

    written: list[Path] = field(default_factory=list)
    skipped: list[tuple[str, int]] = field(default_factory=list)
    failed: list[tuple[str, int, str]] = field(default_factory=list)


Job = tuple[str, int]  # (experiment, seed)


def attempt_nodes(runs_root: Path, jobs: Sequence[Job], overrides: dict[str, Any]) -> dict[Job, str]:
    """The node of each job's latest attempt, for the jobs that have started (read from the attempt records)."""
    out = {}
    for experiment, seed in jobs:
        path = attempt_path(runs_root, experiment, network_for(experiment, overrides), seed)
        try:
            out[(experiment, seed)] = json.loads(path.read_text())["node_id"]
        except (OSError, ValueError, KeyError):
            continue  # not started yet (or its record is being written)
    return out


def run_sweep(jobs: Sequence[tuple[str, int]], overrides: dict[str, Any], runs_root: Path, results_root: Path,
              episodes: int | None = None, address: str | None = None, retries: int = 3,
              progress_every_s: float = PROGRESS_EVERY_S) -> SweepReport:  # fmt: skip
    """Run ``jobs`` as Ray tasks (connecting to ``address``, or starting Ray here when None and none is running)."""
    report = SweepReport()
    if not ray.is_initialized():
        ray.init(address=address, include_dashboard=False)
    driver_commit = git_commit()["commit"]
    pending: dict[ray.ObjectRef, tuple[str, int]] = {}
    for experiment, seed in jobs:
        done = result_path(results_root, experiment, network_for(experiment, overrides), seed)
        if done.is_file():
            refuse_another_method(done, train_config(experiment, **{**overrides, "seed": seed}))
            report.skipped.append((experiment, seed))
            print(f"[done] {done}")
            continue
        resources = run_resources(train_config(experiment, **{**overrides, "seed": seed}))
        options = {"name": f"{experiment} seed {seed}", "max_retries": retries, "retry_exceptions": False}
        ref = _run.options(**resources, **options).remote(
            experiment, seed, overrides, str(Path(runs_root).resolve()), episodes, driver_commit
        )
        pending[ref] = (experiment, seed)
    total, last_line = len(pending), 0.0
    while pending:
        ready, _ = ray.wait(list(pending), num_returns=1, timeout=progress_every_s)
        for ref in ready:
            experiment, seed = pending.pop(ref)
            try:
                report.written.append(write_result(results_root, ray.get(ref)))
            except (ray.exceptions.RayError, OSError) as error:
                report.failed.append((experiment, seed, f"{type(error).__name__}: {error}"))
                print(f"[failed] {experiment} seed {seed}: {type(error).__name__}: {str(error)[:500]}")
        if pending and time.monotonic() - last_line >= progress_every_s:
            last_line = time.monotonic()
            nodes = Counter(node[:8] for node in attempt_nodes(runs_root, list(pending.values()), overrides).values())
            where = ", ".join(f"{n} on node {node}" for node, n in sorted(nodes.items())) or "none yet"
            print(f"[ray] {len(report.written)}/{total} done, {sum(nodes.values())} running ({where}), "
                  f"{len(pending) - sum(nodes.values())} waiting, {len(report.failed)} failed", flush=True)  # fmt: skip
    print(f"[ray] sweep finished: {len(report.written)} written, {len(report.skipped)} already done, "
          f"{len(report.failed)} failed")  # fmt: skip
    return report
