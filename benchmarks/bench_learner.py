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
from marl_agents.trainer import Trainer, learner_threads
from marl_agents.transitions import MacroTransition

DEFAULT_OUTPUT = Path("benchmarks/results/bench_learner.json")
REFERENCE_BUFFER_BYTES_C4 = 10_000 * 4 * 96 * 96 * 4  # float32 states, s and s' shared: about 1.5 GB
TRAINING_SPEEDUP_GOAL = 3.0
PAPER_UPDATE_SPEEDUP_GOAL = 2.0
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


def updates_per_second(network: str, device: torch.device, updates: int, **overrides: Any) -> float:
    """Full double-DQN updates per second at batch 32 on a 5-channel, 2-action-channel learner."""
    cfg = train_config("lifting_4-small_divider-ours", network=network, buffer_size=64, **overrides)
    torch.set_num_threads(CORES)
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
        trainer = Trainer(cfg, Path(tmp), progress=False, tensorboard=False)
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


def training_configurations(workers: Sequence[int]) -> dict[str, dict[str, Any]]:
    configs = {"baseline": BASELINE, "current": {}, "overlapped": {"overlap_updates": True}}
    for n in workers:
        configs[f"current, {n} env workers"] = {"num_workers": n}
    return configs


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.bench_learner", description=__doc__.split("\n")[0])
    parser.add_argument("--paper-updates", type=int, default=2, help="timed paper-network updates per mode (CPU)")
    parser.add_argument("--fast-updates", type=int, default=20, help="timed fast-network updates per mode (CPU)")
    parser.add_argument("--train-steps", type=int, default=240, help="timed training decisions per round")
    parser.add_argument("--rounds", type=int, default=2, help="alternating rounds of the training configurations")
    parser.add_argument("--workers", type=int, nargs="*", default=[2], help="env worker counts to time as well")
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
    configs = training_configurations(args.workers)
    best: dict[str, dict[str, Any]] = {}
    for round_ in range(args.rounds):
        for name, overrides in configs.items():
            row = training_speed(args.train_steps, **overrides)
            print(f"round {round_ + 1}, {name}: {row['decisions_per_s']:.2f} decisions/s "
                  f"({row['threads']} torch threads)", flush=True)  # fmt: skip
            if name not in best or row["decisions_per_s"] > best[name]["decisions_per_s"]:
                best[name] = {"configuration": name, "overrides": overrides, **row}
    base = best["baseline"]["decisions_per_s"]
    for row in best.values():
        row["over_baseline"] = row["decisions_per_s"] / base
    results["training"] = list(best.values())
    results["training_speedup"] = best["current"]["over_baseline"]
    print(f"training decisions/s, current / baseline: {results['training_speedup']:.2f}x "
          f"(goal >= {TRAINING_SPEEDUP_GOAL:.0f}x)")  # fmt: skip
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


if __name__ == "__main__":
    raise SystemExit(main())
