"""Learner throughput and memory: updates per second of ``paper`` and ``fast``, replay memory, training speed.

    python -m benchmarks.bench_learner [--paper-updates N] [--fast-updates N] [--train-steps N]
                                       [--workers 1 2 4] [--output PATH]

* Updates per second at batch 32: one full double-DQN step (three forward passes, one backward, the SGD step) of
  each network on the CPU, and on the GPU when there is one (with mixed precision). Goal: ``fast`` at least 20x
  ``paper`` per update.
* Replay memory: 10,000 macro-transitions of a 5-channel lifting team (``lifting_4-small_divider-ours``; real
  observations from a random-action episode, cycled) in the compressed float16 buffer, against the reference's
  float32 arrays (1.5 GB at C = 4, 1.84 GB at C = 5). Goal: at most a quarter of the reference.
* Training decisions per second, end to end (env, acting, stitching, updates every 4 decisions) with 1, 2 and N env
  workers on ``lifting_4-small_empty-ours`` with the ``fast`` network.
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import tempfile
import time
from collections.abc import Sequence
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
from marl_agents.replay import add_transitions, make_replay_buffer
from marl_agents.train import Trainer
from marl_agents.transitions import MacroTransition

DEFAULT_OUTPUT = Path("benchmarks/results/bench_learner.json")
REFERENCE_BUFFER_BYTES_C4 = 10_000 * 4 * 96 * 96 * 4  # float32 states, s and s' shared: about 1.5 GB
FAST_SPEEDUP_GOAL = 20.0
MEMORY_FRACTION_GOAL = 0.25


def _rss_bytes() -> int:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def updates_per_second(network: str, device: torch.device, updates: int, amp: bool = True) -> float:
    """Full double-DQN updates per second at batch 32 on a 5-channel, 2-action-channel learner."""
    cfg = train_config("lifting_4-small_divider-ours", network=network, amp=amp, buffer_size=64)
    learner = TypeLearner("lifting", 5, 2, cfg, device)
    rng = np.random.default_rng(0)
    transitions = [
        MacroTransition("lifting_0", rng.random((5, 96, 96), np.float32), int(rng.integers(2 * 9216)), 0.1,
                        rng.random((5, 96, 96), np.float32), False, False, 30)
        for _ in range(64)
    ]  # fmt: skip
    learner.store(transitions)
    learner.update()  # warm-up (allocations, cuDNN autotuning)
    if device.type == "cuda":
        torch.cuda.synchronize()
    start = time.perf_counter()
    for _ in range(updates):
        learner.update()
    if device.type == "cuda":
        torch.cuda.synchronize()
    return updates / (time.perf_counter() - start)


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


def training_speed(workers: int, steps: int) -> dict[str, Any]:
    """End-to-end training decisions per second after a 40-step warm-up, ``fast`` network, updates every 4."""
    cfg = train_config("lifting_4-small_empty-ours", network="fast", num_workers=workers, warmup_decisions=40,
                       total_decisions=steps, checkpoint_every=10**9)  # fmt: skip
    with tempfile.TemporaryDirectory() as tmp:
        trainer = Trainer(cfg, Path(tmp), progress=False, tensorboard=False)
        try:
            while trainer.step < cfg.warmup_decisions:
                trainer._one_step()
            start = time.perf_counter()
            while trainer.step < cfg.total_steps:
                trainer._one_step()
            elapsed = time.perf_counter() - start
        finally:
            trainer.close()
    return {"workers": workers, "decisions": steps, "seconds": elapsed, "decisions_per_s": steps / elapsed}


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.bench_learner", description=__doc__.split("\n")[0])
    parser.add_argument("--paper-updates", type=int, default=2, help="timed paper-network updates (CPU)")
    parser.add_argument("--fast-updates", type=int, default=20, help="timed fast-network updates (CPU)")
    parser.add_argument("--train-steps", type=int, default=120, help="timed training decisions per worker count")
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2, 4], help="env worker counts to time")
    parser.add_argument("--output", type=Path, default=DEFAULT_OUTPUT)
    args = parser.parse_args(argv)
    cpu = torch.device("cpu")
    results: dict[str, Any] = {"updates_per_s": {}}
    for network, n in (("fast", args.fast_updates), ("paper", args.paper_updates)):
        rate = updates_per_second(network, cpu, n)
        results["updates_per_s"][f"{network}/cpu"] = rate
        print(f"{network:5s} cpu : {rate:8.3f} updates/s ({1 / rate:.3f} s per batch-32 update)", flush=True)
    speedup = results["updates_per_s"]["fast/cpu"] / results["updates_per_s"]["paper/cpu"]
    results["fast_over_paper_cpu"] = speedup
    print(f"fast / paper per update on the CPU: {speedup:.1f}x (goal >= {FAST_SPEEDUP_GOAL:.0f}x)", flush=True)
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
    results["training"] = []
    for workers in args.workers:
        row = training_speed(workers, args.train_steps)
        results["training"].append(row)
        print(f"training, {workers} env worker(s): {row['decisions_per_s']:.2f} decisions/s", flush=True)
    args.output.parent.mkdir(parents=True, exist_ok=True)
    payload = {"benchmark": "bench_learner", "timestamp": datetime.now(timezone.utc).isoformat(timespec="seconds"),
               "machine": {**machine_info(), "torch": torch.__version__, "threads": torch.get_num_threads()},
               "settings": vars(args) | {"output": str(args.output)}, "results": results}  # fmt: skip
    args.output.write_text(json.dumps(payload, indent=2) + "\n")
    print(f"wrote {args.output}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
