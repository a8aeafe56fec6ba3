"""What a run's kept state costs: its size, the time to write it, and the time to rebuild the replay buffers from it.

    python -m benchmarks.bench_kept [--experiments E ...] [--network smooth] [--buffer 10000] [--json PATH]

For each experiment, a run of ``buffer + 200`` decisions (random warm-up, so the buffer fills at env speed, then
10 updates so the optimiser holds momentum, and a target copy at the end, as at every checkpoint of a paper run)
writes its kept state; the benchmark reports the kept state's size (and what of it is the networks and what the
decision log), the seconds to write it, the full checkpoint's size for comparison, and the seconds
``Trainer.resume_from_kept`` takes to rebuild the buffers in a fresh folder. The decision log grows by about 4 bytes
a decision before compression; the size at a full budget is extrapolated from the measured bytes per decision.
"""

from __future__ import annotations

import json
import shutil
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

import zstandard

from marl_agents.config import train_config
from marl_agents.kept_state import build_kept_state, write_kept_state
from marl_agents.provenance import cpu_model
from marl_agents.trainer import Trainer
from sim_env.cli import CommandParser, bounded_int

DEFAULT_EXPERIMENTS = ("rescue_4-small_empty-ours", "lifting_4-small_empty-ours")


def _bytes(entry) -> int:
    return int(entry.numel())


def measure(experiment: str, network: str, buffer: int, root: Path) -> dict:
    updates = 10
    full = train_config(experiment, network=network)
    warmup = buffer + 200 - updates * full.train_every
    steps = warmup + updates * full.train_every
    config = train_config(experiment, network=network, buffer_size=buffer, warmup_decisions=warmup,
                          total_decisions=updates * full.train_every, checkpoint_every=steps,
                          target_update_every=steps, torch_threads=1)  # fmt: skip
    run = root / experiment / "run"
    trainer = Trainer(config, run, progress=False, tracker=False)
    start = time.perf_counter()
    while trainer.step < steps:
        trainer._one_step()
    fill_seconds = time.perf_counter() - start
    start = time.perf_counter()
    trainer.save_checkpoint()  # the full checkpoint and the kept state, as at every checkpoint
    checkpoint_seconds = time.perf_counter() - start
    start = time.perf_counter()
    (kept_path,) = write_kept_state(trainer, root / experiment / "kept")
    write_seconds = time.perf_counter() - start
    payload = build_kept_state(trainer)
    network_bytes = sum(_bytes(e["data"]) for e in payload["tensors"])
    log_bytes = len(zstandard.ZstdCompressor(level=10).compress(payload["decisions"]["actions"].numpy().tobytes()))
    trainer.close()
    start = time.perf_counter()
    rebuilt = Trainer.resume_from_kept(kept_path.parent, root / experiment / "rebuilt", progress=False,
                                       tracker=False)  # fmt: skip
    rebuild_seconds = time.perf_counter() - start
    report = rebuilt.rebuild_report
    rebuilt.close()
    size = kept_path.stat().st_size
    per_decision = log_bytes / steps
    return {
        "experiment": experiment,
        "network": network,
        "decisions": steps,
        "buffer": buffer,
        "kept_bytes": size,
        "kept_network_bytes": network_bytes,
        "kept_log_bytes": log_bytes,
        "kept_bytes_at_full_budget": round(size + per_decision * (full.total_steps - steps)),
        "checkpoint_bytes": (run / "checkpoint.pt").stat().st_size,
        "write_seconds": round(write_seconds, 3),
        "checkpoint_seconds_with_kept": round(checkpoint_seconds, 3),
        "fill_seconds": round(fill_seconds, 1),
        "rebuild_seconds": round(rebuild_seconds, 1),
        "rebuild_decisions_replayed": report.decisions_replayed,
        "rebuild_transitions": report.transitions,
        "rebuild_differing": report.differing,
    }


def main(argv: Sequence[str] | None = None) -> int:
    parser = CommandParser(prog="python -m benchmarks.bench_kept", description=__doc__.split("\n\n")[0])
    parser.add_argument("--experiments", nargs="+", default=list(DEFAULT_EXPERIMENTS))
    parser.add_argument("--network", default="smooth")
    parser.add_argument("--buffer", type=bounded_int(8), default=10_000, help="replay capacity (the paper's 10000)")
    parser.add_argument("--json", type=Path, help="write the figures here as JSON")
    args = parser.parse_args(argv)
    results = {"cpu": cpu_model(), "runs": []}
    root = Path(tempfile.mkdtemp(prefix="bench_kept_"))
    try:
        for experiment in args.experiments:
            row = measure(experiment, args.network, args.buffer, root)
            results["runs"].append(row)
            print(f"{experiment} ({args.network}, buffer {args.buffer}, {row['decisions']} decisions): kept "
                  f"{row['kept_bytes'] / 1e6:.2f} MB (networks {row['kept_network_bytes'] / 1e6:.2f}, decision log "
                  f"{row['kept_log_bytes'] / 1e3:.1f} kB; {row['kept_bytes_at_full_budget'] / 1e6:.2f} MB at the "
                  f"full budget) against a {row['checkpoint_bytes'] / 1e6:.1f} MB checkpoint; written in "
                  f"{row['write_seconds']:.2f} s; rebuilt {row['rebuild_transitions']} transitions from "
                  f"{row['rebuild_decisions_replayed']} decisions in {row['rebuild_seconds']:.0f} s "
                  f"(filling it took {row['fill_seconds']:.0f} s)", flush=True)  # fmt: skip
    finally:
        shutil.rmtree(root, ignore_errors=True)
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(results, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
