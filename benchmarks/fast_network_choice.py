"""How the CPU network was chosen: learning per minute of CPU on single-robot rescue.

    python -m benchmarks.fast_network_choice [--candidates fast:16 fast:24 fast_fullres:16] [--decisions 900]

For each candidate (a registered network and its width): the batch-32 update time, then a training run of
``rescue_1-small_empty-base`` on the README demo's compressed schedule; reported are the decisions until the first
episode that rescues all 10 objects, the objects per episode over the last third of training, and the estimated
minutes to learn (decisions to learn x measured seconds per decision of the run). Run it on an otherwise idle
machine: the minutes are wall time.
"""

from __future__ import annotations

import argparse
import csv
import functools
import json
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

import torch

from benchmarks.bench_learner import updates_per_second
from marl_agents import networks
from marl_agents.config import train_config
from marl_agents.trainer import Trainer

OUTPUT = Path("benchmarks/results/fast_network_choice.json")


def one_candidate(candidate: str, decisions: int, seed: int) -> dict:
    network, _, width_text = candidate.partition(":")
    width = int(width_text or 16)
    with networks.NETWORKS.replaced(network, functools.partial(networks.NETWORKS[network], width=width)):
        return _measure(network, width, decisions, seed)


def _measure(network: str, width: int, decisions: int, seed: int) -> dict:
    update_s = 1.0 / updates_per_second(network, torch.device("cpu"), 10)
    config = train_config("rescue_1-small_empty-base", network=network, total_decisions=decisions,
                          checkpoint_every=10**9,
                          target_update_every=max(10, decisions // 10), seed=seed)  # fmt: skip
    with tempfile.TemporaryDirectory() as tmp:
        trainer = Trainer(config, Path(tmp), progress=False, tracker=False)
        start = time.perf_counter()
        try:
            trainer.train()
        finally:
            trainer.close()
        wall = time.perf_counter() - start
        rows = list(csv.DictReader((Path(tmp) / "episodes.csv").open()))
    first = next((int(r["step"]) for r in rows if int(r["objects"]) >= 10), None)
    late = [int(r["objects"]) for r in rows if int(r["step"]) > config.total_steps * 2 / 3]
    per_decision = wall / config.total_steps
    return {"network": network, "width": width, "update_s": update_s, "decisions_to_first_full_rescue": first,
            "late_objects_mean": sum(late) / len(late) if late else None, "seconds_per_decision": per_decision,
            "minutes_to_learn": None if first is None else first * per_decision / 60, "wall_s": wall}  # fmt: skip


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.fast_network_choice", description=__doc__.split("\n")[0]
    )
    parser.add_argument("--candidates", nargs="+", default=["fast:16", "fast:24", "fast_fullres:16"],
                        help="network:width pairs")  # fmt: skip
    parser.add_argument("--decisions", type=int, default=900)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    rows = []
    for candidate in args.candidates:
        row = one_candidate(candidate, args.decisions, args.seed)
        rows.append(row)
        print(json.dumps(row), flush=True)
    OUTPUT.parent.mkdir(parents=True, exist_ok=True)
    OUTPUT.write_text(json.dumps({"decisions": args.decisions, "seed": args.seed, "rows": rows}, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
