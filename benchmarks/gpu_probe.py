"""The paper network on a GPU for as long as one is lent: the reference point the CPU network is judged by.

    python -m benchmarks.gpu_probe [--minutes 7] [--workers 8] [--network paper] [--output DIR] [--compare RUN ...]

A GPU is lent to a session for minutes, not hours, so this is one short, prepared script. It records the device,
the batch-32 update rates of ``--rate-networks`` there (``bench_learner.updates_per_second``, mixed precision), then
trains ``lifting_4-small_empty-ours`` from scratch with ``--network`` and ``--workers`` env worker processes on the
host's cores (the paper's schedule and recipe, seed 0) until ``--minutes`` have passed, and writes
``<output>/gpu_probe.json`` (device, rates, decisions reached, training decisions per second, the objects and
collisions by window of decisions) with the run's config and episode log in ``<output>/run/``. It prints those
windows beside the CPU runs' (``--compare``: run folders or kept states, by default the campaign's ``smooth_ego``
seed 0) over the same decisions.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path

import torch

from benchmarks.training_windows import episode_rows, table, windows
from sim_env.cli import bounded_int

EXPERIMENT = "lifting_4-small_empty-ours"
DEFAULT_OUTPUT = Path("gpu_probe")
# The campaign's CPU run of this experiment: its copied run folder once it has finished, its kept state until then.
DEFAULT_COMPARE = (
    Path("benchmarks/results/communication/runs/paper/lifting_4-small_empty-ours/smooth_ego/seed_0"),
    Path("benchmarks/runs/lifting_4-small_empty-ours/smooth_ego/seed_0"),
)


def device_info(device: torch.device) -> dict:
    if device.type == "cuda":
        props = torch.cuda.get_device_properties(device)
        return {"device": device.type, "name": props.name, "memory_gib": props.total_memory / 2**30,
                "torch": torch.__version__, "cuda": torch.version.cuda}  # fmt: skip
    from marl_agents.provenance import cpu_model

    return {"device": "cpu", "name": cpu_model(), "torch": torch.__version__}


def train_for(minutes: float, network: str, workers: int, device: torch.device, run_dir: Path) -> dict:
    """Train ``EXPERIMENT`` from scratch in ``run_dir`` until ``minutes`` have passed (or the budget ends)."""
    from marl_agents.config import train_config
    from marl_agents.trainer import Trainer

    config = train_config(EXPERIMENT, network=network, num_workers=workers, device=device.type, seed=0,
                          logger="none", checkpoint_every=10**9)  # fmt: skip
    trainer = Trainer(config, run_dir, progress=False, tracker=False)
    start = time.perf_counter()
    deadline = start + 60.0 * minutes
    last_report = start
    try:
        while trainer.step < config.total_steps and time.perf_counter() < deadline:
            trainer._one_step()
            if time.perf_counter() - last_report > 30:
                last_report = time.perf_counter()
                rate = trainer.step / (last_report - start)
                print(f"gpu_probe: {trainer.step} decisions, {rate:.1f} per second", file=sys.stderr, flush=True)
        trainer._finish_updates()
    finally:
        trainer.close()
    elapsed = time.perf_counter() - start
    return {"config": config.to_dict(), "decisions": trainer.step, "seconds": elapsed,
            "decisions_per_s": trainer.step / elapsed, "warmup_decisions": config.warmup_decisions}  # fmt: skip


def window_records(rows: list[dict[str, str]], width: int) -> list[dict]:
    return [asdict(w) | {"objects_per_1000": w.objects_per_1000, "collisions_per_decision": w.collisions_per_decision}
            for w in windows(rows, width)]  # fmt: skip


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.gpu_probe", description=__doc__.split("\n\n")[0])
    parser.add_argument("--minutes", type=float, default=7.0, help="training wall-clock minutes (default 7)")
    parser.add_argument("--network", default="paper", help="the network to train (default: paper)")
    parser.add_argument("--workers", type=bounded_int(1), default=8, help="env worker processes (default 8)")
    parser.add_argument("--rate-networks", nargs="*", default=["paper", "smooth_ego"],
                        help="networks whose update rate is measured first (default: paper smooth_ego)")  # fmt: skip
    parser.add_argument("--updates", type=bounded_int(1), default=30, help="timed updates per network (default 30)")
    parser.add_argument("--window", type=bounded_int(1), default=2000, help="decisions per window (default 2000)")
    parser.add_argument("--device", choices=("cuda", "cpu"), default="cuda",
                        help="cuda (default; refused without one) or cpu (to try the script)")  # fmt: skip
    parser.add_argument("--compare", nargs="*", type=Path, help="CPU run folders or kept states to set beside it")
    parser.add_argument("--output", type=Path, default=DEFAULT_OUTPUT)
    args = parser.parse_args(argv)
    if not args.minutes > 0:
        parser.error(f"--minutes must be positive, got {args.minutes}")
    if args.device == "cuda" and not torch.cuda.is_available():
        print("gpu_probe: no CUDA device here (torch.cuda.is_available() is False); --device cpu tries the script",
              file=sys.stderr)  # fmt: skip
        return 2
    from benchmarks.bench_learner import updates_per_second
    from marl_agents.networks import NETWORKS

    unknown = [n for n in [args.network, *args.rate_networks] if n not in NETWORKS]
    if unknown:
        parser.error(f"unknown network(s) {', '.join(unknown)}; valid: {', '.join(NETWORKS)}")
    device = torch.device(args.device)
    result: dict = {"experiment": EXPERIMENT, "device": device_info(device), "updates_per_s": {}}
    for network in args.rate_networks:
        result["updates_per_s"][network] = updates_per_second(network, device, args.updates, amp=True)
        print(f"gpu_probe: {network} updates {result['updates_per_s'][network]:.2f} per second", file=sys.stderr)
    args.output.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="gpu_probe_") as tmp:
        run_dir = Path(tmp) / "run"
        result["training"] = train_for(args.minutes, args.network, args.workers, device, run_dir)
        kept = args.output / "run"
        kept.mkdir(exist_ok=True)
        for name in ("config.yaml", "episodes.csv"):
            if (run_dir / name).is_file():
                shutil.copy2(run_dir / name, kept / name)
    rows = episode_rows(kept) if (kept / "episodes.csv").is_file() else []
    result["training"]["windows"] = window_records(rows, args.window)
    print(table(f"{args.network} on {result['device']['name']}", windows(rows, args.window)))
    reached = result["training"]["decisions"]
    compare = args.compare if args.compare is not None else [p for p in DEFAULT_COMPARE if p.exists()][:1]
    result["compare"] = {}
    for source in compare:
        cpu_rows = [r for r in episode_rows(source) if int(r["step"]) < reached]
        result["compare"][str(source)] = window_records(cpu_rows, args.window)
        print("\n" + table(f"{source} (the same decisions)", windows(cpu_rows, args.window)))
    (args.output / "gpu_probe.json").write_text(json.dumps(result, indent=1) + "\n")
    print(f"wrote {args.output / 'gpu_probe.json'} and {kept}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
