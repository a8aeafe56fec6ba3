"""The README's main job: a short CPU training run with the ``fast`` network, then its evaluation.

    python -m marl_agents.demo                      # about six minutes on two CPU cores
    python -m marl_agents.demo --experiment rescue_4-small_empty-ours --decisions 4000

Trains a small team (by default one rescue robot in the small empty room, which learns within a few CPU minutes;
four-robot teams need more: 1200 decisions of rescue_4-small_empty-ours were not enough) on a compressed version of
the paper's schedule, evaluates the learnt policy and the random policy on the same seeded
test episodes, and leaves in ``--output``: ``curves.png`` (objects against simulated ticks, trained vs random),
``episode.gif`` (the trained team with each decision's Q-value map), ``results.md`` and ``results.json`` (the
evaluation table), and the run folder (config, checkpoints, logs) under ``run/``.
"""

from __future__ import annotations

import json
import shutil
import time
from pathlib import Path

from marl_agents.config import ConfigError, train_config
from marl_agents.enjoy import record_episode
from marl_agents.evaluate import load_policy, plot_curves, run_episodes, summarize
from marl_agents.trainer import Trainer
from sim_env.cli import CommandParser, bounded_int, refuse

DEFAULT_EXPERIMENT = "rescue_1-small_empty-base"
CUTOFFS = (2_500, 5_000, 10_000)


def results_table(summaries: dict[str, dict], experiment: str, decisions: int) -> str:
    head = ["policy", "objects (mean +- std)", *[f"by {c} ticks" for c in CUTOFFS], "ticks / episode",
            "robot collisions"]  # fmt: skip
    lines = [f"# {experiment}: {decisions} training decisions, fast network, CPU", "",
             "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]  # fmt: skip
    for name, s in summaries.items():
        cells = [name, f"{s['objects_mean']:.2f} +- {s['objects_std']:.2f}",
                 *[f"{s['objects_at_ticks'][str(c)]:.2f}" for c in CUTOFFS], f"{s['ticks_mean']:.0f}",
                 f"{s['robot_collisions_mean']:.2f}"]  # fmt: skip
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = CommandParser(prog="marl-demo", description=__doc__.split("\n\n")[0])
    parser.add_argument("--experiment", default=DEFAULT_EXPERIMENT, help=f"default {DEFAULT_EXPERIMENT}")
    parser.add_argument("--decisions", type=bounded_int(10), default=900, help="training budget in team decisions")
    parser.add_argument("--episodes", type=bounded_int(1), default=5, help="test episodes per policy")
    parser.add_argument("--seed", type=bounded_int(0), default=0)
    parser.add_argument("--output", type=Path, default=Path("outputs/marl_demo"))
    args = parser.parse_args(argv)
    run_dir = args.output / "run"
    if run_dir.exists():
        shutil.rmtree(run_dir)  # the demo always starts fresh
    # The paper's schedule, compressed to the budget: warm-up 1/40, epsilon decay over the first 1/10.
    try:
        config = train_config(args.experiment, network="fast", total_decisions=args.decisions,
                              checkpoint_every=args.decisions,
                              target_update_every=max(10, args.decisions // 10), seed=args.seed)  # fmt: skip
    except ConfigError as exc:
        return refuse(parser.prog, exc)
    start = time.perf_counter()
    trainer = Trainer(config, run_dir)
    try:
        trainer.train()
    finally:
        trainer.close()
    train_seconds = time.perf_counter() - start
    _, policy, _ = load_policy(run_dir)
    records = {"trained": run_episodes(config, policy, args.episodes, args.seed),
               "random": run_episodes(config, None, args.episodes, args.seed)}  # fmt: skip
    summaries = {name: summarize(r, CUTOFFS) for name, r in records.items()}
    plot_curves(records, args.output / "curves.png", f"{args.experiment} ({args.decisions} decisions)")
    stats = record_episode(run_dir, args.output / "episode.gif", seed=args.seed, max_steps=120)
    table = results_table(summaries, args.experiment, args.decisions)
    (args.output / "results.md").write_text(table)
    (args.output / "results.json").write_text(json.dumps({"experiment": args.experiment, "decisions": args.decisions,
                                                          "train_seconds": train_seconds, "summaries": summaries,
                                                          "gif_episode": stats}, indent=2))  # fmt: skip
    print(table)
    print(f"trained in {train_seconds / 60:.1f} min; wrote {args.output}/curves.png, episode.gif, results.md")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
