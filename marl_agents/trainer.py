"""``marl-train <experiment> [key=value ...]``: independent double-DQN on a paper experiment.

    marl-train rescue_1-small_empty-base network=fast
    marl-train lifting_4-small_divider-ours network=fast num_workers=2 --run-dir runs/my_run
    marl-train --resume runs/my_run

One loop iteration is one decision in one env worker (reference §8.5): choose epsilon, act for the ready agent, step
the env, stitch the macro-transitions and store them in the agent's type buffer, every ``train_every`` steps update
every type's Q-network, count the step toward the target updates, and checkpoint every ``checkpoint_every`` steps.
"""

from __future__ import annotations

import argparse
import random
import sys
import time
import warnings
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm.auto import tqdm

from marl_agents.checkpoint import CheckpointError, load_checked, save_atomic
from marl_agents.config import ConfigError, TrainConfig, load_config, parse_overrides, save_config, train_config
from marl_agents.envs import EnvPool, StepResult
from marl_agents.exploration import acts_on_ground_truth_intention, epsilon
from marl_agents.logs import RunLogger
from marl_agents.memory import trim_heap
from marl_agents.policy import TeamPolicy, robot_type
from marl_agents.replay import export_buffer, import_buffer
from marl_agents.transitions import MacroTransitionStitcher

TRIM_EVERY = 200  # steps between returning freed heap memory to the OS (marl_agents/memory.py)


def resolve_device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cuda" and not torch.cuda.is_available():
        raise ConfigError("device=cuda was asked for but no CUDA device is available; valid here: auto, cpu")
    return torch.device(name)


def env_kwargs(config: TrainConfig) -> dict[str, Any]:
    return {"experiment": config.experiment, **config.env}


def make_env(config: TrainConfig, **extra: Any):
    import sim_env

    kwargs = {**env_kwargs(config), **extra}  # extra (render_mode, a tighter max_cycles) wins over the config
    return sim_env.parallel_env(kwargs.pop("experiment"), **kwargs)


def policy_path(run_dir: Path, step: int) -> Path:
    return run_dir / "policies" / f"policy_{step:08d}.pt"


def latest_policy(run_dir: Path) -> Path:
    policies = sorted((run_dir / "policies").glob("policy_*.pt"))
    if not policies:
        raise CheckpointError(f"{run_dir} has no policy snapshot (policies/policy_*.pt); train it first")
    return policies[-1]


class Trainer:
    """The training loop; ``Trainer(config, run_dir).train()`` or ``Trainer.resume(run_dir).train()``."""

    def __init__(self, config: TrainConfig, run_dir: Path, *, progress: bool = True, tensorboard: bool = True):
        self.config = config
        self.run_dir = Path(run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self.progress = progress
        self.device = resolve_device(config.device)
        if config.network == "paper" and self.device.type == "cpu":
            warnings.warn("the paper network costs about 10 s per update on a CPU; network=fast is made for CPUs",
                          stacklevel=2)  # fmt: skip
        random.seed(config.seed)
        np.random.seed(config.seed)
        torch.manual_seed(config.seed)
        self.rng = np.random.default_rng(config.seed)
        probe = make_env(config)
        self.channel_names = probe.channel_names()
        self.policy = TeamPolicy(probe, config, self.device)
        probe.close()
        self.pool = EnvPool(env_kwargs(config), config.num_workers, config.seed)
        self.stitchers = [MacroTransitionStitcher(config.bootstrap_truncation) for _ in range(config.num_workers)]
        self.held: list[StepResult | None] = list(self.pool.reset_all())
        self.in_flight = [False] * config.num_workers
        self.returns = [0.0] * config.num_workers
        self.step = 0
        self.episodes = 0
        self.update_stats: dict[str, list[float]] = defaultdict(list)
        save_config(config, self.run_dir / "config.yaml")
        self.logger = RunLogger(self.run_dir, tensorboard=tensorboard)

    # -- resume --------------------------------------------------------------------------------------------------
    @classmethod
    def resume(cls, run_dir: Path, **kwargs: Any) -> Trainer:
        """Continue the run in ``run_dir`` exactly where its last checkpoint left it."""
        run_dir = Path(run_dir)
        config = load_config(run_dir / "config.yaml")
        payload = load_checked(run_dir / "checkpoint.pt", kind="train", experiment=config.experiment)
        saved = TrainConfig(**{**payload["config"], "env": payload["config"]["env"]})
        if saved != config:
            diff = sorted(k for k, v in config.to_dict().items() if saved.to_dict()[k] != v)
            raise CheckpointError(f"{run_dir}/config.yaml differs from its checkpoint in {', '.join(diff)}")
        trainer = cls(config, run_dir, **kwargs)
        trainer._load(payload)
        return trainer

    # -- the loop ------------------------------------------------------------------------------------------------
    def train(self) -> Path:
        """Run to the end of the budget; returns the final policy snapshot's path."""
        cfg = self.config
        start_time, start_step = time.perf_counter(), self.step
        bar = tqdm(total=cfg.total_steps, initial=self.step, disable=not self.progress, unit="dec",
                   desc=cfg.experiment, dynamic_ncols=True, mininterval=1.0)  # fmt: skip
        try:
            while self.step < cfg.total_steps:
                self._one_step()
                bar.update(1)
                if self.step % 50 == 0 or self.step == cfg.total_steps:
                    rate = (self.step - start_step) / max(1e-9, time.perf_counter() - start_time)
                    recent = self.logger.recent_objects
                    bar.set_postfix(dec_s=f"{rate:.1f}", eps=f"{epsilon(self.step, cfg):.2f}",
                                    objects=f"{np.mean(recent):.1f}" if recent else "-")  # fmt: skip
                if self.step % cfg.checkpoint_every == 0 or self.step == cfg.total_steps:
                    self.save_checkpoint()
        finally:
            bar.close()
        return policy_path(self.run_dir, self.step)

    def _one_step(self) -> None:
        cfg, t = self.config, self.step
        k = t % cfg.num_workers
        result = self._absorb(k, self._take(k))
        agent = result.ready_agent
        if agent is None:
            raise RuntimeError(f"env worker {k} returned a step with no ready agent and no episode end")
        eps = epsilon(t, cfg)
        action = self.policy.act(agent, result.observations[agent], result.infos[agent], eps, self.rng,
                                 acts_on_ground_truth_intention(t, cfg))  # fmt: skip
        state = self.policy.stored_state(result.observations[agent], result.infos[agent])
        self.stitchers[k].opened(agent, state, action)
        self.pool.send(k, {agent: action})
        self.in_flight[k] = True
        if t >= cfg.warmup_decisions and (t + 1) % cfg.train_every == 0:
            for kind, learner in self.policy.learners.items():
                if learner.can_update():
                    for key, value in learner.update().items():
                        self.update_stats[f"{kind}/{key}"].append(value)
        for learner in self.policy.learners.values():
            learner.step_target()
        self.step = t + 1
        if self.step % TRIM_EVERY == 0:
            trim_heap()

    def _take(self, k: int) -> StepResult:
        if self.held[k] is not None:
            result, self.held[k] = self.held[k], None
            return result
        self.in_flight[k] = False
        return self.pool.receive(k)

    def _absorb(self, k: int, result: StepResult) -> StepResult:
        """Store the transitions this result closes; at an episode's end log it and move to the next episode."""
        stitched = self.stitchers[k].step(
            result.rewards,
            result.terminations,
            result.truncations,
            result.infos,
            lambda a: self.policy.stored_state(result.observations[a], result.infos[a]),
        )
        by_type = defaultdict(list)
        for transition in stitched:
            by_type[robot_type(transition.agent)].append(transition)
        for kind, transitions in by_type.items():
            self.policy.learners[kind].store(transitions)
        self.returns[k] += sum(result.rewards.values())
        if not result.done:
            return result
        self._log_episode(k, result)
        self.stitchers[k].reset()
        self.returns[k] = 0.0
        assert result.next_episode is not None
        return result.next_episode

    def _log_episode(self, k: int, result: StepResult) -> None:
        team = next(iter(result.infos.values()))["team"]
        losses = {key: float(np.mean(v)) for key, v in self.update_stats.items() if v}
        self.update_stats.clear()
        self.episodes += 1
        mean_of = lambda suffix: float(np.mean([v for key, v in losses.items() if key.endswith(suffix)]))  # noqa: E731
        row = {
            "step": self.step,
            "worker": k,
            "episode": result.episode,
            "objects": team["objects_gathered"],
            "simulated_ticks": team["simulated_ticks"],
            "decisions": team["decisions"],
            "robot_collisions": team["robot_collisions"],
            "obstacle_collisions": team["obstacle_collisions"],
            "return": round(self.returns[k], 4),
            "epsilon": round(epsilon(self.step, self.config), 4),
            "loss": round(mean_of("/loss"), 6) if losses else "",
            "td_error": round(mean_of("/td_error"), 6) if losses else "",
        }
        self.logger.episode(row)
        self.logger.scalars(self.step, {f"train/{key}": v for key, v in losses.items()})

    # -- checkpoints ---------------------------------------------------------------------------------------------
    def save_checkpoint(self) -> Path:
        """Write ``checkpoint.pt`` (everything to resume) and ``policies/policy_<step>.pt`` (networks only)."""
        for k in range(self.config.num_workers):  # collect steps in flight; they are absorbed at their turn
            if self.in_flight[k]:
                self.held[k] = self.pool.receive(k)
                self.in_flight[k] = False
        meta = {"experiment": self.config.experiment, "step": self.step, "config": self.config.to_dict()}
        save_atomic({**meta, "kind": "policy", "channel_names": list(self.channel_names),
                     "policy": self.policy.policy_state_dict()}, policy_path(self.run_dir, self.step))  # fmt: skip
        payload = {
            **meta,
            "kind": "train",
            "episodes": self.episodes,
            "learners": {kind: learner.state_dict() for kind, learner in self.policy.learners.items()},
            "buffers": {kind: export_buffer(learner.buffer) for kind, learner in self.policy.learners.items()},
            "stitchers": [_tensors(s.state_dict()) for s in self.stitchers],
            "returns": list(self.returns),
            "envs": self.pool.snapshots(),
            "rng": {
                "numpy_generator": self.rng.bit_generator.state,
                "numpy_global": _numpy_global_state(),
                "python": random.getstate(),
                "torch": torch.get_rng_state(),
                "cuda": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else [],
            },
        }
        path = self.run_dir / "checkpoint.pt"
        save_atomic(payload, path)
        return path

    def _load(self, payload: dict) -> None:
        self.step = int(payload["step"])
        self.episodes = int(payload["episodes"])
        for kind, learner in self.policy.learners.items():
            learner.load_state_dict(payload["learners"][kind])
            import_buffer(learner.buffer, payload["buffers"][kind])
        for stitcher, state in zip(self.stitchers, payload["stitchers"], strict=True):
            stitcher.load_state_dict({a: {**v, "state": v["state"].numpy()} for a, v in state.items()})
        self.returns = [float(r) for r in payload["returns"]]
        self.held = list(self.pool.restore(payload["envs"]))
        self.in_flight = [False] * self.config.num_workers
        rng = payload["rng"]
        self.rng.bit_generator.state = rng["numpy_generator"]
        np.random.set_state(_numpy_global_from(rng["numpy_global"]))
        random.setstate(_tuples(rng["python"]))
        torch.set_rng_state(rng["torch"])
        if rng["cuda"]:
            torch.cuda.set_rng_state_all(rng["cuda"])

    def close(self) -> None:
        self.pool.close()
        self.logger.close()


def _tensors(state: dict) -> dict:
    return {a: {**v, "state": torch.from_numpy(np.ascontiguousarray(v["state"]))} for a, v in state.items()}


def _numpy_global_state() -> dict:
    name, keys, pos, has_gauss, gauss = np.random.get_state()
    return {"name": name, "keys": torch.from_numpy(keys.astype(np.int64)), "pos": int(pos),
            "has_gauss": int(has_gauss), "gauss": float(gauss)}  # fmt: skip


def _numpy_global_from(state: dict) -> tuple:
    keys = state["keys"].numpy().astype(np.uint32)
    return state["name"], keys, state["pos"], state["has_gauss"], state["gauss"]


def _tuples(value: Any) -> Any:
    # torch.load returns lists where random.getstate() gave tuples; setstate wants the tuples back.
    return tuple(_tuples(v) for v in value) if isinstance(value, list | tuple) else value


def train_or_resume(config: TrainConfig, run_dir: Path, progress: bool = True) -> tuple[Path, str]:
    """Train ``config`` in ``run_dir``: skip a finished run, resume an interrupted one, else start it.

    Returns the final policy snapshot and what was done (``"skipped"``, ``"resumed"`` or ``"trained"``).
    """
    run_dir = Path(run_dir)
    final = policy_path(run_dir, config.total_steps)
    if final.is_file():
        return final, "skipped"
    if (run_dir / "checkpoint.pt").is_file():
        trainer, action = Trainer.resume(run_dir, progress=progress), "resumed"
    else:
        trainer, action = Trainer(config, run_dir, progress=progress), "trained"
    try:
        return trainer.train(), action
    finally:
        trainer.close()


def default_run_dir(experiment: str) -> Path:
    return Path("runs") / f"{experiment}-{time.strftime('%Y%m%d-%H%M%S')}"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="marl-train", description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    parser.add_argument("experiment", nargs="?", help="a paper experiment name, e.g. rescue_1-small_empty-base")
    parser.add_argument("overrides", nargs="*", help="config overrides key=value (env keywords as env.<name>=...)")
    parser.add_argument("--run-dir", type=Path, help="where to write the run (default: runs/<experiment>-<time>)")
    parser.add_argument("--resume", type=Path, metavar="RUN_DIR", help="continue the run in RUN_DIR")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if args.resume is not None:
            trainer = Trainer.resume(args.resume, progress=not args.no_progress)
        else:
            if args.experiment is None:
                raise ConfigError("give an experiment name (see sim_env.experiments()) or --resume RUN_DIR")
            config = train_config(args.experiment, **parse_overrides(args.overrides))
            trainer = Trainer(config, args.run_dir or default_run_dir(config.experiment),
                              progress=not args.no_progress)  # fmt: skip
    except (ConfigError, CheckpointError) as exc:
        print(f"marl-train: {exc}", file=sys.stderr)
        return 2
    try:
        final = trainer.train()
    finally:
        trainer.close()
    print(f"trained {trainer.config.experiment} for {trainer.step} decisions; policy: {final}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
