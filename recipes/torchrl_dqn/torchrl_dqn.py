"""TorchRL's own DQN on a sim_env experiment: TorchRL's collector, Q-value modules, epsilon-greedy exploration, replay
buffer, DQN loss and target updater, with one Q-network shared by the agents of a robot type (independent learners).

    python recipes/torchrl_dqn/torchrl_dqn.py --experiment rescue_4-small_empty-ours --frames 20000

The one piece that is not off the shelf is :class:`sim_env.integrations.torchrl.MacroTransitions`: TorchRL's rollouts
hold every agent's action at every step, the env executes only the ready agent's, and the loss must see only those
(macro-transitions from a decision to the agent's next one). This is the recipe to copy when you bring TorchRL
components; ``marl_agents`` is the paper's learner (compressed replay, the paper's networks and schedules).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from typing import Any

import torch
from tensordict.nn import TensorDictModule, TensorDictSequential
from torch import nn
from torchrl.collectors import Collector
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.modules import EGreedyModule, QValueModule
from torchrl.objectives import DQNLoss, HardUpdate

from sim_env.integrations.torchrl import MacroTransitions, ready_mask, torchrl_env


def q_network(in_channels: int, action_channels: int, width: int = 32) -> nn.Module:
    """A small fully convolutional Q-network: one Q-value per (action channel, pixel), flattened to the action index."""
    return nn.Sequential(
        nn.Conv2d(in_channels, width, 3, padding=1), nn.ReLU(),
        nn.Conv2d(width, width, 3, padding=1), nn.ReLU(),
        nn.Conv2d(width, action_channels, 1), nn.Flatten(start_dim=-3),
    )  # fmt: skip


def train(experiment: str = "rescue_4-small_empty-ours", frames: int = 20000, frames_per_batch: int = 50,
          batch_size: int = 32, updates_per_batch: int = 2, buffer_size: int = 2000, gamma: float = 0.9,
          lr: float = 1e-4, target_update_interval: int = 250, seed: int = 0,
          log: Any = print) -> dict[str, Any]:  # fmt: skip
    """Train for ``frames`` env steps; returns the counts and the per-episode objects (for tests and logs)."""
    torch.manual_seed(seed)
    env = torchrl_env(experiment)
    env.set_seed(seed)
    (group,) = env.group_map  # the paper's homogeneous teams: one robot type, one shared network
    action_spec = env.full_action_spec[group, "action"]
    obs_shape = env.observation_spec[group, "observation"].shape[-3:]
    n_actions = action_spec.space.n
    net = q_network(obs_shape[0], n_actions // (obs_shape[1] * obs_shape[2]))
    # Acting: the whole group at once. Learning: flat single-agent macro-transitions. One network behind both.
    actor = TensorDictSequential(
        TensorDictModule(net, in_keys=[(group, "observation")], out_keys=[(group, "action_value")]),
        QValueModule(action_space="categorical", action_value_key=(group, "action_value"),
                     out_keys=[(group, "action"), (group, "action_value"), (group, "chosen_action_value")]),
    )  # fmt: skip
    explore = EGreedyModule(action_spec, eps_init=1.0, eps_end=0.05, annealing_num_steps=max(1, frames // 2),
                            action_key=(group, "action"))  # fmt: skip
    learner = TensorDictSequential(
        TensorDictModule(net, in_keys=["observation"], out_keys=["action_value"]),
        QValueModule(action_space="categorical"),
    )
    loss = DQNLoss(learner, action_space="categorical", delay_value=True, double_dqn=True)
    loss.make_value_estimator(gamma=gamma)  # one discount per macro-transition, as in the paper
    target = HardUpdate(loss, value_network_update_interval=target_update_interval)
    optimiser = torch.optim.Adam(loss.parameters(), lr=lr)
    buffer = TensorDictReplayBuffer(storage=LazyTensorStorage(buffer_size), batch_size=batch_size)
    macro = MacroTransitions(env, group)
    collector = Collector(env, TensorDictSequential(actor, explore), frames_per_batch=frames_per_batch,
                          total_frames=frames)  # fmt: skip
    stats: dict[str, Any] = {"frames": 0, "transitions": 0, "updates": 0, "episode_objects": [], "losses": []}
    start = time.perf_counter()
    for batch in collector:
        stats["frames"] += batch.numel()
        transitions = macro(batch)
        if len(transitions):
            buffer.extend(transitions)
            stats["transitions"] += len(transitions)
        done = batch.get(("next", "done"))[..., 0]
        gathered = batch.get(("next", group, "info", "team_objects_gathered"))[..., 0]
        stats["episode_objects"] += [int(v) for v in gathered[done]]
        explore.step(batch.numel())
        if len(buffer) >= batch_size:
            for _ in range(updates_per_batch):
                value = loss(buffer.sample())["loss"]
                optimiser.zero_grad()
                value.backward()
                optimiser.step()
                target.step()
                stats["updates"] += 1
                stats["losses"].append(value.detach().item())
        ready_agents = int(ready_mask(batch, group).sum())
        log(f"frames {stats['frames']}/{frames}  macro-transitions {stats['transitions']} "
            f"(ready decisions {ready_agents} this batch)  eps {float(explore.eps):.2f}  "
            f"loss {stats['losses'][-1] if stats['losses'] else math.nan:.4f}  "
            f"{stats['frames'] / (time.perf_counter() - start):.1f} frames/s")  # fmt: skip
    collector.shutdown()
    env.close()
    return stats


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--experiment", default="rescue_4-small_empty-ours")
    parser.add_argument("--frames", type=int, default=20000)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    stats = train(args.experiment, args.frames, seed=args.seed)
    print(f"{stats['transitions']} macro-transitions from {stats['frames']} frames, {stats['updates']} updates; "
          f"objects per finished episode: {stats['episode_objects']}")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
