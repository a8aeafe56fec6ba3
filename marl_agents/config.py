"""The training configuration: frozen, typed, derived from the experiment name, every field overridable.

>>> cfg = train_config("lifting_4-small_divider-ours", network="fast")
>>> cfg.total_decisions, cfg.warmup_decisions, cfg.train_every, cfg.gamma
(160000, 4000, 4, 0.85)

The schedule follows the paper's appendix (docs/behaviour.md#learner): a per-robot budget (40k decisions for lifting and
throwing, 60k for pushing, 3750 for rescue) times the number of robots; a random warm-up of 1/40 of the budget
before it; epsilon from 1 to 0.01 over the first 1/10; one update every ``n_robots`` decisions; gamma from the
reference's sweep list (0.75 for one robot, 0.85 for teams; rescue 0.2 and 0.35).
"""

from __future__ import annotations

import ast
import dataclasses
import importlib.util
import inspect
import itertools
import math
import types
import typing
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from marl_agents.errors import ConfigError
from marl_agents.numerics import NUMERICS

# Per-robot budgets (docs/behaviour.md#learner): the team budget is this times the robot count, for the costliest
# type present.
_BUDGET_PER_ROBOT = {"lifting": 40_000, "throwing": 40_000, "pushing": 60_000, "rescue": 3_750}
# The reference's gamma list and start indices (lifting / pushing / throwing at 0.75, rescue at 0.2; +1 for teams).
_GAMMAS = (0.2, 0.35, 0.5, 0.65, 0.75, 0.85)
_GAMMA_START = {"lifting": 4, "throwing": 4, "pushing": 4, "rescue": 0}

WARMUP_FRACTION = 0.025  # the warm-up, in random decisions before the budget, as a fraction of the budget
DISCOUNTS = ("constant", "smdp")
DEVICES = ("auto", "cpu", "cuda")
WORKER_BACKENDS = ("process", "ray")
MAX_SEED = 2**32 - 1  # numpy's legacy seeding, which the trainer seeds too, takes 32 bits


@dataclass(frozen=True)
class TrainConfig:
    """Everything a training run needs; saved next to the run as ``config.yaml``."""

    experiment: str
    """A paper experiment name (``sim_env.experiments()``), e.g. rescue_1-small_empty-base."""
    network: str = "paper"
    """Q-network (``marl_agents.networks.NETWORKS``): paper (the ResNet-18 FCN, for GPUs), fast (for CPUs),
    fast_fullview (fast seeing the whole map), smooth (a whole-map view through 6 x 6 and a smooth Q-map),
    smooth_ego (smooth conditioned on the robot's own state) and its variants smooth_ego_agent, smooth_ego_quarter
    and smooth_ego_scaled, smooth_wide, trunk24 (the paper's 24 x 24 trunk at width 24) or fast_fullres (the first
    CPU network); docs/learner.md compares them."""
    total_decisions: int = 160_000
    """The budget in team decisions (env steps), after the warm-up; the paper's per experiment by default."""
    warmup_decisions: int = 4_000
    """Random decisions before the budget, with no updates; 1/40 of total_decisions unless given."""
    batch_size: int = 32
    """Transitions per update."""
    buffer_size: int = 10_000
    """Replay capacity per robot type (FIFO)."""
    optimizer: str = "sgd"
    """Q-network optimiser: sgd (the paper's, with momentum) or adam (momentum unused; give it its own lr, such as
    2.5e-4)."""
    lr: float = 0.01
    """Learning rate of the optimiser."""
    momentum: float = 0.9
    """SGD momentum."""
    weight_decay: float = 1e-4
    """Weight decay (an L2 term in the gradient, with either optimiser)."""
    grad_clip: float = 100.0
    """Gradient norm clip of the Q-network."""
    exploration_fraction: float = 0.1
    """Fraction of the budget over which epsilon decays linearly from 1 to final_epsilon."""
    final_epsilon: float = 0.01
    """Epsilon after the decay."""
    train_every: int = 4
    """Decisions between updates (each robot type updates once); the team's robot count by default."""
    target_update_every: int = 1000
    """Decisions between target network copies, counted from the first (warm-up included)."""
    gamma: float = 0.85
    """Discount per macro-transition (the paper's per experiment by default)."""
    discount: str = "constant"
    """constant: gamma per macro-transition (the paper); smdp: gamma ** (duration_ticks / smdp_ticks_per_step)."""
    smdp_ticks_per_step: float = 30.0
    """Ticks that count as one discount step with discount=smdp."""
    bootstrap_truncation: bool = False
    """Bootstrap through the inactivity cutoff (the authors' code treats it as terminal)."""
    predicted_intention_fraction: float = 0.9
    """Predicted-intention runs act on the ground-truth intention map for this fraction of the budget."""
    num_workers: int = 1
    """Env worker processes, stepped round robin (one decision per worker per turn)."""
    workers_backend: str = "process"
    """Where the env workers run: process (subprocesses here; one worker steps in this process) or ray (Ray actors
    anywhere in the cluster that RAY_ADDRESS names, or on this machine; needs the cluster extra). The same results
    for the same seed."""
    seed: int = 0
    """Seeds the networks, the exploration and every env worker's episodes."""
    device: str = "auto"
    """auto (CUDA if present), cpu or cuda."""
    amp: bool = True
    """Mixed-precision updates: float16 with a gradient scaler on CUDA, bfloat16 on CPUs that have it natively."""
    numerics: str = "native"
    """native (each library's fastest code for this CPU, bfloat16 where the CPU has it: exact on one CPU model) or
    portable (every library pinned to its AVX2 code and float32: the same numbers on every x86-64 CPU, so a run
    moves between CPU models bit for bit; marl-train sets the pins itself, see marl_agents.numerics)."""
    channels_last: bool = True
    """Networks and batches in channels-last layout (faster convolutions on CPUs and GPUs)."""
    overlap_updates: bool = False
    """Updates run in a background thread while the team acts on the weights of the update before (for GPUs and
    many cores; on two CPU cores the sequential loop with both cores per update is as fast)."""
    torch_threads: int = 0
    """PyTorch threads of the learner process; 0 chooses the cores left after env workers and acting."""
    checkpoint_every: int = 1000
    """Decisions between checkpoints (and policy snapshots)."""
    logger: str = "tensorboard"
    """Experiment tracker, through TorchRL's loggers: tensorboard (<run>/tensorboard), wandb (the wandb extra; W&B's
    own settings such as WANDB_MODE=offline apply), mlflow (the mlflow extra; MLFLOW_TRACKING_URI, else
    <run>/mlflow.db), csv (TorchRL's CSV files in <run>/csv) or none. <run>/episodes.csv is written with any."""
    eval_episodes: int = 20
    """Test episodes of marl-eval."""
    eval_epsilon: float = 0.01
    """Epsilon of test episodes (the paper's evaluation acts with 0.01, not greedily)."""
    env: Mapping[str, Any] = field(default_factory=dict)
    """Env keywords on top of the experiment's (env.<name>=value on the command line)."""

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):  # types first (a TrainConfig built directly skips from_dict's parsing)
            if f.name != "experiment":
                object.__setattr__(self, f.name, _coerce(f.name, getattr(self, f.name)))
        if not isinstance(self.experiment, str):
            raise ConfigError(f"experiment must be a paper experiment name (a string), got {self.experiment!r}")
        object.__setattr__(self, "env", types.MappingProxyType(dict(self.env)))
        from marl_agents.logs import TRACKERS
        from marl_agents.networks import NETWORKS
        from sim_env import SimEnvError, env_config, experiment_settings  # here, not at import: --help stays instant

        try:
            experiment_settings(self.experiment)
        except SimEnvError as exc:  # the closest names and the valid ones are in its message
            raise ConfigError(str(exc)) from exc
        try:
            env_config(self.experiment, **self.env)  # every env.<name> override, checked before anything is built
        except (SimEnvError, TypeError) as exc:  # TypeError: a keyword that is not a string
            raise ConfigError(f"env override ({_env_overrides(self.env)}): {exc}") from exc
        from marl_agents.optimizers import OPTIMIZERS

        _choice("network", self.network, NETWORKS)  # the registry, so a registered network is accepted
        _choice("optimizer", self.optimizer, OPTIMIZERS)
        _choice("discount", self.discount, DISCOUNTS)
        _choice("device", self.device, DEVICES)
        _choice("workers_backend", self.workers_backend, WORKER_BACKENDS)
        _choice("numerics", self.numerics, NUMERICS)
        _choice("logger", self.logger, TRACKERS)  # the package is checked when a run starts (marl-eval needs none)
        if self.workers_backend == "ray" and importlib.util.find_spec("ray") is None:
            raise ConfigError("workers_backend=ray needs Ray: pip install 'spatial-intention-maps[cluster]'")
        for name in ("total_decisions", "batch_size", "buffer_size", "train_every", "target_update_every",
                     "num_workers", "checkpoint_every", "eval_episodes"):  # fmt: skip
            if getattr(self, name) < 1:
                raise ConfigError(f"{name} must be at least 1, got {getattr(self, name)}")
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, float) and not math.isfinite(value):
                raise ConfigError(f"{f.name} must be a finite number, got {value!r}")
        for name in ("momentum", "weight_decay"):
            if getattr(self, name) < 0:
                raise ConfigError(f"{name} must be >= 0, got {getattr(self, name)}")
        if not 0 <= self.seed <= MAX_SEED:
            raise ConfigError(f"seed must be an integer in 0..{MAX_SEED}, got {self.seed}")
        if self.torch_threads < 0:
            raise ConfigError(f"torch_threads must be >= 0 (0 chooses from the cores), got {self.torch_threads}")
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
    valid = list(valid)
    if value not in valid:
        raise ConfigError(f"unknown {name} {value!r}{_did_you_mean(value, valid)}; valid: {', '.join(valid)}")


def _did_you_mean(name: Any, valid: Iterable[str]) -> str:
    from sim_env.errors import did_you_mean  # here, not at import: --help stays instant

    return did_you_mean(name, valid)


def _env_overrides(env: Mapping[str, Any]) -> str:
    return ", ".join(f"env.{k}={v!r}" for k, v in env.items()) or "none"


def schedule(experiment: str) -> dict[str, Any]:
    """The paper's schedule for an experiment name (budget, warm-up, train frequency, gamma)."""
    from sim_env import SimEnvError, experiment_settings

    try:
        settings = experiment_settings(experiment)
    except SimEnvError as exc:
        raise ConfigError(str(exc)) from exc
    team = settings["team"]
    kinds = [kind for kind, _ in team]
    n_robots = sum(count for _, count in team)
    per_robot = max(_BUDGET_PER_ROBOT[k] for k in kinds)
    total = per_robot * n_robots
    gamma_index = min(_GAMMA_START[k] for k in kinds) + (1 if n_robots > 1 else 0)
    return {
        "total_decisions": total,
        "warmup_decisions": warmup_for(total),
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
    unknown = sorted(set(values) - set(_FIELDS), key=str)
    if unknown:
        hints = "".join(_did_you_mean(k, _FIELDS) for k in unknown)
        raise ConfigError(f"unknown config key(s) {', '.join(map(str, unknown))}{hints}; valid: {', '.join(_FIELDS)}")
    if "experiment" not in values:
        raise ConfigError("the config needs an 'experiment' (a paper experiment name)")
    return TrainConfig(**values)


# Settings that choose how a run executes, not what it learns: two runs that differ only in these (and the seed)
# are runs of one method, pooled in a table cell. Everything else (the network, the recipe, the env keywords, the
# precision of the updates) makes another method.
EXECUTION_KEYS = frozenset({"torch_threads", "num_workers", "workers_backend", "device", "checkpoint_every", "logger"})


def config_differences(a: TrainConfig, b: TrainConfig, ignore: Iterable[str] = ()) -> list[str]:
    """The config keys (sorted) whose values differ between ``a`` and ``b``, except those in ``ignore``."""
    left, right, skip = a.to_dict(), b.to_dict(), set(ignore)
    return sorted(key for key in left if key not in skip and left[key] != right[key])


def method_differences(a: TrainConfig, b: TrainConfig) -> list[str]:
    """The keys that make ``a`` and ``b`` different methods: all but the seed and ``EXECUTION_KEYS``."""
    return config_differences(a, b, ignore={"seed", *EXECUTION_KEYS})


def describe_differences(there: TrainConfig, asked: TrainConfig, keys: Iterable[str]) -> str:
    """``keys`` as ``"lr (0.01 there, 0.001 asked)"``, comma-separated: what a refusal names for each differing key."""
    left, right = there.to_dict(), asked.to_dict()
    return ", ".join(f"{key} ({left[key]!r} there, {right[key]!r} asked)" for key in keys)


def train_config(experiment: str, **overrides: Any) -> TrainConfig:
    """The paper's settings for ``experiment``, with ``overrides`` on top (any ``TrainConfig`` field).

    The warm-up follows the budget: overriding ``total_decisions`` alone gives a warm-up of 1/40 of the new budget.
    """
    paper = schedule(experiment)
    if "total_decisions" in overrides and "warmup_decisions" not in overrides:
        paper["warmup_decisions"] = warmup_for(overrides["total_decisions"])
    return from_dict({"experiment": experiment, **paper, **overrides})


def warmup_for(total_decisions: Any) -> Any:
    """The paper's random warm-up for a budget: 1/40 of it (left as it is if it is not a number: validation says)."""
    if isinstance(total_decisions, bool) or not isinstance(total_decisions, int):
        return 0
    return round(WARMUP_FRACTION * total_decisions)


def parse_overrides(items: Iterable[str]) -> dict[str, Any]:
    """``["network=fast", "total_decisions=2000", "env.max_cycles=50"]`` to a dict (values parsed as YAML)."""
    out: dict[str, Any] = {}
    for item in items:
        key, sep, raw = item.partition("=")
        if not sep or not key:
            raise ConfigError(f"override {item!r} is not of the form key=value")
        try:
            value = yaml.safe_load(raw) if raw else ""
        except yaml.YAMLError as exc:
            reason = " ".join(str(getattr(exc, "problem", None) or exc).split())
            raise ConfigError(f"override {item!r}: the value is not valid YAML ({reason})") from exc
        if key.startswith("env."):
            out.setdefault("env", {})[key[4:]] = value
        elif key not in _FIELDS or key == "experiment":
            valid = [k for k in _FIELDS if k != "experiment"]
            raise ConfigError(f"unknown config key {key!r}{_did_you_mean(key, valid)}; valid: {', '.join(valid)}"
                              " (env keywords as env.<name>)")  # fmt: skip
        else:
            out[key] = value
    return out


def field_docs() -> dict[str, str]:
    """Each ``TrainConfig`` field's docstring (the string under it in the source)."""
    tree = ast.parse(inspect.getsource(TrainConfig))
    body = tree.body[0].body  # type: ignore[attr-defined]
    docs = {}
    for node, after in itertools.pairwise(body):
        if isinstance(node, ast.AnnAssign) and isinstance(after, ast.Expr) and isinstance(after.value, ast.Constant):
            docs[node.target.id] = " ".join(str(after.value.value).split())  # type: ignore[attr-defined]
    return docs


def config_keys_help() -> str:
    """The config keys with their defaults and docstrings, for ``marl-train --help``."""
    docs = field_docs()
    lines = ["config keys (key=value; the experiment's paper schedule sets total_decisions, warmup_decisions,",
             "train_every and gamma):"]  # fmt: skip
    for f in dataclasses.fields(TrainConfig):
        if f.name == "experiment":
            continue
        default = f.default if f.default is not dataclasses.MISSING else "{}"
        lines.append(f"  {f.name}={default}")
        lines.append(f"      {docs.get(f.name, '')}")
    return "\n".join(lines)


def save_config(config: TrainConfig, path: Path) -> None:
    path.write_text(yaml.safe_dump(config.to_dict(), sort_keys=False))


def load_config(path: Path) -> TrainConfig:
    try:
        values = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise ConfigError(f"cannot read the run config {path}: {exc}") from exc
    if not isinstance(values, dict):
        raise ConfigError(f"{path} does not hold a config mapping")
    return from_dict(values)
