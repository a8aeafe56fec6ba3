"""Independent double DQN with spatial action maps and spatial intention maps: the paper's recipe.

    python recipes/dqn/dqn.py --config recipes/dqn/config/rescue.yaml
    python recipes/dqn/dqn.py --config recipes/dqn/config/foraging.yaml \\
        --experiments lifting_4-small_divider-ours lifting_4-small_divider-base --seeds 0 1 2 network=fast

For every (experiment, seed) of the config: train (or resume an interrupted run, or skip a finished one), then
evaluate with the paper's protocol. Runs land in ``<runs_root>/<experiment>/seed_<seed>/`` with their config,
checkpoints, logs and ``eval/policy.json``. The loop itself is ``marl_agents.trainer.Trainer``; read it top to bottom.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import yaml

from marl_agents.config import ConfigError, parse_overrides, train_config
from marl_agents.evaluate import evaluate_run
from marl_agents.trainer import train_or_resume

RECIPE_KEYS = {"family", "runs_root", "seeds", "train", "evaluate", "experiments"}


def load_recipe(path: Path) -> dict[str, Any]:
    """A recipe YAML (``yaml.safe_load``), with its keys and experiment names checked."""
    recipe = yaml.safe_load(Path(path).read_text())
    if not isinstance(recipe, dict):
        raise ConfigError(f"{path} does not hold a recipe mapping")
    unknown = sorted(set(recipe) - RECIPE_KEYS)
    if unknown:
        raise ConfigError(
            f"{path}: unknown recipe key(s) {', '.join(unknown)}; valid: {', '.join(sorted(RECIPE_KEYS))}"
        )
    for experiment in recipe["experiments"]:
        train_config(experiment, **recipe.get("train", {}))  # every name and override must make a valid config
    return recipe


def run_one(experiment: str, seed: int, run_dir: Path, train: dict[str, Any], episodes: int) -> dict[str, Any]:
    """Train (resume, or skip if finished), then evaluate one run."""
    config = train_config(experiment, **{**train, "seed": seed})
    _, action = train_or_resume(config, run_dir)
    print(f"[{action}] {run_dir}")
    evaluation = run_dir / "eval" / "policy.json"
    if evaluation.is_file():
        print(f"[skip] {evaluation} exists")
        return {}
    return evaluate_run(run_dir, episodes=episodes)["summary"]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--config", type=Path, required=True, help="a recipe YAML under recipes/dqn/config/")
    parser.add_argument("--experiments", nargs="+", help="a subset of the recipe's experiments")
    parser.add_argument("--seeds", type=int, nargs="+", help="training seeds (default: the recipe's)")
    parser.add_argument("--runs-root", type=Path, help="where runs go (default: the recipe's runs_root)")
    parser.add_argument("overrides", nargs="*", help="TrainConfig overrides key=value for every run")
    args = parser.parse_args(argv)
    try:
        recipe = load_recipe(args.config)
        train = {**recipe.get("train", {}), **parse_overrides(args.overrides)}
        experiments = args.experiments or recipe["experiments"]
        missing = sorted(set(experiments) - set(recipe["experiments"]))
        if missing:
            raise ConfigError(f"{', '.join(missing)} not in {args.config}; it lists {', '.join(recipe['experiments'])}")
        root = args.runs_root or Path(recipe["runs_root"])
        episodes = int(recipe.get("evaluate", {}).get("episodes", 20))
        for experiment in experiments:
            for seed in args.seeds or recipe["seeds"]:
                summary = run_one(experiment, seed, root / experiment / f"seed_{seed}", train, episodes)
                if summary:
                    print(f"{experiment} seed {seed}: {summary['objects_mean']:.2f} +- {summary['objects_std']:.2f} "
                          "objects")  # fmt: skip
    except ConfigError as exc:
        print(f"dqn.py: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
