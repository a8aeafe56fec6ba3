"""The paper's experiment suite: train and evaluate any subset of the matrix with N seeds, resumably.

    python -m benchmarks.paper --preset rescue --seeds 3 network=fast
    python -m benchmarks.paper --experiments lifting_4-small_divider-ours lifting_4-small_divider-base --seeds 5
    python -m benchmarks.paper --preset rescue --seeds 5 network=fast --backend ray --address auto

Without ``network=``, runs that train on a CPU use the suite's CPU network (``CPU_NETWORK``), and runs on a GPU the
paper's. Presets are the experiments of the paper's tables: ``foraging`` (Table I), ``rescue`` (Table II),
``comparisons`` (Table III). Each (experiment, seed) trains in ``<runs-root>/<experiment>/<network>/seed_<s>`` (a
finished run is skipped, an interrupted one resumed from its checkpoint), is evaluated with the paper's protocol (20
seeded test episodes), and its result is written to ``<results>/<experiment>/<network>/seed_<s>.json``: the config, the
commit, the device, the wall time and the evaluation. Runs of different networks keep folders and results of their own.
``python -m benchmarks.tables`` turns those files into the paper's tables. ``--backend ray`` runs each (experiment,
seed) as a Ray task (``benchmarks.ray_sweep``).
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from pathlib import Path

import sim_env
from benchmarks.paper_layout import refuse_old_layout
from benchmarks.paper_runs import run_experiment
from benchmarks.paper_values import TABLES
from marl_agents.checkpoint import CheckpointError
from marl_agents.config import ConfigError, parse_overrides, train_config
from sim_env.cli import CommandParser, bounded_int, refuse
from sim_env.errors import did_you_mean

PRESETS = {"foraging": "I", "rescue": "II", "comparisons": "III"}
CPU_NETWORK = "smooth_ego_scaled"
"""The suite's network for runs that train on a CPU, for every team, where no ``network=`` is given: the paper's
network takes about a day a run on two CPU cores. Chosen on the probes of docs/reproduction.md."""
DEFAULT_RUNS = Path("runs/paper")
DEFAULT_RESULTS = Path("benchmarks/results/paper")


def preset_experiments(preset: str) -> list[str]:
    spec = TABLES[PRESETS[preset]]
    return [f"{team}-{layout}-{variant}" for (team, layout) in spec["cells"] for variant in spec["variants"]]


def suite_overrides(overrides: dict, cuda: bool, backend: str = "local") -> tuple[dict, str | None]:
    """``overrides`` with ``network=CPU_NETWORK`` added where no network is named and the runs train on a CPU
    (``device=cpu``, or ``auto`` on a machine without CUDA), and the line that says so (None where nothing was added).
    With ``backend="ray"`` only ``device=cpu`` counts: the cluster's workers, not this machine, decide where
    ``auto`` trains."""
    if "network" in overrides:
        return overrides, None
    device = overrides.get("device", "auto")
    on_cpu = device == "cpu" or (device == "auto" and not cuda and backend == "local")
    if not on_cpu:
        return overrides, None
    note = f"these runs train on a CPU: network={CPU_NETWORK}, the suite's CPU network (network=paper for the paper's)"
    return {**overrides, "network": CPU_NETWORK}, note


def main(argv: Sequence[str] | None = None) -> int:
    parser = CommandParser(prog="python -m benchmarks.paper", description=__doc__.split("\n\n")[0])
    parser.add_argument("--preset", choices=sorted(PRESETS), action="append", help="a table's experiments")
    parser.add_argument("--experiments", nargs="+", default=[], help="experiment names (sim_env.experiments())")
    parser.add_argument("--seeds", type=bounded_int(1), default=1, help="train seeds 0 .. N-1 (default 1)")
    parser.add_argument("--episodes", type=bounded_int(1), help="test episodes per run (default: the config's, 20)")
    parser.add_argument("--runs-root", type=Path, default=DEFAULT_RUNS)
    parser.add_argument("--results", type=Path, default=DEFAULT_RESULTS)
    parser.add_argument(
        "--keep-root",
        type=Path,
        help="keep each run's state (a few MB) in KEEP_ROOT/<experiment>/<network>/seed_<s> at every "
        "checkpoint and resume from it when the run folder is gone (benchmarks/runs in the campaign)",
    )
    parser.add_argument(
        "--take-over",
        action="store_true",
        help="with --keep-root: resume runs that another machine claimed (only when it is gone)",
    )
    parser.add_argument("--backend", choices=("local", "ray"), default="local",
                        help="local: one run after another in this process; ray: each run a Ray task")  # fmt: skip
    parser.add_argument("--address", help="with --backend ray: 'auto', 'ray://host:10001' or none to start Ray here")
    parser.add_argument("--retries", type=bounded_int(0), default=3,
                        help="with --backend ray: re-runs of a run whose worker or node died (default 3)")  # fmt: skip
    parser.add_argument("overrides", nargs="*", help="TrainConfig overrides key=value for every run")
    args = parser.parse_args(argv)
    # "--experiments A B key=value" would hand the overrides to --experiments (nargs="+"); no name holds "=".
    experiments = [name for name in args.experiments if "=" not in name]
    args.overrides = [item for item in args.experiments if "=" in item] + list(args.overrides)
    for preset in args.preset or []:
        experiments += [e for e in preset_experiments(preset) if e not in experiments]
    if not experiments:
        parser.error("give --preset and/or --experiments")
    unknown = sorted(set(experiments) - set(sim_env.experiments()))
    if unknown:
        named = ", ".join(f"{name!r}{did_you_mean(name, sim_env.experiments())}" for name in unknown)
        parser.error(f"unknown experiment(s) {named}; see sim_env.experiments()")
    try:
        refuse_old_layout(args.results)
    except ValueError as exc:
        return refuse(parser.prog, exc)
    try:
        import torch

        overrides, note = suite_overrides(parse_overrides(args.overrides), torch.cuda.is_available(), args.backend)
        if note:
            print(f"{parser.prog}: {note}", file=sys.stderr)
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
            run_experiment(experiment, seed, overrides, args.runs_root, args.results, args.episodes,
                           keep_root=args.keep_root, take_over=args.take_over)  # fmt: skip
    except (ConfigError, CheckpointError) as exc:
        return refuse(parser.prog, exc)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
