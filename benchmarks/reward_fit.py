"""Can a network learn a lifting run's one-step rewards from its replay buffer? A supervised probe (gamma = 0).

The lifting probes' Q-networks never learnt that a carry move is worth 2 per metre it brings the object nearer the
receptacle (``benchmarks.qmap_probe``). This separates the network from the reinforcement-learning loop: a fresh
network is fitted, by the paper's SGD and smooth L1 loss, to ``Q(s, a) = r`` on the transitions of a run's
checkpointed replay buffer, with the carrying channel-0 transitions' fifth held out, and scored on those:

- the correlation of the predicted ``Q(s, a)`` with the reward received;
- the median rank correlation, over the held-out states, of the move channel's map with minus the receptacle
  distance (the ``qmap_probe`` measure: near 1 when the network has the carry's structure);
- the median percentile, over the held-out states, of the taken action's Q-value among all of that state's
  actions (the share of its Q-map below it): 0.5 for a map that does not know where the reward was, near 1 for
  one that ranks the rewarded target above the rest of the map.

A pushing run's buffer (robots without a lift: one move channel) holds no carrying state; there the held-out fifth
is of the **pushes**, the moves whose reward is not a sum of penalties alone (an object's distance changed or it
was delivered), and only the first score applies: can the network tell, before it acts, which move pushes an object
nearer the receptacle and which pushes it away? A rescue run's (no receptacle: a person is rescued where a robot
reaches it) holds out its **rescues** the same way: can the network tell which target reaches a person? Every
rescue earns the same reward, so the correlation is undefined there (nan) and the percentile answers.

    python -m benchmarks.reward_fit RUN_DIR_OR_CHECKPOINT --networks smooth smooth_ego [--steps 2400] [--every 600]
    python -m benchmarks.reward_fit RUN_DIR_OR_CHECKPOINT --policies POLICY.pt ...   # trained ones, scored as they are

A trained policy (``--policies``) is scored on the same held-out fifth, without fitting: how the Q-network a run
learnt ranks the moves that paid in this buffer (another run's, or its own).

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

from benchmarks.probe_states import carrying as carries
from sim_env.cli import bounded_int
from sim_env.robots.types import ROBOT_TYPES

FLOOR = 1 / 8
PENALTIES_ONLY = (0.0, -0.25, -1.0, -1.25)  # no collision, an obstacle's, a robot's, both: a move that moved nothing
# what a move that earned more than penalties is, by the type of a robot that carries nothing
REWARDED_MOVES = {"pushing": "pushes", "throwing": "throws", "rescue": "rescues"}


def load_buffer(checkpoint: Path, kind: str | None = None):
    """(states float32 (N, C, 96, 96), actions, rewards, channel names, robot type) of one robot type's replay
    buffer: ``kind``'s, or by default the lifting robots' where the team has any, else the team's only type's."""
    import torch

    from marl_agents.checkpoint import CheckpointError, load_checked
    from marl_agents.config import from_dict
    from marl_agents.replay import exported_chunks
    from marl_agents.trainer import make_env

    payload = load_checked(checkpoint, kind="train")
    kinds = list(payload["buffers"])
    if kind is None:
        if "lifting" not in kinds and len(kinds) != 1:
            raise CheckpointError(f"{checkpoint} holds buffers of {', '.join(kinds)} and none of lifting robots")
        kind = "lifting" if "lifting" in kinds else kinds[0]
    env = make_env(from_dict(payload["config"]))
    names = list(env.channel_names())
    env.close()
    chunks = list(exported_chunks(payload["buffers"][kind]))
    states = torch.cat([c["observation"] for c in chunks]).float()
    actions = torch.cat([c["action"] for c in chunks])
    rewards = torch.cat([c["next.reward"].reshape(-1) for c in chunks])
    return states, actions, rewards, names, kind


def action_percentile(q, actions) -> float:
    """Median over states of the share of a state's Q-values (all action channels) below its taken action's."""
    return _median_share_below(q.flatten(1), actions)


def channel_percentile(q, actions) -> float:
    """``action_percentile`` within the taken action's own channel: where the map ranks the target, whatever the
    channels' levels (a network may rank a lift or a rescue below every move and still know where they pay)."""
    maps = q.flatten(2)  # (states, channels, pixels)
    channel, pixel = actions // maps.shape[-1], actions % maps.shape[-1]
    own = maps.gather(1, channel[:, None, None].expand(-1, 1, maps.shape[-1])).squeeze(1)  # (states, pixels)
    return _median_share_below(own, pixel)


def _median_share_below(values, taken) -> float:
    """Median over rows of ``values`` (states, n) of the share of a row below its entry at ``taken``."""
    below = (values < values.gather(1, taken[:, None])).float().mean(1)
    return float(np.median(below.numpy()))  # numpy's: torch's median of an even count is the lower middle value


def correlation(a: np.ndarray, b: np.ndarray) -> float:
    """Pearson's r, nan where either side is constant (every held-out rescue earns the same reward)."""
    if np.ptp(a) == 0 or np.ptp(b) == 0:
        return float("nan")
    return float(np.corrcoef(a, b)[0, 1])


def held_out_pool(states, actions, rewards, names, kind: str) -> tuple[np.ndarray, str]:
    """The transitions a fifth of which is held out, and their name: the carrying moves of a type that carries (a
    lifter), else the moves that earned more than penalties (a pusher's pushes, a rescuer's rescues)."""
    size = states.shape[-1]
    if not ROBOT_TYPES[kind].carries_objects:
        moved = ~np.isclose(rewards.numpy()[:, None], np.array(PENALTIES_ONLY)[None], atol=1e-6).any(axis=1)
        return np.flatnonzero(moved), REWARDED_MOVES[kind]
    carrying = carries(states, names.index("agents"), kind)
    return np.flatnonzero(carrying & (actions // (size * size) == 0).numpy()), "carrying moves"


def split(states, actions, rewards, names, kind: str, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, str]:
    """(held-out indices, training indices, what is held out): a fifth of ``held_out_pool``'s transitions, drawn by
    ``rng`` (a fit goes on drawing its batches from it)."""
    pool, what = held_out_pool(states, actions, rewards, names, kind)
    if len(pool) < 5:
        raise ValueError(f"the buffer holds {len(pool)} {what}; at least 5 are needed to hold out")
    rng.shuffle(pool)
    test = np.sort(pool[: max(1, len(pool) // 5)])
    return test, np.setdiff1d(np.arange(len(actions)), test), what


def held_out_scores(q, test: np.ndarray, states, actions, rewards, names, kind: str) -> dict[str, float]:
    """The held-out scores of Q-maps ``q`` (of ``states[test]``) on the held-out transitions ``test``."""
    from scipy.stats import spearmanr

    predicted = q.flatten(1).gather(1, actions[test][:, None]).squeeze(1).numpy()
    carry_map = float("nan")  # a pusher or rescuer carries nothing: no carry structure to look for
    if ROBOT_TYPES[kind].carries_objects:  # the carry measure reads the receptacle distance
        distance, overhead = names.index("receptacle_distance"), names.index("overhead")
        floor = (states[test, overhead] == FLOOR).numpy()
        carry_map = float(np.nanmedian([spearmanr(q[i, 0].numpy()[floor[i]],
                                                  -states[j, distance].numpy()[floor[i]]).statistic
                                        for i, j in enumerate(test)]))  # fmt: skip
    return {"reward_correlation": correlation(predicted, rewards[test].numpy()), "carry_rank_correlation": carry_map,
            "action_percentile": action_percentile(q, actions[test]),
            "channel_percentile": channel_percentile(q, actions[test])}  # fmt: skip


def _report(score: dict, kind: str) -> None:
    carries_kind = ROBOT_TYPES[kind].carries_objects
    carry = f", carry rank correlation {score['carry_rank_correlation']:.2f}" if carries_kind else ""
    print(f"{score['network']} step {score['step']}: held-out {score['held_out']} {score['held_out_kind']}, "
          f"corr(Q(s,a), r) {score['reward_correlation']:.2f}{carry}, action percentile "
          f"{score['action_percentile']:.3f} (in its channel {score['channel_percentile']:.3f}) "
          f"({score['seconds']:.0f} s)", flush=True)  # fmt: skip


def fit(states, actions, rewards, names, kind: str, network: str, steps: int, every: int,
        seed: int = 0) -> list[dict]:  # fmt: skip
    """Fit a fresh ``network`` with ``kind``'s action channels (a lifter: move, lift / drop; a pusher: move) to the
    one-step rewards; the held-out scores every ``every`` steps and at the end."""
    import torch
    import torch.nn.functional as F  # noqa: N812

    from marl_agents.networks import build_network

    rng = np.random.default_rng(seed)
    test, train, what = split(states, actions, rewards, names, kind, rng)
    torch.manual_seed(seed)
    net = build_network(network, states.shape[1], ROBOT_TYPES[kind].spec.action_channels)
    optimizer = torch.optim.SGD(net.parameters(), lr=0.01, momentum=0.9, weight_decay=1e-4)  # the paper's
    scores, start = [], time.perf_counter()

    def score(step: int) -> None:
        net.eval()
        with torch.no_grad():
            q = net(states[test])
        scores.append({"network": network, "step": step, "seconds": round(time.perf_counter() - start, 1),
                       "held_out": len(test), "held_out_kind": what,
                       **held_out_scores(q, test, states, actions, rewards, names, kind)})  # fmt: skip
        _report(scores[-1], kind)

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


def score_policy(states, actions, rewards, names, kind: str, source: Path, seed: int = 0) -> dict:
    """The held-out scores of a trained policy's Q-network (a snapshot or a kept-state folder) on this buffer: how a
    run's network ranks the moves that paid in another run's buffer (or its own), without any fitting."""
    import torch

    from benchmarks.qmap_probe import load_source

    test, _, what = split(states, actions, rewards, names, kind, np.random.default_rng(seed))  # a fit's held-out fifth
    config, policy, step = load_source(source)
    if kind not in policy.learners:
        raise ValueError(f"{source} has no {kind} robots (it has {', '.join(policy.learners)})")
    start = time.perf_counter()
    q = torch.cat([policy.learners[kind].q_values(states[test[i : i + 64]]) for i in range(0, len(test), 64)])
    score = {"network": config.network, "policy": str(source), "step": step,
             "seconds": round(time.perf_counter() - start, 1), "held_out": len(test), "held_out_kind": what,
             **held_out_scores(q, test, states, actions, rewards, names, kind)}  # fmt: skip
    _report(score, kind)
    return score


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.reward_fit", description=__doc__.splitlines()[0])
    parser.add_argument("source", type=Path, help="a run folder (its checkpoint.pt) or a checkpoint file")
    parser.add_argument("--networks", nargs="+", help="fresh networks to fit (default: smooth smooth_ego, none with "
                        "--policies)")  # fmt: skip
    parser.add_argument("--policies", nargs="+", type=Path, default=[],
                        help="trained policies (snapshots, kept-state folders) to score on the held-out fifth, "
                        "without fitting")  # fmt: skip
    parser.add_argument("--steps", type=bounded_int(1, 10**6), default=2400)
    parser.add_argument("--every", type=bounded_int(1, 10**6), default=600, help="score every this many steps")
    parser.add_argument("--json", type=Path)
    args = parser.parse_args(argv)
    import torch

    from marl_agents.checkpoint import CheckpointError
    from marl_agents.networks import NETWORKS

    torch.set_num_threads(1)
    if args.networks is None:
        args.networks = [] if args.policies else ["smooth", "smooth_ego"]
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
        results += [score_policy(*data, p) for p in args.policies]
    except (CheckpointError, ValueError) as exc:
        print(f"reward_fit: {exc}", file=sys.stderr)
        return 2
    if args.json:
        args.json.write_text(json.dumps({"source": str(path), "steps": args.steps, "scores": results}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
