"""TorchRL: the env as a TorchRL ``EnvBase`` (``PettingZooWrapper``) and the macro-transitions of the agents that acted.

>>> from sim_env.integrations.torchrl import torchrl_env, MacroTransitions
>>> env = torchrl_env("rescue_4-small_empty-ours")          # groups by robot type: env.group_map == {"rescue": [...]}
>>> rollout = env.rollout(100, policy)                      # or batches of torchrl.collectors.Collector
>>> transitions = MacroTransitions(env)(rollout)            # only the ready agents' actions, as single-agent rows

Every agent's action sits in the rollout at every step, but the env executes only the ready agent's
(``rollout[group, "info", "ready"]``, see ``ready_mask``); a learner that trains on every row trains on actions
that never happened. ``MacroTransitions`` turns rollouts into macro-transitions (observation at a decision,
action, reward summed until the agent's next decision, next observation, done flags, duration in ticks) with the keys
TorchRL's losses read (``observation``, ``action``, ``("next", "reward")``, ``("next", "done")`` ...), keeping open
transitions across collector batches.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.envs import PettingZooWrapper

import sim_env
from sim_env.errors import InvalidArgumentError
from sim_env.integrations.macro import SlotStitcher


def torchrl_env(experiment: str | None = None, *, device: str | torch.device = "cpu", **kwargs: Any):
    """A TorchRL ``PettingZooWrapper`` around ``sim_env.parallel_env`` (same arguments), grouped by robot type,
    with categorical actions. Infos land in ``(group, "info", key)``."""
    env = sim_env.parallel_env(experiment, **kwargs)
    return PettingZooWrapper(env=env, categorical_actions=True, device=device)


def ready_mask(td: TensorDictBase, group: str) -> torch.Tensor:
    """Bool (..., n_agents): which agents of ``group`` decide at this step (their action is the one executed)."""
    return td.get((group, "info", "ready")) > 0.5


class MacroTransitions:
    """Rollouts of a ``torchrl_env`` (time-major ``[T]``, or ``[B, T]`` for B envs) to macro-transitions.

    Call it on consecutive rollouts or collector batches of the same envs, in order: transitions still open at the
    end of a batch close in a later one. Returns a TensorDict ``[N]`` with ``observation``, ``action``, ``agent``
    (index in the group), ``duration`` and ``("next", ...)`` ``observation``,
    ``reward`` ``[1]``, ``done``, ``terminated``, ``truncated`` ``[1]``. Mixed teams give one call per group via
    ``group=``; observations of different groups may differ in shape.
    """

    def __init__(self, env: PettingZooWrapper, group: str | None = None, bootstrap_truncation: bool = False):
        groups = list(env.group_map)
        if group is None:
            if len(groups) != 1:
                raise InvalidArgumentError(f"this env has groups {groups}; pass group= one of them")
            group = groups[0]
        if group not in env.group_map:
            raise InvalidArgumentError(f"unknown group {group!r}; this env has {', '.join(groups)}")
        self.group = group
        self.n_agents = len(env.group_map[group])
        self.bootstrap_truncation = bootstrap_truncation
        self._stitchers: dict[int, SlotStitcher] = {}

    def reset(self) -> None:
        self._stitchers.clear()

    def __call__(self, rollout: TensorDictBase) -> TensorDict:
        if rollout.batch_dims == 1:
            rollout = rollout.unsqueeze(0)
        elif rollout.batch_dims != 2:
            shape = tuple(rollout.batch_size)
            raise InvalidArgumentError(f"expected a rollout of batch shape [T] or [B, T], got {shape}")
        rows: list[dict[str, Any]] = []
        g = self.group
        for b in range(rollout.batch_size[0]):
            stitcher = self._stitchers.setdefault(b, SlotStitcher(self.n_agents, self.bootstrap_truncation))
            env_rollout = rollout[b]
            arrays = {
                "ready": ready_mask(env_rollout, g).numpy(),
                "observation": env_rollout.get((g, "observation")).numpy(),
                "action": env_rollout.get((g, "action")).numpy(),
                "reward": env_rollout.get(("next", g, "reward"))[..., 0].numpy(),
                "next_ready": ready_mask(env_rollout.get("next"), g).numpy(),
                "next_observation": env_rollout.get(("next", g, "observation")).numpy(),
                "terminated": env_rollout.get(("next", g, "terminated"))[..., 0].numpy(),
                "truncated": env_rollout.get(("next", g, "truncated"))[..., 0].numpy(),
                "duration": env_rollout.get(("next", g, "info", "duration")).numpy().astype(np.int64),
            }
            for t in range(env_rollout.batch_size[0]):
                closed = stitcher.step(**{k: v[t] for k, v in arrays.items()})
                for i in range(len(closed)):
                    rows.append({"agent": int(closed.slot[i]), "observation": closed.observation[i],
                                 "action": closed.action[i], "reward": closed.reward[i],
                                 "next_observation": closed.next_observation[i], "terminated": closed.terminated[i],
                                 "truncated": closed.truncated[i], "duration": closed.duration[i]})  # fmt: skip
        return _as_tensordict(rows, rollout.get((g, "observation")).shape[-3:])


def _as_tensordict(rows: list[dict[str, Any]], obs_shape: torch.Size) -> TensorDict:
    n = len(rows)

    def observations(key: str) -> torch.Tensor:
        return torch.as_tensor(np.stack([r[key] for r in rows])) if n else torch.zeros((0, *obs_shape))

    def column(key: str, dtype: torch.dtype) -> torch.Tensor:
        return torch.as_tensor(np.asarray([r[key] for r in rows]), dtype=dtype).reshape(n)

    terminated = column("terminated", torch.bool)[:, None]
    truncated = column("truncated", torch.bool)[:, None]
    return TensorDict(
        {
            "observation": observations("observation"),
            "action": column("action", torch.int64),
            "agent": column("agent", torch.int64),
            "duration": column("duration", torch.int64),
            "next": {
                "observation": observations("next_observation"),
                "reward": column("reward", torch.float32)[:, None],
                "done": terminated | truncated,
                "terminated": terminated,
                "truncated": truncated,
            },
        },
        batch_size=[n],
    )
