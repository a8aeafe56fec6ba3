"""Learner throughput and memory, each figure beside the same run's baseline: the learner as it was first built.

    python -m benchmarks.bench_learner [--paper-updates N] [--fast-updates N] [--train-steps N] [--rounds N]
                                       [--workers 2] [--output PATH]

* Updates per second at batch 32 on the CPU (one full double-DQN step: three forward passes, one backward, the
  SGD step, sampling included) of ``paper`` and ``fast``, each in the baseline precision and layout (float32,
  contiguous) and in the current one (channels-last, bfloat16 autocast where the CPU has it natively). Goal: the
  ``paper`` network's CPU update at least 2x faster than its baseline. On CUDA, both networks with mixed precision.
* Training decisions per second, end to end, on ``lifting_4-small_empty-ours`` at the paper's update ratio (one
  batch-32 update every 4 decisions) with the ``fast`` network: the baseline path (the first CPU network
  ``fast_fullres``, float32, contiguous, sequential loop, one env in the learner's process, PyTorch on every core)
  against the current defaults, the overlapped loop, and more env workers. Configurations alternate in rounds and
  each keeps its best round, so a slow stretch of the shared machine hits all of them alike. Goal: the current
  defaults at least 3x the baseline.
* Where one training decision's time goes (the trainer's timed sections), for the baseline and the current path.
* Replay memory: 10,000 macro-transitions of a 5-channel lifting team (real observations from a random-action
  episode, cycled) in the compressed float16 buffer, against the reference's float32 arrays. Goal: at most 1/4.
"""

from __future__ import annotations

import argparse
import contextlib
import gc
import json
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator, Sequence
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np
import torch

import sim_env
from benchmarks.bench_env import machine_info
from marl_agents.config import train_config
from marl_agents.learner import TypeLearner
from marl_agents.memory import trim_heap
from marl_agents.networks import build_network
from marl_agents.replay import add_transitions, make_replay_buffer
from marl_agents.trainer import Trainer, learner_threads
from marl_agents.transitions import MacroTransition

DEFAULT_OUTPUT = Path("benchmarks/results/bench_learner.json")
REFERENCE_BUFFER_BYTES_C4 = 10_000 * 4 * 96 * 96 * 4  # float32 states, s and s' shared: about 1.5 GB
TRAINING_SPEEDUP_GOAL = 3.0
PAPER_UPDATE_SPEEDUP_GOAL = 2.0
SMOOTH_UPDATE_COST_GOAL = 2.0  # a whole-map CPU network's update against fast's, on the same machine
MEMORY_FRACTION_GOAL = 0.25
TRAINING_EXPERIMENT = "lifting_4-small_empty-ours"
CORES = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1

# The learner as first built: its network, float32, contiguous tensors, no overlap, one env in this process.
BASELINE = {"network": "fast_fullres", "amp": False, "channels_last": False, "overlap_updates": False,
            "torch_threads": CORES}  # fmt: skip
UPDATE_MODES = {"baseline": {"amp": False, "channels_last": False}, "current": {}}


def _rss_bytes() -> int:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def updates_per_second(network: str, device: torch.device, updates: int, threads: int = CORES,
                       **overrides: Any) -> float:  # fmt: skip
    """Full double-DQN updates per second at batch 32 on a 5-channel, 2-action-channel learner, on ``threads``
    PyTorch threads."""
    cfg = train_config("lifting_4-small_divider-ours", network=network, buffer_size=64, **overrides)
    torch.set_num_threads(threads)
    learner = TypeLearner("lifting", 5, 2, cfg, device)
    rng = np.random.default_rng(0)
    transitions = [
        MacroTransition("lifting_0", rng.random((5, 96, 96), np.float32), int(rng.integers(2 * 9216)), 0.1,
                        rng.random((5, 96, 96), np.float32), False, False, 30)
        for _ in range(64)
    ]  # fmt: skip
    learner.store(transitions)
    learner.update()  # warm-up (allocations, oneDNN primitives, cuDNN autotuning)
    if device.type == "cuda":
        torch.cuda.synchronize()
    start = time.perf_counter()
    for _ in range(updates):
        learner.update()
    if device.type == "cuda":
        torch.cuda.synchronize()
    return updates / (time.perf_counter() - start)


def update_gflop(network: str, in_channels: int = 5, action_channels: int = 2, batch: int = 32) -> float:
    """The arithmetic of one batch-``batch`` double-DQN update of ``network`` in GFLOP (a multiply-add counts 2):
    its three passes, one forward with its backward on the states and two forwards on the next states (the online
    network's argmax and the target's value), counted by ``torch.utils.flop_counter`` (convolutions and matrix
    products; the elementwise work is not counted)."""
    from torch.utils.flop_counter import FlopCounterMode

    net = build_network(network, in_channels, action_channels)
    x = torch.rand(batch, in_channels, 96, 96)
    with FlopCounterMode(display=False) as counter:
        net(x).sum().backward()
        with torch.no_grad():
            net(x)
            net(x)
    return counter.get_total_flops() / 1e9


def real_transitions(experiment: str, count: int, seed: int = 0) -> list[MacroTransition]:
    """Macro-transitions from a random-action episode (observations as the learner stores them)."""
    from marl_agents.transitions import MacroTransitionStitcher

    env = sim_env.parallel_env(experiment)
    rng = np.random.default_rng(seed)
    stitcher = MacroTransitionStitcher()
    out: list[MacroTransition] = []
    observations, infos = env.reset(seed=seed)
    while len(out) < count:
        agent = next(a for a, i in infos.items() if i["ready"])
        action = int(rng.integers(env.action_space(agent).n))
        stitcher.opened(agent, observations[agent], action)
        observations, rewards, terms, truncs, infos = env.step({agent: action})
        out += stitcher.step(rewards, terms, truncs, infos, observations.__getitem__)
        if any(terms.values()) or any(truncs.values()):
            stitcher.reset()
            observations, infos = env.reset(seed=seed + len(out))
    env.close()
    return out[:count]


def replay_memory(capacity: int = 10_000, distinct: int = 300) -> dict[str, Any]:
    experiment = "lifting_4-small_divider-ours"
    transitions = real_transitions(experiment, distinct)
    channels = transitions[0].state.shape[0]
    gc.collect()
    trim_heap()  # what earlier measurements freed must not shrink the process below the baseline later
    before = _rss_bytes()
    buffer = make_replay_buffer(capacity, 32)
    for start in range(0, capacity, 100):
        batch = [transitions[(start + i) % distinct] for i in range(100)]
        add_transitions(buffer, batch)
        if start % 200 == 0:
            trim_heap()  # as the trainer does (marl_agents/memory.py)
    gc.collect()
    trim_heap()
    used = _rss_bytes() - before
    # What the buffer itself holds: the compressed tensors' bytes.
    held = sum(v.untyped_storage().nbytes() for item in buffer.storage._storage for v in item.values())
    reference = REFERENCE_BUFFER_BYTES_C4 * channels / 4
    return {
        "experiment": experiment,
        "channels": channels,
        "transitions": len(buffer),
        "bytes": used,
        "mib": used / 2**20,
        "compressed_mib": held / 2**20,
        "reference_mib_float32": reference / 2**20,
        "fraction_of_reference": used / reference,
        "goal_fraction": MEMORY_FRACTION_GOAL,
        "meets_goal": used / reference <= MEMORY_FRACTION_GOAL,
    }


def training_speed(steps: int, **overrides: Any) -> dict[str, Any]:
    """Training decisions per second after a 40-decision warm-up (whose transitions fill the buffer), and the
    shares of the timed decision spent in each of the trainer's sections."""
    cfg = train_config(TRAINING_EXPERIMENT, warmup_decisions=40, total_decisions=steps, checkpoint_every=10**9,
                       **{"network": "fast", **overrides})  # fmt: skip
    with tempfile.TemporaryDirectory() as tmp:
        trainer = Trainer(cfg, Path(tmp), progress=False, tracker=False)
        try:
            while trainer.step < cfg.warmup_decisions:
                trainer._one_step()
            before = dict(trainer.timings)
            start = time.perf_counter()
            while trainer.step < cfg.total_steps:
                trainer._one_step()
            trainer._finish_updates()
            elapsed = time.perf_counter() - start
            sections = {k: v - before.get(k, 0.0) for k, v in trainer.timings.items()}
        finally:
            trainer.close()
    sections = {k: v for k, v in sections.items() if v > 0}
    sections["rest"] = max(0.0, elapsed - sum(sections.values()))
    return {"decisions": steps, "seconds": elapsed, "decisions_per_s": steps / elapsed, "threads": trainer.threads,
            "ms_per_decision": {k: 1000 * v / steps for k, v in sorted(sections.items())}}  # fmt: skip


@contextlib.contextmanager
def checkout(commit: str) -> Iterator[Path]:
    """A detached git worktree of ``commit`` in a temporary folder (removed afterwards)."""
    with tempfile.TemporaryDirectory(prefix="bench_learner_baseline_") as tmp:
        tree = Path(tmp) / "tree"
        subprocess.run(["git", "worktree", "add", "--detach", str(tree), commit], check=True, capture_output=True)
        try:
            yield tree
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(tree)], check=False, capture_output=True)


def training_speed_at(tree: Path, steps: int) -> dict[str, Any]:
    """The training measurement of the code in ``tree`` (an older commit), in a subprocess that imports it.

    The commit's own ``benchmarks.bench_learner.training_speed(workers, steps)`` runs: its network, precision,
    loop and env, one env worker, as that code did by default.
    """
    code = ("import json, sys; from benchmarks.bench_learner import training_speed; "
            f"print('RESULT ' + json.dumps(training_speed(1, {steps})))")  # fmt: skip
    env = {**os.environ, "PYTHONPATH": str(tree)}
    out = subprocess.run([sys.executable, "-c", code], cwd=tree, env=env, capture_output=True, text=True, check=True)
    line = next(line for line in out.stdout.splitlines() if line.startswith("RESULT "))
    row = json.loads(line.removeprefix("RESULT "))
    return {"decisions": steps, "seconds": row["seconds"], "decisions_per_s": row["decisions_per_s"],
            "threads": CORES, "ms_per_decision": {}}  # fmt: skip


def training_configurations(workers: Sequence[int], ray: bool = False) -> dict[str, dict[str, Any]]:
    configs = {"baseline": BASELINE, "current": {}, "overlapped": {"overlap_updates": True}}
    for n in workers:
        configs[f"current, {n} env workers"] = {"num_workers": n}
        if ray:
            configs[f"current, {n} env workers on Ray"] = {"num_workers": n, "workers_backend": "ray"}
    return configs


def ray_overheads(best: dict[str, dict[str, Any]], workers: Sequence[int]) -> dict[str, float]:
    """Milliseconds per training decision that Ray actors add over worker processes, per worker count."""
    out = {}
    for n in workers:
        process, actors = best.get(f"current, {n} env workers"), best.get(f"current, {n} env workers on Ray")
        if process and actors:
            out[f"{n} env workers"] = 1000 / actors["decisions_per_s"] - 1000 / process["decisions_per_s"]
    return out


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.bench_learner", description=__doc__.split("\n")[0])
    parser.add_argument("--paper-updates", type=int, default=2, help="timed paper-network updates per mode (CPU)")
    parser.add_argument("--fast-updates", type=int, default=20, help="timed fast-network updates per mode (CPU)")
    parser.add_argument("--train-steps", type=int, default=240, help="timed training decisions per round")
    parser.add_argument("--rounds", type=int, default=2, help="alternating rounds of the training configurations")
    parser.add_argument("--workers", type=int, nargs="*", default=[2], help="env worker counts to time as well")
    parser.add_argument(
        "--baseline-commit",
        metavar="REV",
        help="also time the training loop of this commit (a git worktree), as 'baseline commit REV'",
    )
    parser.add_argument("--ray-workers", action="store_true",
                        help="also time --workers with the env workers as Ray actors (needs Ray)")  # fmt: skip
    parser.add_argument("--output", type=Path, default=DEFAULT_OUTPUT)
    args = parser.parse_args(argv)
    cpu = torch.device("cpu")
    results: dict[str, Any] = {"updates_per_s": {}, "update_speedup": {}}
    rate = updates_per_second("fast_fullres", cpu, args.fast_updates, **UPDATE_MODES["baseline"])
    results["updates_per_s"]["fast_fullres/cpu/baseline"] = rate
    print(f"fast_fullres cpu baseline (the first CPU network as first run): {rate:.3f} updates/s", flush=True)
    for network, n in (("fast", args.fast_updates), ("paper", args.paper_updates)):
        for mode, overrides in UPDATE_MODES.items():
            rate = updates_per_second(network, cpu, n, **overrides)
            results["updates_per_s"][f"{network}/cpu/{mode}"] = rate
            print(f"{network:5s} cpu {mode:8s}: {rate:8.3f} updates/s ({1 / rate:.3f} s per batch-32 update)",
                  flush=True)  # fmt: skip
        ups = results["updates_per_s"]
        results["update_speedup"][network] = ups[f"{network}/cpu/current"] / ups[f"{network}/cpu/baseline"]
    print(f"paper network CPU update, current / baseline: {results['update_speedup']['paper']:.2f}x "
          f"(goal >= {PAPER_UPDATE_SPEEDUP_GOAL:.0f}x)", flush=True)  # fmt: skip
    # The CPU networks that see the whole map, against fast, in the current mode and in this one run.
    for network in ("fast_fullview", "smooth"):
        rate = updates_per_second(network, cpu, args.fast_updates)
        results["updates_per_s"][f"{network}/cpu/current"] = rate
        ratio = results["updates_per_s"]["fast/cpu/current"] / rate
        results.setdefault("update_cost_over_fast", {})[network] = ratio
        print(f"{network} cpu current: {rate:8.3f} updates/s ({1 / rate:.3f} s per batch-32 update, {ratio:.2f}x "
              f"fast's; whole-map goal <= {SMOOTH_UPDATE_COST_GOAL:.0f}x)", flush=True)  # fmt: skip
    if torch.cuda.is_available():
        gpu = torch.device("cuda")
        for network in ("fast", "paper"):
            rate = updates_per_second(network, gpu, 50, amp=True)
            results["updates_per_s"][f"{network}/cuda_amp"] = rate
            print(f"{network:5s} cuda: {rate:8.2f} updates/s (mixed precision)", flush=True)
    memory = replay_memory()
    results["replay_memory"] = memory
    print(f"replay: {memory['transitions']} transitions x {memory['channels']} channels: process memory grew by "
          f"{memory['mib']:.1f} MiB ({memory['compressed_mib']:.1f} MiB of compressed tensors) "
          f"= {memory['fraction_of_reference']:.3f} of the reference's {memory['reference_mib_float32']:.0f} MiB "
          f"(goal <= {MEMORY_FRACTION_GOAL})", flush=True)  # fmt: skip
    configs = training_configurations(args.workers, ray=args.ray_workers)
    best: dict[str, dict[str, Any]] = {}
    with contextlib.ExitStack() as stack:
        old_tree = stack.enter_context(checkout(args.baseline_commit)) if args.baseline_commit else None
        for round_ in range(args.rounds):
            if old_tree is not None:
                name = f"baseline commit {args.baseline_commit}"
                row = training_speed_at(old_tree, args.train_steps)
                print(f"round {round_ + 1}, {name}: {row['decisions_per_s']:.2f} decisions/s", flush=True)
                if name not in best or row["decisions_per_s"] > best[name]["decisions_per_s"]:
                    best[name] = {"configuration": name, "overrides": {}, **row}
            _time_round(round_, configs, args.train_steps, best)
    base = best["baseline"]["decisions_per_s"]
    for row in best.values():
        row["over_baseline"] = row["decisions_per_s"] / base
    results["training"] = list(best.values())
    results["training_speedup"] = best["current"]["over_baseline"]
    print(f"training decisions/s, current / baseline: {results['training_speedup']:.2f}x "
          f"(goal >= {TRAINING_SPEEDUP_GOAL:.0f}x)")  # fmt: skip
    if args.baseline_commit:
        old = best[f"baseline commit {args.baseline_commit}"]["decisions_per_s"]
        results["training_speedup_over_commit"] = best["current"]["decisions_per_s"] / old
        print(f"training decisions/s, current / commit {args.baseline_commit}: "
              f"{results['training_speedup_over_commit']:.2f}x (goal >= {TRAINING_SPEEDUP_GOAL:.0f}x)")  # fmt: skip
    if args.ray_workers:
        results["ray_worker_overhead_ms_per_decision"] = ray_overheads(best, args.workers)
        for name, ms in results["ray_worker_overhead_ms_per_decision"].items():
            print(f"Ray actors against worker processes, {name}: {ms:+.1f} ms per training decision")
    for name in ("baseline", "current"):
        shares = ", ".join(f"{k} {v:.1f}" for k, v in best[name]["ms_per_decision"].items())
        print(f"ms per training decision, {name}: {shares}")
    args.output.parent.mkdir(parents=True, exist_ok=True)
    payload = {"benchmark": "bench_learner", "timestamp": datetime.now(timezone.utc).isoformat(timespec="seconds"),
               "machine": {**machine_info(), "torch": torch.__version__, "cores": CORES,
                           "default_learner_threads": learner_threads(train_config(TRAINING_EXPERIMENT))},
               "goals": {"training_speedup": TRAINING_SPEEDUP_GOAL, "paper_update_speedup": PAPER_UPDATE_SPEEDUP_GOAL,
                         "memory_fraction": MEMORY_FRACTION_GOAL},
               "settings": vars(args) | {"output": str(args.output)}, "results": results}  # fmt: skip
    args.output.write_text(json.dumps(payload, indent=2) + "\n")
    print(f"wrote {args.output}")
    return 0


def _time_round(round_: int, configs: dict, steps: int, best: dict) -> None:
    for name, overrides in configs.items():
        row = training_speed(steps, **overrides)
        print(f"round {round_ + 1}, {name}: {row['decisions_per_s']:.2f} decisions/s ({row['threads']} torch threads)",
              flush=True)  # fmt: skip
        if name not in best or row["decisions_per_s"] > best[name]["decisions_per_s"]:
            best[name] = {"configuration": name, "overrides": overrides, **row}


if __name__ == "__main__":
    raise SystemExit(main())
