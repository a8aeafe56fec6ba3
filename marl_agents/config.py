"""The training configuration: frozen, typed, derived from the experiment name, every field overridable.

>>> cfg = train_config("lifting_4-small_divider-ours", network="fast")
>>> cfg.total_decisions, cfg.warmup_decisions, cfg.train_every, cfg.gamma
(160000, 4000, 4, 0.85)

The schedule follows the paper's appendix and reference §8.3: a per-robot budget (40k decisions for lifting and
throwing, 60k for pushing, 3750 for rescue) times the number of robots; a random warm-up of 1/40 of the budget
before it; epsilon from 1 to 0.01 over the first 1/10; one update every ``n_robots`` decisions; gamma from the
reference's sweep list (0.75 for one robot, 0.85 for teams; rescue 0.2 and 0.35).
"""

from __future__ import annotations

import dataclasses
import types
import typing
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from marl_agents.networks import NETWORKS
from sim_env import experiment_settings

# Per-robot budgets (reference §8.3): the team budget is this times the robot count, for the costliest type present.
_BUDGET_PER_ROBOT = {"lifting": 40_000, "throwing": 40_000, "pushing": 60_000, "rescue": 3_750}
# The reference's gamma list and start indices (lifting / pushing / throwing at 0.75, rescue at 0.2; +1 for teams).
_GAMMAS = (0.2, 0.35, 0.5, 0.65, 0.75, 0.85)
_GAMMA_START = {"lifting": 4, "throwing": 4, "pushing": 4, "rescue": 0}

DISCOUNTS = ("constant", "smdp")
DEVICES = ("auto", "cpu", "cuda")


class ConfigError(ValueError):
    """A training configuration key or value that is not valid."""


@dataclass(frozen=True)
class TrainConfig:
    """Everything a training run needs; saved next to the run as ``config.yaml``."""

    experiment: str
    network: str = "paper"
    total_decisions: int = 160_000
    warmup_decisions: int = 4_000
    batch_size: int = 32
    buffer_size: int = 10_000
    lr: float = 0.01
    momentum: float = 0.9
    weight_decay: float = 1e-4
    grad_clip: float = 100.0
    exploration_fraction: float = 0.1
    final_epsilon: float = 0.01
    train_every: int = 4
    target_update_every: int = 1000
    gamma: float = 0.85
    discount: str = "constant"  # "smdp": gamma ** (duration_ticks / smdp_ticks_per_step)
    smdp_ticks_per_step: float = 30.0
    bootstrap_truncation: bool = False  # the reference treats the inactivity cutoff as terminal
    predicted_intention_fraction: float = 0.9
    num_workers: int = 1
    seed: int = 0
    device: str = "auto"
    amp: bool = True  # mixed precision, used on CUDA only
    checkpoint_every: int = 1000
    eval_episodes: int = 20
    eval_epsilon: float = 0.01
    env: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "env", types.MappingProxyType(dict(self.env)))
        experiment_settings(self.experiment)  # raises with the valid names if unknown
        _choice("network", self.network, NETWORKS)  # the registry, so a registered network is accepted
        _choice("discount", self.discount, DISCOUNTS)
        _choice("device", self.device, DEVICES)
        for name in ("total_decisions", "batch_size", "buffer_size", "train_every", "target_update_every",
                     "num_workers", "checkpoint_every", "eval_episodes"):  # fmt: skip
            if getattr(self, name) < 1:
                raise ConfigError(f"{name} must be at least 1, got {getattr(self, name)}")
        if self.warmup_decisions < 0:
            raise ConfigError(f"warmup_decisions must be >= 0, got {self.warmup_decisions}")
        if self.buffer_size < self.batch_size:
            raise ConfigError(f"buffer_size ({self.buffer_size}) must hold at least one batch ({self.batch_size})")
        for name in ("gamma", "exploration_fraction", "final_epsilon", "eval_epsilon", "predicted_intention_fraction"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ConfigError(f"{name} must lie in [0, 1], got {getattr(self, name)}")
        for name in ("lr", "smdp_ticks_per_step", "grad_clip"):
            if getattr(self, name) <= 0:
                raise ConfigError(f"{name} must be positive, got {getattr(self, name)}")

    @property
    def total_steps(self) -> int:
        """Warm-up plus budget: the loop's length in env steps (decisions), as in the reference."""
        return self.warmup_decisions + self.total_decisions

    def to_dict(self) -> dict[str, Any]:
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        d["env"] = dict(self.env)
        return d

    def replace(self, **overrides: Any) -> TrainConfig:
        return from_dict({**self.to_dict(), **overrides})


def _choice(name: str, value: Any, valid: Iterable[str]) -> None:
    if value not in valid:
        raise ConfigError(f"unknown {name} {value!r}; valid: {', '.join(valid)}")


def schedule(experiment: str) -> dict[str, Any]:
    """The paper's schedule for an experiment name (budget, warm-up, train frequency, gamma)."""
    settings = experiment_settings(experiment)
    team = settings["team"]
    kinds = [kind for kind, _ in team]
    n_robots = sum(count for _, count in team)
    per_robot = max(_BUDGET_PER_ROBOT[k] for k in kinds)
    total = per_robot * n_robots
    gamma_index = min(_GAMMA_START[k] for k in kinds) + (1 if n_robots > 1 else 0)
    return {
        "total_decisions": total,
        "warmup_decisions": round(0.025 * total),
        "train_every": n_robots,
        "gamma": _GAMMAS[gamma_index],
    }


_FIELDS = {f.name: f for f in dataclasses.fields(TrainConfig)}
_HINTS = typing.get_type_hints(TrainConfig)


def _coerce(name: str, value: Any) -> Any:
    hint = _HINTS[name]
    if hint is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{name} must be true or false, got {value!r}")
        return value
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{name} must be an integer, got {value!r}")
        return value
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{name} must be a number, got {value!r}")
        return float(value)
    if hint is str:
        if not isinstance(value, str):
            raise ConfigError(f"{name} must be a string, got {value!r}")
        return value
    if not isinstance(value, Mapping):
        raise ConfigError(f"{name} must be a mapping of env keywords, got {value!r}")
    return dict(value)


def from_dict(values: Mapping[str, Any]) -> TrainConfig:
    """A config from plain values (a saved ``config.yaml``); unknown keys are refused."""
    unknown = sorted(set(values) - set(_FIELDS))
    if unknown:
        raise ConfigError(f"unknown config key(s) {', '.join(unknown)}; valid: {', '.join(_FIELDS)}")
    if "experiment" not in values:
        raise ConfigError("the config needs an 'experiment' (a paper experiment name)")
    return TrainConfig(**{k: _coerce(k, v) if k != "experiment" else v for k, v in values.items()})


def train_config(experiment: str, **overrides: Any) -> TrainConfig:
    """The paper's settings for ``experiment``, with ``overrides`` on top (any :class:`TrainConfig` field)."""
    return from_dict({"experiment": experiment, **schedule(experiment), **overrides})


def parse_overrides(items: Iterable[str]) -> dict[str, Any]:
    """``["network=fast", "total_decisions=2000", "env.max_cycles=50"]`` to a dict (values parsed as YAML)."""
    out: dict[str, Any] = {}
    for item in items:
        key, sep, raw = item.partition("=")
        if not sep or not key:
            raise ConfigError(f"override {item!r} is not of the form key=value")
        value = yaml.safe_load(raw) if raw else ""
        if key.startswith("env."):
            out.setdefault("env", {})[key[4:]] = value
        elif key not in _FIELDS or key == "experiment":
            raise ConfigError(f"unknown config key {key!r}; valid: {', '.join(k for k in _FIELDS if k != 'experiment')}"
                              " (env keywords as env.<name>)")  # fmt: skip
        else:
            out[key] = value
    return out


def save_config(config: TrainConfig, path: Path) -> None:
    path.write_text(yaml.safe_dump(config.to_dict(), sort_keys=False))


def load_config(path: Path) -> TrainConfig:
    try:
        values = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise ConfigError(f"cannot read the run config {path}: {exc}") from exc
    if not isinstance(values, dict):
        raise ConfigError(f"{path} does not hold a config mapping")
    return from_dict(values)
