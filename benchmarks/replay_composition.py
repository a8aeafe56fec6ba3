"""What a foraging run's replay buffers hold: how many states carry an object, which channel was chosen, and what it
earned, read from a run folder's checkpoint.

A lifting team learns to deliver only from the transitions in which a robot carries an object; this tells how
few there are and what they pay (docs/reproduction.md's probes).

    python -m benchmarks.replay_composition RUN_DIR_OR_CHECKPOINT [--json F]

A state carries when its ``agents`` channel is 1.0 at the robot's own pixel (0.5: a lifting robot that carries
nothing); a robot type without a lift channel (pushers: their own pixel is always 1.0) never carries. Rewards of at
least 0.9 are deliveries (the success reward is 1, and the partial and penalty terms of one action rarely reach
0.1); rewards at most -0.9 hold a robot collision (-1). The median distance of the chosen targets from the robot
tells a team that dithers (short moves, which seldom push, lift or collide) from one that drives.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from benchmarks.probe_states import CENTRE
from benchmarks.probe_states import carrying as carries


def composition(checkpoint: Path) -> dict[str, dict]:
    """Per robot type: transitions, and for carrying and empty states their count, lift share and reward stats."""
    from marl_agents.checkpoint import CheckpointError, load_checked
    from marl_agents.config import from_dict
    from marl_agents.trainer import make_env

    payload = load_checked(checkpoint, kind="train")
    env = make_env(from_dict(payload["config"]))
    channel_names = list(env.channel_names())
    env.close()
    if "agents" not in channel_names:
        raise CheckpointError(f"{checkpoint}'s experiment has no agents channel (channels {channel_names})")
    agents_channel = channel_names.index("agents")
    out = {}
    for kind, exported in payload["buffers"].items():
        counted = count(exported, agents_channel, kind)
        if counted is not None:
            out[kind] = {"step": int(payload["step"]), **counted}
    return out


def count(exported: dict, agents_channel: int, kind: str = "lifting") -> dict | None:
    """One exported buffer (``marl_agents.replay.export_buffer``): its transitions, and for carrying and empty states
    their count, lift / drop share, mean reward, positive rewards, deliveries, robot collisions and the median
    distance of the chosen target from the robot (pixels). ``kind``: the buffer's robot type (a type that carries
    nothing, a pusher, has only empty states)."""
    from marl_agents.replay import exported_chunks

    carrying, channels, rewards, distances = [], [], [], []
    for chunk in exported_chunks(exported):
        states = chunk["observation"]
        size = states.shape[-1]
        carrying.append(carries(states, agents_channel, kind))
        channels.append((chunk["action"] // (size * size)).numpy())
        row, col = np.divmod((chunk["action"] % (size * size)).numpy(), size)
        distances.append(np.hypot(row - CENTRE, col - CENTRE))
        rewards.append(chunk["next.reward"].reshape(-1).numpy())
    if not carrying:
        return None
    carrying_all, channel_all, reward_all, distance_all = map(np.concatenate, (carrying, channels, rewards, distances))
    out: dict = {"transitions": int(carrying_all.size)}
    for name, mask in (("carrying", carrying_all), ("empty", ~carrying_all)):
        r = reward_all[mask]
        out[name] = {
            "transitions": int(mask.sum()),
            "lift_or_drop_share": float((channel_all[mask] == 1).mean()) if mask.any() else float("nan"),
            "reward_mean": float(r.mean()) if r.size else float("nan"),
            "positive": int((r > 0.01).sum()), "deliveries": int((r >= 0.9).sum()),
            "robot_collisions": int((r <= -0.9).sum()),
            "target_distance_px": float(np.median(distance_all[mask])) if mask.any() else float("nan"),
        }  # fmt: skip
    return out


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.replay_composition",
                                     description=__doc__.splitlines()[0])  # fmt: skip
    parser.add_argument("source", type=Path, help="a run folder (its checkpoint.pt) or a checkpoint file")
    parser.add_argument("--json", type=Path, help="write the composition as JSON")
    args = parser.parse_args(argv)
    from marl_agents.checkpoint import CheckpointError

    path = args.source / "checkpoint.pt" if args.source.is_dir() else args.source
    try:
        result = composition(path)
    except CheckpointError as exc:
        print(f"replay_composition: {exc}", file=sys.stderr)
        return 2
    print("| type | decision | states | of them | transitions | lift / drop share | mean reward | positive | "
          "deliveries | robot collisions | target distance (px) |\n" + "|---" * 11 + "|")  # fmt: skip
    for kind, c in result.items():
        for name in ("carrying", "empty"):
            g = c[name]
            print(f"| {kind} | {c['step']} | {c['transitions']} | {name} | {g['transitions']} "
                  f"| {g['lift_or_drop_share']:.0%} | {g['reward_mean']:.3f} | {g['positive']} | {g['deliveries']} "
                  f"| {g['robot_collisions']} | {g['target_distance_px']:.1f} |")  # fmt: skip
    if args.json:
        args.json.write_text(json.dumps(result, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
