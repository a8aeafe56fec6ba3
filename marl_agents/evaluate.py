"""``marl-eval <run>``: the paper's evaluation protocol on a trained policy (docs/behaviour.md#evaluation-protocol).

    marl-eval runs/rescue_1-small_empty-base-20261213-120000
    marl-eval runs/my_run --episodes 5 --random     # the random policy in the same env, as a baseline

Twenty seeded test episodes (seeds ``1_000_000 + i``, never used in training), each until the env ends it; actions
epsilon-greedy with epsilon = ``eval_epsilon`` (0.01, as the reference does); after every step the objects gathered
and the simulated ticks are recorded. Curves are put on a 100-tick grid (interpolated, floored, edge-padded) and
averaged over episodes. Writes ``eval/<name>.json`` and ``eval/<name>.png`` in the run folder.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from tqdm.auto import tqdm

from marl_agents.checkpoint import CheckpointError, load_checked
from marl_agents.config import ConfigError, TrainConfig, load_config
from sim_env.cli import CommandParser, bounded_int, refuse
from sim_env.errors import SimEnvError
from sim_env.infos import team_stats

if TYPE_CHECKING:  # PyTorch is imported when a policy is loaded, so that --help is instant
    from marl_agents.policy import TeamPolicy

EVAL_SEED_OFFSET = 1_000_000
TICK_GRID = 100


def tick_curve(ticks: np.ndarray, objects: np.ndarray, grid_end: int) -> np.ndarray:
    """Objects against simulated ticks on the grid 0, 100, ..., ``grid_end``: interpolated (left 0), floored."""
    grid = np.arange(0, grid_end + 1, TICK_GRID)
    return np.floor(np.interp(grid, ticks, objects, left=0.0))


def mean_curve(episodes: list[dict]) -> np.ndarray:
    """Per-episode curves edge-padded to the longest and averaged, as the paper's evaluation does.

    Each episode's curve runs to the first grid point at or after its last tick, so a finished episode holds its
    final count from there on (the authors' notebook stops at the last grid point before it, which drops the objects
    of an episode's last 100 ticks: a run that rescued all 10 objects plotted as 9).
    """
    ends = [TICK_GRID * math.ceil(int(e["ticks"][-1]) / TICK_GRID) for e in episodes]
    curves = [tick_curve(np.asarray(e["ticks"]), np.asarray(e["objects"]), end)
              for e, end in zip(episodes, ends, strict=True)]  # fmt: skip
    length = max(ends) // TICK_GRID + 1
    return np.mean([np.pad(c, (0, length - len(c)), mode="edge") for c in curves], axis=0)


def objects_at(episodes: list[dict], tick: int) -> np.ndarray:
    """Each episode's objects gathered by simulated tick ``tick`` (its final count if it ended earlier)."""
    out = []
    for e in episodes:
        ticks, objects = np.asarray(e["ticks"]), np.asarray(e["objects"])
        out.append(float(objects[np.searchsorted(ticks, tick, side="right") - 1]) if ticks[0] <= tick else 0.0)
    return np.asarray(out)


def run_episodes(config: TrainConfig, policy: TeamPolicy | None, episodes: int, seed: int = 0,
                 epsilon: float | None = None, progress: bool = True) -> list[dict]:  # fmt: skip
    """Play ``episodes`` test episodes; ``policy=None`` acts uniformly at random. Returns per-step records."""
    from marl_agents.trainer import make_env

    env = make_env(config)
    rng = np.random.default_rng(seed)
    eps = config.eval_epsilon if epsilon is None else epsilon
    records = []
    try:
        for i in tqdm(range(episodes), disable=not progress, desc="evaluating", unit="episode"):
            observations, infos = env.reset(seed=EVAL_SEED_OFFSET + seed + i)
            ticks, objects, collisions = [0], [0], [0]
            done = False
            while not done:
                agent = next(a for a, info in infos.items() if info["ready"])
                if policy is None:
                    action = int(rng.integers(env.action_space(agent).n))
                else:
                    action = policy.act(agent, observations[agent], infos[agent], eps, rng,
                                        ground_truth_intention=False)  # fmt: skip
                observations, _, terminations, truncations, infos = env.step({agent: action})
                team = team_stats(next(iter(infos.values())))
                ticks.append(team["simulated_ticks"])
                objects.append(team["objects_gathered"])
                collisions.append(team["robot_collisions"])
                done = any(terminations.values()) or any(truncations.values())
            record = {"seed": EVAL_SEED_OFFSET + seed + i, "ticks": ticks, "objects": objects,
                      "robot_collisions": collisions}  # fmt: skip
            last = list(infos.values())
            if last and "messages_received" in last[0]:  # an env with a communication config: what its radio did
                record["messages_received"] = sum(int(info["messages_received"]) for info in last)
                record["messages_lost"] = sum(int(info["messages_lost"]) for info in last)
            records.append(record)
    finally:
        env.close()
    return records


def summarize(episodes: list[dict], cutoffs: tuple[int, ...] = ()) -> dict[str, Any]:
    final = np.asarray([e["objects"][-1] for e in episodes], float)
    ticks = np.asarray([e["ticks"][-1] for e in episodes], float)
    summary = {
        "episodes": len(episodes),
        "objects_mean": float(final.mean()),
        "objects_std": float(final.std()),
        "ticks_mean": float(ticks.mean()),
        "robot_collisions_mean": float(np.mean([e["robot_collisions"][-1] for e in episodes])),
        "objects_at_ticks": {str(c): float(objects_at(episodes, c).mean()) for c in cutoffs},
    }
    return summary


def load_policy(run_dir: Path, policy_file: Path | None = None) -> tuple[TrainConfig, TeamPolicy, Path]:
    """The run's config and its latest (or the given) policy snapshot, on the CPU."""
    import torch

    from marl_agents.policy import TeamPolicy
    from marl_agents.trainer import latest_policy, make_env

    run_dir = Path(run_dir)
    config = load_config(run_dir / "config.yaml")
    path = Path(policy_file) if policy_file is not None else latest_policy(run_dir)
    payload = load_checked(path, kind="policy", experiment=config.experiment)
    if payload["config"]["network"] != config.network:
        raise CheckpointError(f"{path} holds a {payload['config']['network']!r} network; the run uses "
                              f"{config.network!r}")  # fmt: skip
    env = make_env(config)
    if list(env.channel_names()) != list(payload["channel_names"]):
        raise CheckpointError(f"{path} was trained on channels {payload['channel_names']}; the env gives "
                              f"{list(env.channel_names())}")  # fmt: skip
    policy = TeamPolicy(env, config.replace(device="cpu"), torch.device("cpu"))
    env.close()
    try:
        policy.load_policy_state_dict(payload["policy"])
    except (RuntimeError, ValueError, KeyError) as exc:
        raise CheckpointError(f"{path} does not fit this experiment's networks: {exc}") from exc
    return config, policy, path


def plot_curves(results: dict[str, list[dict]], path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    for label, episodes in results.items():
        curve = mean_curve(episodes)
        ax.plot(np.arange(len(curve)) * TICK_GRID, curve, label=f"{label} ({len(episodes)} episodes)")
    ax.set_xlabel("simulated ticks (1/240 s)")
    ax.set_ylabel("objects gathered (mean over episodes)")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def evaluate_run(run_dir: Path, episodes: int | None = None, seed: int = 0, random_policy: bool = False,
                 policy_file: Path | None = None, progress: bool = True) -> dict[str, Any]:  # fmt: skip
    """Evaluate a run (or the random policy in its env); writes JSON and a plot under ``run_dir/eval``."""
    run_dir = Path(run_dir)
    if random_policy:
        config, policy, source = load_config(run_dir / "config.yaml"), None, "random"
    else:
        config, policy, path = load_policy(run_dir, policy_file)
        source = str(path)
    n = episodes if episodes is not None else config.eval_episodes
    records = run_episodes(config, policy, n, seed, progress=progress)
    name = "random" if random_policy else "policy"
    summary = summarize(records, cutoffs=(5_000, 10_000, 20_000, 40_000))
    result = {"experiment": config.experiment, "policy": source, "seed": seed, "summary": summary,
              "episodes": records}  # fmt: skip
    out = run_dir / "eval"
    out.mkdir(exist_ok=True)
    (out / f"{name}.json").write_text(json.dumps(result))
    plot_curves({name: records}, out / f"{name}.png", config.experiment)
    return result


def main(argv: list[str] | None = None) -> int:
    parser = CommandParser(prog="marl-eval", description=__doc__.split("\n\n")[0])
    parser.add_argument("run", type=Path, help="a run folder written by marl-train")
    parser.add_argument(
        "--episodes", type=bounded_int(1), help="test episodes (default: the config's eval_episodes, 20)"
    )
    parser.add_argument("--seed", type=bounded_int(0), default=0, help="first test seed offset (default 0)")
    parser.add_argument("--policy-file", type=Path, help="a policy snapshot (default: the run's latest)")
    parser.add_argument("--random", action="store_true", help="evaluate the uniform random policy instead")
    parser.add_argument("--no-progress", action="store_true")
    args = parser.parse_args(argv)
    try:
        result = evaluate_run(args.run, args.episodes, args.seed, args.random, args.policy_file,
                              progress=not args.no_progress)  # fmt: skip
    except (ConfigError, CheckpointError, SimEnvError) as exc:
        return refuse(parser.prog, exc)
    s = result["summary"]
    print(f"{result['experiment']} ({'random' if args.random else 'policy'}): {s['objects_mean']:.2f} +- "
          f"{s['objects_std']:.2f} objects over {s['episodes']} episodes, {s['ticks_mean']:.0f} ticks on average, "
          f"{s['robot_collisions_mean']:.2f} robot collisions")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
