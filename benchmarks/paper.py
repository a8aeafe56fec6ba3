"""The paper's experiment suite: train and evaluate any subset of the matrix with N seeds, resumably.

    python -m benchmarks.paper --preset rescue --seeds 3 network=fast
    python -m benchmarks.paper --experiments lifting_4-small_divider-ours lifting_4-small_divider-base --seeds 5

Presets are the experiments of the paper's tables: ``foraging`` (Table I), ``rescue`` (Table II), ``comparisons``
(Table III). Each (experiment, seed) trains in ``<runs-root>/<experiment>/seed_<s>`` (a finished run is skipped, an
interrupted one resumed from its checkpoint), is evaluated with the paper's protocol (20 seeded test episodes), and
its result is written to ``<results>/<experiment>/seed_<s>.json``: the config, the commit, the device, the wall time
and the evaluation. ``python -m benchmarks.tables`` turns those files into the paper's tables.
"""

from __future__ import annotations

import json
import platform
import subprocess
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import torch

import sim_env
from benchmarks.paper_values import TABLES
from marl_agents.config import ConfigError, parse_overrides, train_config
from marl_agents.evaluate import evaluate_run
from marl_agents.trainer import resolve_device, train_or_resume
from sim_env.cli import CommandParser, bounded_int, refuse
from sim_env.errors import did_you_mean

PRESETS = {"foraging": "I", "rescue": "II", "comparisons": "III"}
DEFAULT_RUNS = Path("runs/paper")
DEFAULT_RESULTS = Path("benchmarks/results/paper")


def preset_experiments(preset: str) -> list[str]:
    spec = TABLES[PRESETS[preset]]
    return [f"{team}-{layout}-{variant}" for (team, layout) in spec["cells"] for variant in spec["variants"]]


def git_commit() -> dict[str, Any]:
    def git(*args: str) -> str:
        return subprocess.run(["git", *args], capture_output=True, text=True, check=False).stdout.strip()

    return {
        "commit": git("rev-parse", "HEAD") or None,
        "dirty": bool(git("status", "--porcelain", "--untracked-files=no")),
    }


def device_description(name: str) -> str:
    device = resolve_device(name)
    if device.type == "cuda":
        return f"cuda: {torch.cuda.get_device_name(device)}"
    return f"cpu: {platform.processor() or platform.machine()}, {torch.get_num_threads()} torch threads"


def run_experiment(experiment: str, seed: int, overrides: dict[str, Any], runs_root: Path, results_root: Path,
                   episodes: int | None = None) -> Path:  # fmt: skip
    """Train, evaluate and record one (experiment, seed); returns the result file (existing ones are kept)."""
    result_path = results_root / experiment / f"seed_{seed}.json"
    if result_path.is_file():
        print(f"[done] {result_path}")
        return result_path
    config = train_config(experiment, **{**overrides, "seed": seed})
    run_dir = runs_root / experiment / f"seed_{seed}"
    start = time.perf_counter()
    _, action = train_or_resume(config, run_dir)
    train_seconds = time.perf_counter() - start
    evaluation = evaluate_run(run_dir, episodes=episodes)
    result = {
        "experiment": experiment,
        "seed": seed,
        "config": config.to_dict(),
        **git_commit(),
        "device": device_description(config.device),
        "train": {
            "action": action,
            "wall_seconds_this_invocation": train_seconds,
            "decisions": config.total_steps,
        },
        "versions": {"sim_env": sim_env.__version__, "torch": torch.__version__, "python": platform.python_version()},
        "evaluation": {"summary": evaluation["summary"], "episodes": evaluation["episodes"]},
    }
    result_path.parent.mkdir(parents=True, exist_ok=True)
    result_path.write_text(json.dumps(result) + "\n")
    s = evaluation["summary"]
    print(f"[{action}] {experiment} seed {seed}: {s['objects_mean']:.2f} +- {s['objects_std']:.2f} objects "
          f"({train_seconds / 60:.1f} min of training here)")  # fmt: skip
    return result_path


def main(argv: Sequence[str] | None = None) -> int:
    parser = CommandParser(prog="python -m benchmarks.paper", description=__doc__.split("\n\n")[0])
    parser.add_argument("--preset", choices=sorted(PRESETS), action="append", help="a table's experiments")
    parser.add_argument("--experiments", nargs="+", default=[], help="experiment names (sim_env.experiments())")
    parser.add_argument("--seeds", type=bounded_int(1), default=1, help="train seeds 0 .. N-1 (default 1)")
    parser.add_argument("--episodes", type=bounded_int(1), help="test episodes per run (default: the config's, 20)")
    parser.add_argument("--runs-root", type=Path, default=DEFAULT_RUNS)
    parser.add_argument("--results", type=Path, default=DEFAULT_RESULTS)
    parser.add_argument("overrides", nargs="*", help="TrainConfig overrides key=value for every run")
    args = parser.parse_args(argv)
    experiments = list(args.experiments)
    for preset in args.preset or []:
        experiments += [e for e in preset_experiments(preset) if e not in experiments]
    if not experiments:
        parser.error("give --preset and/or --experiments")
    unknown = sorted(set(experiments) - set(sim_env.experiments()))
    if unknown:
        named = ", ".join(f"{name!r}{did_you_mean(name, sim_env.experiments())}" for name in unknown)
        parser.error(f"unknown experiment(s) {named}; see sim_env.experiments()")
    try:
        overrides = parse_overrides(args.overrides)
        for experiment in experiments:
            train_config(experiment, **overrides)  # check every config before the first long run
        for experiment in experiments:
            for seed in range(args.seeds):
                run_experiment(experiment, seed, overrides, args.runs_root, args.results, args.episodes)
    except ConfigError as exc:
        return refuse(parser.prog, exc)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
