"""The paper's experiment suite: train and evaluate any subset of the matrix with N seeds, resumably.

    python -m benchmarks.paper --preset rescue --seeds 3 network=fast
    python -m benchmarks.paper --experiments lifting_4-small_divider-ours lifting_4-small_divider-base --seeds 5
    python -m benchmarks.paper --preset rescue --seeds 5 network=fast --backend ray --address auto

Presets are the experiments of the paper's tables: ``foraging`` (Table I), ``rescue`` (Table II), ``comparisons``
(Table III). Each (experiment, seed) trains in ``<runs-root>/<experiment>/seed_<s>`` (a finished run is skipped, an
interrupted one resumed from its checkpoint), is evaluated with the paper's protocol (20 seeded test episodes), and
its result is written to ``<results>/<experiment>/seed_<s>.json``: the config, the commit, the device, the wall time
and the evaluation. ``python -m benchmarks.tables`` turns those files into the paper's tables. ``--backend ray`` runs
each (experiment, seed) as a Ray task (``benchmarks.ray_sweep``).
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
    """The commit of this checkout (the one the code runs from, whatever the working directory)."""
    root = Path(__file__).resolve().parents[1]

    def git(*args: str) -> str:
        return subprocess.run(["git", *args], cwd=root, capture_output=True, text=True, check=False).stdout.strip()

    return {
        "commit": git("rev-parse", "HEAD") or None,
        "dirty": bool(git("status", "--porcelain", "--untracked-files=no")),
    }


def device_description(name: str) -> str:
    device = resolve_device(name)
    if device.type == "cuda":
        return f"cuda: {torch.cuda.get_device_name(device)}"
    return f"cpu: {platform.processor() or platform.machine()}, {torch.get_num_threads()} torch threads"


def train_and_evaluate(experiment: str, seed: int, overrides: dict[str, Any], runs_root: Path,
                       episodes: int | None = None, progress: bool = True) -> dict[str, Any]:  # fmt: skip
    """Train (or resume, or skip a finished run) and evaluate one (experiment, seed); returns the result record."""
    config = train_config(experiment, **{**overrides, "seed": seed})
    run_dir = runs_root / experiment / f"seed_{seed}"
    start = time.perf_counter()
    _, action = train_or_resume(config, run_dir, progress=progress)
    train_seconds = time.perf_counter() - start
    evaluation = evaluate_run(run_dir, episodes=episodes, progress=progress)
    return {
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


def result_path(results_root: Path, experiment: str, seed: int) -> Path:
    return results_root / experiment / f"seed_{seed}.json"


def write_result(results_root: Path, result: dict[str, Any]) -> Path:
    """Write one result record atomically (a crash never leaves half a file) and print its summary."""
    path = result_path(results_root, result["experiment"], result["seed"])
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_suffix(".json.tmp")
    partial.write_text(json.dumps(result) + "\n")
    partial.replace(path)
    s, train = result["evaluation"]["summary"], result["train"]
    minutes = train["wall_seconds_this_invocation"] / 60
    print(f"[{train['action']}] {result['experiment']} seed {result['seed']}: {s['objects_mean']:.2f} +- "
          f"{s['objects_std']:.2f} objects ({minutes:.1f} min of training here)")  # fmt: skip
    return path


def run_experiment(experiment: str, seed: int, overrides: dict[str, Any], runs_root: Path, results_root: Path,
                   episodes: int | None = None) -> Path:  # fmt: skip
    """Train, evaluate and record one (experiment, seed) here; returns the result file (existing ones are kept)."""
    path = result_path(results_root, experiment, seed)
    if path.is_file():
        print(f"[done] {path}")
        return path
    return write_result(results_root, train_and_evaluate(experiment, seed, overrides, runs_root, episodes))


def main(argv: Sequence[str] | None = None) -> int:
    parser = CommandParser(prog="python -m benchmarks.paper", description=__doc__.split("\n\n")[0])
    parser.add_argument("--preset", choices=sorted(PRESETS), action="append", help="a table's experiments")
    parser.add_argument("--experiments", nargs="+", default=[], help="experiment names (sim_env.experiments())")
    parser.add_argument("--seeds", type=bounded_int(1), default=1, help="train seeds 0 .. N-1 (default 1)")
    parser.add_argument("--episodes", type=bounded_int(1), help="test episodes per run (default: the config's, 20)")
    parser.add_argument("--runs-root", type=Path, default=DEFAULT_RUNS)
    parser.add_argument("--results", type=Path, default=DEFAULT_RESULTS)
    parser.add_argument("--backend", choices=("local", "ray"), default="local",
                        help="local: one run after another in this process; ray: each run a Ray task")  # fmt: skip
    parser.add_argument("--address", help="with --backend ray: 'auto', 'ray://host:10001' or none to start Ray here")
    parser.add_argument("--retries", type=bounded_int(0), default=3,
                        help="with --backend ray: re-runs of a run whose worker or node died (default 3)")  # fmt: skip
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
        jobs = [(experiment, seed) for experiment in experiments for seed in range(args.seeds)]
        if args.backend == "ray":
            from benchmarks.ray_sweep import run_sweep

            report = run_sweep(jobs, overrides, args.runs_root, args.results, episodes=args.episodes,
                               address=args.address, retries=args.retries)  # fmt: skip
            return 1 if report.failed else 0
        if args.address is not None:
            parser.error("--address needs --backend ray")
        for experiment, seed in jobs:
            run_experiment(experiment, seed, overrides, args.runs_root, args.results, args.episodes)
    except ConfigError as exc:
        return refuse(parser.prog, exc)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
