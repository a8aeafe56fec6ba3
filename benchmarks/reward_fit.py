"""Can a network learn a lifting run's one-step rewards from its replay buffer? A supervised probe (gamma = 0).

The lifting probes' Q-networks never learnt that a carry move is worth 2 per metre it brings the object nearer the
receptacle (``benchmarks.qmap_probe``). This separates the network from the reinforcement-learning loop: a fresh
network is fitted, by the paper's SGD and smooth L1 loss, to ``Q(s, a) = r`` on the transitions of a run's
checkpointed replay buffer, with the carrying channel-0 transitions' fifth held out, and scored on those:

- the correlation of the predicted ``Q(s, a)`` with the reward received;
- the median rank correlation, over the held-out states, of the move channel's map with minus the receptacle
  distance (the ``qmap_probe`` measure: near 1 when the network has the carry's structure).

    python -m benchmarks.reward_fit RUN_DIR_OR_CHECKPOINT --networks smooth smooth_ego [--steps 2400] [--every 600]

Batches of 32 are drawn uniformly from the training transitions, as the replay does. One torch thread.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from sim_env.cli import bounded_int

CARRYING, CENTRE, FLOOR = 0.75, 48, 1 / 8


def load_buffer(checkpoint: Path, kind: str = "lifting"):
    """(states float32 (N, C, 96, 96), actions, rewards, channel names) of one robot type's replay buffer."""
    import torch

    from marl_agents.checkpoint import load_checked
    from marl_agents.config import from_dict
    from marl_agents.replay import exported_chunks
    from marl_agents.trainer import make_env

    payload = load_checked(checkpoint, kind="train")
    env = make_env(from_dict(payload["config"]))
    names = list(env.channel_names())
    env.close()
    chunks = list(exported_chunks(payload["buffers"][kind]))
    states = torch.cat([c["observation"] for c in chunks]).float()
    actions = torch.cat([c["action"] for c in chunks])
    rewards = torch.cat([c["next.reward"].reshape(-1) for c in chunks])
    return states, actions, rewards, names


def fit(states, actions, rewards, names, network: str, steps: int, every: int, seed: int = 0) -> list[dict]:
    """Fit a fresh ``network`` to the one-step rewards; the held-out scores every ``every`` steps and at the end."""
    import torch
    import torch.nn.functional as F  # noqa: N812
    from scipy.stats import spearmanr

    from marl_agents.networks import build_network

    size = states.shape[-1]
    agents, distance, overhead = names.index("agents"), names.index("receptacle_distance"), names.index("overhead")
    carrying = states[:, agents, CENTRE, CENTRE] > CARRYING
    carrying_moves = np.flatnonzero((carrying & (actions // (size * size) == 0)).numpy())
    if len(carrying_moves) < 5:
        raise ValueError(f"the buffer holds {len(carrying_moves)} carrying moves; at least 5 are needed to hold out")
    rng = np.random.default_rng(seed)
    rng.shuffle(carrying_moves)
    test = np.sort(carrying_moves[: max(1, len(carrying_moves) // 5)])
    train = np.setdiff1d(np.arange(len(actions)), test)
    torch.manual_seed(seed)
    net = build_network(network, states.shape[1], 2)  # a lifting robot: move, lift / drop
    optimizer = torch.optim.SGD(net.parameters(), lr=0.01, momentum=0.9, weight_decay=1e-4)  # the paper's
    scores, start = [], time.perf_counter()

    def score(step: int) -> None:
        net.eval()
        with torch.no_grad():
            q = net(states[test])
        predicted = q.flatten(1).gather(1, actions[test][:, None]).squeeze(1).numpy()
        floor = (states[test, overhead] == FLOOR).numpy()
        maps = [spearmanr(q[i, 0].numpy()[floor[i]], -states[j, distance].numpy()[floor[i]]).statistic
                for i, j in enumerate(test)]  # fmt: skip
        scores.append({"network": network, "step": step, "seconds": round(time.perf_counter() - start, 1),
                       "held_out": len(test),
                       "reward_correlation": float(np.corrcoef(predicted, rewards[test].numpy())[0, 1]),
                       "carry_rank_correlation": float(np.nanmedian(maps))})  # fmt: skip
        last = scores[-1]
        print(f"{network} step {step}: held-out {len(test)} carrying moves, corr(Q(s,a), r) "
              f"{last['reward_correlation']:.2f}, carry rank correlation {last['carry_rank_correlation']:.2f} "
              f"({last['seconds']:.0f} s)", flush=True)  # fmt: skip

    for step in range(1, steps + 1):
        net.train()
        batch = rng.choice(train, 32)
        q = net(states[batch]).flatten(1).gather(1, actions[batch][:, None]).squeeze(1)
        loss = F.smooth_l1_loss(q, rewards[batch])
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        if step % every == 0 or step == steps:
            score(step)
    return scores


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.reward_fit", description=__doc__.splitlines()[0])
    parser.add_argument("source", type=Path, help="a run folder (its checkpoint.pt) or a checkpoint file")
    parser.add_argument("--networks", nargs="+", default=["smooth", "smooth_ego"])
    parser.add_argument("--steps", type=bounded_int(1, 10**6), default=2400)
    parser.add_argument("--every", type=bounded_int(1, 10**6), default=600, help="score every this many steps")
    parser.add_argument("--json", type=Path)
    args = parser.parse_args(argv)
    import torch

    from marl_agents.checkpoint import CheckpointError
    from marl_agents.networks import NETWORKS

    torch.set_num_threads(1)
    unknown = [n for n in args.networks if n not in NETWORKS]
    if unknown:
        print(f"reward_fit: unknown network {unknown[0]!r} (known: {', '.join(sorted(NETWORKS))})", file=sys.stderr)
        return 2
    path = args.source / "checkpoint.pt" if args.source.is_dir() else args.source
    try:
        data = load_buffer(path)
    except (CheckpointError, KeyError, ValueError) as exc:
        print(f"reward_fit: {exc}", file=sys.stderr)
        return 2
    try:
        results = [s for n in args.networks for s in fit(*data, n, args.steps, args.every)]
    except ValueError as exc:
        print(f"reward_fit: {exc}", file=sys.stderr)
        return 2
    if args.json:
        args.json.write_text(json.dumps({"source": str(path), "steps": args.steps, "scores": results}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
