"""BenchMARL: the paper's experiments as BenchMARL tasks, with macro-action masks, and a spatial Q-map model.

>>> from benchmarl.algorithms import IqlConfig
>>> from benchmarl.experiment import Experiment, ExperimentConfig
>>> from sim_env.integrations.benchmarl import SimEnvTask, SpatialQMapConfig
>>> task = SimEnvTask.from_experiment("rescue_1-small_empty-base")        # any name of sim_env.experiments()
>>> Experiment(task=task, algorithm_config=IqlConfig.get_from_yaml(), model_config=SpatialQMapConfig(),
...            seed=0, config=ExperimentConfig.get_from_yaml()).run()

Every experiment of the paper is a member of the ``SimEnvTask`` enum (its name upper-cased, ``-`` as ``_``:
``SimEnvTask.RESCUE_1_SMALL_EMPTY_BASE``) and is registered, as BenchMARL documents for tasks of its own, in
``benchmarl.environments.task_config_registry`` under ``sim_env/<lower-cased member name>`` when this module is
imported. Agents are grouped by robot type (``lifting``, ``pushing`` ...: TorchRL's PettingZoo grouping), so
BenchMARL trains one policy per type, as the paper does.

The env runs inside ``sim_env.integrations.action_mask.MacroActionMask``: each group has an ``action_mask`` (the map
for the agent that decides, only CONTINUE for the busy ones), which BenchMARL's discrete algorithms (IQL, VDN, QMIX,
MAPPO, IPPO ...) read. Observations stay channel-first ``(C, 96, 96)`` maps at ``(group, "observation",
"observation")``; ``SpatialQMapConfig`` is a small fully convolutional model whose output is the spatial action map
plus one CONTINUE value (BenchMARL's own ``Cnn`` expects channel-last images and ends in a dense layer over 18433
actions). Importing this module needs BenchMARL (``pip install 'spatial-intention-maps[benchmarl]'``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from enum import Enum
from typing import Any

import torch
from benchmarl.environments import Task, TaskClass, task_config_registry
from benchmarl.models.common import Model, ModelConfig
from tensordict import TensorDictBase
from torch import nn
from torchrl.data import Composite
from torchrl.envs import EnvBase, PettingZooWrapper

import sim_env
from sim_env.errors import InvalidArgumentError
from sim_env.integrations.action_mask import OBSERVATION, MacroActionMask

ENV_NAME = "sim_env"


def member_name(experiment: str) -> str:
    """The ``SimEnvTask`` member of an experiment: ``rescue_1-small_empty-base`` -> ``RESCUE_1_SMALL_EMPTY_BASE``."""
    return experiment.replace("-", "_").upper()


@dataclass
class TaskConfig:
    """A sim_env BenchMARL task's config (BenchMARL's ``TaskConfig`` schema)."""

    experiment: str
    """A paper experiment name (``sim_env.experiments()``)."""
    max_cycles: int = 400
    """Env steps (team decisions) before an episode is truncated; also BenchMARL's evaluation rollout length."""
    env: dict[str, Any] = field(default_factory=dict)
    """Keywords of ``sim_env.parallel_env`` on top of the experiment's."""


class SimEnvTaskClass(TaskClass):
    """How BenchMARL builds a sim_env task: the parallel env, masked, in TorchRL's ``PettingZooWrapper``."""

    def __init__(self, name: str, config: dict[str, Any]):
        config = asdict(TaskConfig(**{"experiment": _experiment_of(name), **(config or {})}))
        sim_env.env_config(config["experiment"], max_cycles=config["max_cycles"], **config["env"])  # refuse early
        super().__init__(name, config)

    def get_env_fun(self, num_envs: int, continuous_actions: bool, seed: int | None,
                    device: Any) -> Callable[[], EnvBase]:  # fmt: skip
        config = dict(self.config)

        def make() -> EnvBase:
            env = sim_env.parallel_env(config["experiment"], max_cycles=config["max_cycles"], **config["env"])
            return PettingZooWrapper(env=MacroActionMask(env), categorical_actions=True, device=device, seed=seed)

        return make

    def supports_continuous_actions(self) -> bool:
        return False

    def supports_discrete_actions(self) -> bool:
        return True

    def has_render(self, env: EnvBase) -> bool:
        return False  # rgb_array frames exist (render_mode), but BenchMARL's videos need torchvision's writer

    def max_steps(self, env: EnvBase) -> int:
        return int(self.config["max_cycles"])

    def group_map(self, env: EnvBase) -> dict[str, list[str]]:
        return env.group_map

    def _observation_entries(self, env: EnvBase, keep: str) -> Composite:
        spec = env.observation_spec.clone()
        for group in self.group_map(env):
            for key in list(spec[group].keys()):
                if key != keep:
                    del spec[group][key]
        return spec

    def observation_spec(self, env: EnvBase) -> Composite:
        return self._observation_entries(env, "observation")

    def action_mask_spec(self, env: EnvBase) -> Composite:
        return self._observation_entries(env, "action_mask")

    def info_spec(self, env: EnvBase) -> Composite | None:
        return self._observation_entries(env, "info")

    def state_spec(self, env: EnvBase) -> Composite | None:
        return None

    def action_spec(self, env: EnvBase) -> Composite:
        return env.full_action_spec

    @staticmethod
    def log_info(batch: TensorDictBase) -> dict[str, float]:
        """Objects gathered by the team, the paper's measure, at the episode ends of a batch."""
        out = {}
        done = batch.get(("next", "done")).squeeze(-1)
        if not done.any():
            return out
        for group in batch:
            key = ("next", group, "info", "team_objects_gathered")
            if isinstance(group, str) and key in batch.keys(True, True):  # every agent holds the team's count
                out["collection/objects_per_episode"] = batch.get(key)[..., 0][done].float().mean().item()
        return out

    @staticmethod
    def env_name() -> str:
        return ENV_NAME


def _experiment_of(name: str) -> str:
    by_member = {member_name(e): e for e in sim_env.experiments()}
    if name not in by_member:
        raise InvalidArgumentError(f"no sim_env experiment for the task {name!r}; the tasks are the names of "
                                   "sim_env.experiments(), upper-cased with '-' as '_'")  # fmt: skip
    return by_member[name]


class _SimEnvTaskBase(Task):
    @staticmethod
    def associated_class() -> type[TaskClass]:
        return SimEnvTaskClass

    def get_from_yaml(self, path: str | None = None) -> TaskClass:
        """The task with its default config (no yaml is shipped: the experiment name is the config), or the config in
        the yaml at ``path``."""
        if path is None:
            return self.get_task(config={})
        return super().get_from_yaml(path)

    @classmethod
    def from_experiment(cls, experiment: str, **config: Any) -> TaskClass:
        """The task of a paper experiment name, with ``TaskConfig`` fields (``max_cycles``, ``env``) on top."""
        sim_env.experiment_settings(experiment)  # the unknown-name error lists the valid ones
        return cls[member_name(experiment)].get_task(config=config)


SimEnvTask: type[Enum] = _SimEnvTaskBase("SimEnvTask", [(member_name(e), None) for e in sim_env.experiments()])
"""Every paper experiment as a BenchMARL task (``SimEnvTask.RESCUE_1_SMALL_EMPTY_BASE.get_task()``)."""

task_config_registry.update({f"{ENV_NAME}/{task.name.lower()}": task for task in SimEnvTask})


# -- the model ---------------------------------------------------------------------------------------------------
class _QMapNet(nn.Module):
    """Fully convolutional: a first conv of stride ``stride``, a dilated conv stack at that resolution, a 1x1 conv to
    ``map_channels`` Q-maps upsampled bilinearly to full resolution, and (for the CONTINUE action, or a critic's
    values) global pooling to ``extra`` outputs."""

    def __init__(self, in_channels: int, map_channels: int, extra: int, width: int, depth: int, stride: int = 1):
        super().__init__()
        layers: list[nn.Module] = [nn.Conv2d(in_channels, width, 3, stride=stride, padding=1), nn.ReLU()]
        for i in range(1, depth):
            dilation = 2 ** (i - 1)  # the receptive field doubles with each layer: about 2 ** depth * stride pixels
            layers += [nn.Conv2d(width, width, 3, padding=dilation, dilation=dilation), nn.ReLU()]
        self.body = nn.Sequential(*layers)
        self.stride = stride
        self.map_head = nn.Conv2d(width, map_channels, 1) if map_channels else None
        self.pooled_head = nn.Linear(width, extra)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        batch = x.shape[:-3]
        x = x.reshape(-1, *x.shape[-3:])
        h = self.body(x)
        pooled = self.pooled_head(h.mean((-2, -1)))
        if self.map_head is None:
            out = pooled
        else:
            q_map = self.map_head(h)
            if self.stride > 1:  # the Q-map at the observation's resolution, smooth between the coarse pixels
                q_map = nn.functional.interpolate(q_map, size=x.shape[-2:], mode="bilinear", align_corners=False)
            out = torch.cat([q_map.flatten(1), pooled], dim=1)
        return out.reshape(*batch, out.shape[-1])


# What BenchMARL passes every model (its Model's constructor arguments); the config's own fields come on top.
_MODEL_ARGUMENTS = ("input_spec", "output_spec", "agent_group", "input_has_agent_dim", "n_agents", "centralised",
                    "share_params", "device", "action_spec", "model_index", "is_critic")  # fmt: skip


class SpatialQMap(Model):
    """A BenchMARL model for sim_env's map observations: per agent, Q-values over the spatial action map and
    CONTINUE (output size ``C * 96 * 96 + 1``); any other output size (a critic's) comes from global pooling."""

    def __init__(self, width: int, depth: int, stride: int, **kwargs: Any):
        super().__init__(**{k: kwargs.pop(k) for k in _MODEL_ARGUMENTS})
        (in_spec,) = [s for s in self.input_spec.values(True, True)]
        channels, height, width_px = in_spec.shape[-3:]
        outputs = self.output_leaf_spec.shape[-1]
        map_channels = (outputs - 1) // (height * width_px) if (outputs - 1) % (height * width_px) == 0 else 0
        extra = 1 if map_channels else outputs
        n_nets = 1 if self.share_params else self.n_agents
        self.nets = nn.ModuleList(
            [_QMapNet(channels, map_channels, extra, width, depth, stride).to(self.device) for _ in range(n_nets)]
        )

    def _perform_checks(self) -> None:
        super()._perform_checks()
        specs = list(self.input_spec.values(True, True))
        if len(specs) != 1 or len(specs[0].shape) < 3:
            raise InvalidArgumentError(f"SpatialQMap takes one (C, H, W) map input, got {self.input_spec}")

    def _forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        x = tensordict.get(self.in_keys[0])
        if not self.input_has_agent_dim or len(self.nets) == 1:  # a global input, or one network for the group
            res = self.nets[0](x)
        else:
            res = torch.stack([net(x[..., i, :, :, :]) for i, net in enumerate(self.nets)], dim=-2)
        if self.input_has_agent_dim and not self.output_has_agent_dim:
            res = res.mean(-2)  # centralised and shared: one value for the team
        tensordict.set(self.out_key, res)
        return tensordict


@dataclass
class SpatialQMapConfig(ModelConfig):
    """BenchMARL model config of ``SpatialQMap``."""

    width: int = 32
    """Channels of each conv layer."""
    depth: int = 5
    """Conv layers: the first of stride ``stride``, then dilations 1, 2, 4, ..."""
    stride: int = 2
    """The first layer's stride: the stack runs at 1 / stride of the map's resolution (about stride ** 2 times
    cheaper; dilated convolutions are slow on CPUs), and the Q-map is upsampled back bilinearly."""

    @staticmethod
    def associated_class() -> type[Model]:
        return SpatialQMap


__all__ = ["OBSERVATION", "SimEnvTask", "SimEnvTaskClass", "SpatialQMap", "SpatialQMapConfig", "TaskConfig",
           "member_name"]  # fmt: skip
