"""What portable numerics cost: env decisions and learner updates per second, native against portable, one run.

    python -m benchmarks.bench_numerics [--decisions 300] [--updates 20] [--rounds 2] [--torch-threads N]
        [--output FILE]

``numerics=portable`` (``marl_agents.numerics``) pins NumPy, OpenCV, numba, PyTorch, oneDNN and MKL to their AVX2
code and the updates to float32, so that a run computes the same on every x86-64 CPU model. Each measurement runs in
a child process (the pins are read when the libraries load), native and portable alternating over ``--rounds``:
random-action decisions of ``lifting_4-small_empty-ours`` (the env alone), and batch-32 double-DQN updates of the
networks a CPU run uses (on ``--torch-threads``, default as many as the machine has cores; the campaign's runs use
one each). Each network's update is also given as arithmetic throughput: its GFLOP (``bench_learner.update_gflop``)
times the updates per second, to compare with what one core can do. It prints each figure with the portable /
native ratio and writes them as JSON. On a CPU without AVX-512 and without native bfloat16 the pins change nothing,
and the ratios are about 1.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path

EXPERIMENT = "lifting_4-small_empty-ours"
NETWORKS = ("fast", "smooth_ego")
DEFAULT_OUTPUT = Path("benchmarks/results/bench_numerics.json")
CORES = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def measure(decisions: int, updates: int, threads: int) -> dict:
    """This process's figures (run in a child: native or portable as it was started)."""
    import numpy as np
    import torch

    import sim_env
    from benchmarks.bench_learner import update_gflop, updates_per_second
    from marl_agents.provenance import numerics_platform

    env = sim_env.parallel_env(EXPERIMENT)
    rng = np.random.default_rng(0)
    _, infos = env.reset(seed=0)
    start = time.perf_counter()
    for _ in range(decisions):
        agent = next(a for a, i in infos.items() if i["ready"])
        _, _, terms, truncs, infos = env.step({agent: int(rng.integers(env.action_space(agent).n))})
        if any(terms.values()) or any(truncs.values()):
            _, infos = env.reset(seed=1)
    env_rate = decisions / (time.perf_counter() - start)
    env.close()
    result = {"platform": numerics_platform(), "env_decisions_per_s": env_rate}
    for network in NETWORKS:
        rate = updates_per_second(network, torch.device("cpu"), updates, threads=threads)
        result[f"{network}_updates_per_s"] = rate
        result[f"{network}_update_gflop_per_s"] = rate * update_gflop(network)
    return result


def _child(mode: str, decisions: int, updates: int, threads: int) -> dict:
    command = [sys.executable, "-m", "benchmarks.bench_numerics", "--child", str(decisions), str(updates),
               str(threads)]  # fmt: skip
    if mode == "portable":
        command = [sys.executable, "-m", "marl_agents.numerics", *command]
    done = subprocess.run(command, capture_output=True, text=True, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def run(decisions: int, updates: int, rounds: int, threads: int) -> dict:
    from benchmarks.bench_learner import update_gflop

    samples: dict[str, list[dict]] = {"native": [], "portable": []}
    for r in range(rounds):
        for mode in ("native", "portable") if r % 2 == 0 else ("portable", "native"):
            samples[mode].append(_child(mode, decisions, updates, threads))
            print(f"round {r + 1}/{rounds} {mode}: {samples[mode][-1]}", file=sys.stderr, flush=True)
    keys = [k for k in samples["native"][0] if k != "platform"]
    median = {mode: {k: statistics.median(s[k] for s in runs) for k in keys} for mode, runs in samples.items()}
    from marl_agents.provenance import cpu_model, git_commit

    return {"cpu": cpu_model(), "platforms": {m: runs[0]["platform"] for m, runs in samples.items()},
            "code": git_commit(), "decisions": decisions, "updates": updates, "rounds": rounds,
            "torch_threads": threads, "update_gflop": {n: update_gflop(n) for n in NETWORKS}, "median": median,
            "portable_over_native": {k: median["portable"][k] / median["native"][k] for k in keys},
            "samples": samples}  # fmt: skip


def format_table(result: dict) -> str:
    rows = ["| figure | native | portable | portable / native |", "|---|---|---|---|"]
    for key, ratio in result["portable_over_native"].items():
        rows.append(f"| {key} | {result['median']['native'][key]:.2f} | {result['median']['portable'][key]:.2f} | "
                    f"{ratio:.2f} |")  # fmt: skip
    return "\n".join(rows)


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["--child"]:
        print(json.dumps(measure(int(argv[1]), int(argv[2]), int(argv[3]))))
        return 0
    parser = argparse.ArgumentParser(prog="python -m benchmarks.bench_numerics", description=__doc__.split("\n\n")[0])
    parser.add_argument("--decisions", type=int, default=300, help="random-action env decisions per child")
    parser.add_argument("--updates", type=int, default=20, help="timed updates per network per child")
    parser.add_argument("--rounds", type=int, default=2, help="native / portable pairs, alternating order")
    parser.add_argument("--torch-threads", type=int, default=CORES, help="PyTorch threads of the updates "
                        "(default: the machine's cores, %(default)s)")  # fmt: skip
    parser.add_argument("--output", type=Path, default=DEFAULT_OUTPUT)
    args = parser.parse_args(argv)
    for name in ("decisions", "updates", "rounds", "torch_threads"):
        if getattr(args, name) < 1:
            parser.error(f"--{name.replace('_', '-')} must be at least 1, got {getattr(args, name)}")
    result = run(args.decisions, args.updates, args.rounds, args.torch_threads)
    print(format_table(result))
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(result, indent=1) + "\n")
    print(f"wrote {args.output}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
