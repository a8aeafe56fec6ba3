"""The training loop: ``Trainer(config, run_dir).train()``, or ``Trainer.resume(run_dir).train()``.

One loop iteration is one decision in one env worker, in the paper's order: choose epsilon, act for the ready agent,
send the action to its env worker, store the macro-transitions its previous step closed in the agent's type buffer,
every ``train_every`` steps update every type's Q-network, count the step toward the target updates, and checkpoint
every ``checkpoint_every`` steps.

With ``overlap_updates`` an update runs in a background thread while the team goes on acting for the
next ``train_every`` decisions; acting reads a copy of each network that is refreshed just before the next update
starts, so actions come from weights one update older than the sequential loop's (the authors' multi-process
trainer acts on a policy up to one round stale too). Batches are sampled in the loop's own thread at the update's
step, and the background update is joined before anything reads the weights (the next update, a target copy, a
checkpoint), so a run is reproducible exactly, resumes included. ``overlap_updates=false`` is the plain sequential
loop.
"""

from __future__ import annotations

import csv
import os
import random
import shutil
import signal
import threading
import time
import uuid
import warnings
from collections import defaultdict
from collections.abc import Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm.auto import tqdm

from marl_agents.checkpoint import CheckpointError, load_checked, save_atomic
from marl_agents.config import (
    ConfigError,
    TrainConfig,
    config_differences,
    describe_differences,
    from_dict,
    load_config,
    save_config,
)
from marl_agents.decision_log import DecisionLog
from marl_agents.envs import EnvPool, StepResult
from marl_agents.exploration import acts_on_ground_truth_intention, epsilon
from marl_agents.kept_state import (
    KEPT_NAME,
    DigestRing,
    RebuildReport,
    check_claim_for_resume,
    episode_rows,
    load_kept_state,
    new_segment,
    rebuild,
    release_claim,
    restore_learners,
    write_kept_state,
)
from marl_agents.logs import RunLogger, check_tracker
from marl_agents.memory import keep_freed_memory, trim_heap
from marl_agents.numerics import check_numerics
from marl_agents.policy import TeamPolicy
from marl_agents.replay import export_buffer, import_buffer
from marl_agents.transitions import MacroTransitionStitcher
from sim_env.infos import team_stats

TRIM_EVERY = 200  # steps between returning freed heap memory to the OS (marl_agents/memory.py)


class TrainingInterrupted(KeyboardInterrupt):
    """Training stopped on Ctrl-C (SIGINT) after saving a checkpoint; ``checkpoint`` is its path."""

    def __init__(self, step: int, checkpoint: Path):
        super().__init__(f"interrupted at decision {step}; checkpoint saved to {checkpoint}")
        self.step = step
        self.checkpoint = checkpoint


def resolve_device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cuda" and not torch.cuda.is_available():
        raise ConfigError("device=cuda was asked for but no CUDA device is available; valid here: auto, cpu")
    return torch.device(name)


def uses_worker_processes(config: TrainConfig) -> bool:
    """Env workers run in other processes (subprocesses, or Ray actors) when there are several, when updates overlap
    acting (the loop's thread then waits on a pipe while the env steps, leaving the interpreter to the update
    thread), or when they are Ray actors."""
    return config.num_workers > 1 or config.overlap_updates or config.workers_backend == "ray"


def learner_threads(config: TrainConfig, cores: int | None = None) -> int:
    """PyTorch threads for the learner process: ``torch_threads``, or the cores left after the env worker
    processes and, when updates overlap, the acting thread (at least one).

    Oversubscribed cores make PyTorch's threads wait on each other: a batch-8 update measured 2.3 s with two
    threads on two shared cores against 0.31 s with one.
    """
    if config.torch_threads:
        return config.torch_threads
    if cores is None:
        cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
    busy = (config.num_workers if uses_worker_processes(config) else 0) + (1 if config.overlap_updates else 0)
    return max(1, cores - busy)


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


def remove_stale_temporaries(run_dir: Path) -> list[Path]:
    """Delete the temporary files a killed checkpoint or policy write left (``.<name>.*.tmp``); returns them."""
    stale = [*run_dir.glob(".*.tmp"), *(run_dir / "policies").glob(".*.tmp")]
    for path in stale:
        path.unlink(missing_ok=True)
    return stale


@contextmanager
def _stop_on_sigint() -> Iterator[threading.Event]:
    """An event set by the first Ctrl-C (the loop then stops between steps); a second one interrupts at once."""
    stop = threading.Event()
    if threading.current_thread() is not threading.main_thread():
        yield stop  # signal handlers belong to the main thread; elsewhere Ctrl-C behaves as usual
        return

    def handler(signum, frame):
        if stop.is_set():
            raise KeyboardInterrupt
        stop.set()

    previous = signal.signal(signal.SIGINT, handler)
    try:
        yield stop
    finally:
        signal.signal(signal.SIGINT, previous)


class Trainer:
    """The training loop; ``Trainer(config, run_dir).train()`` or ``Trainer.resume(run_dir).train()``."""

    def __init__(self, config: TrainConfig, run_dir: Path, *, progress: bool = True, tracker: bool = True,
                 keep_to: Path | None = None, _resume_step: int | None = None):  # fmt: skip
        """``tracker=False`` logs to ``episodes.csv`` only, whatever the config's ``logger`` (tests, benchmarks);
        ``keep_to`` is a folder that receives the run's kept state at every checkpoint as well."""
        self.config = config
        self.run_dir = Path(run_dir)
        # Where the kept state goes at every checkpoint besides the run folder (a folder meant to be committed).
        self.keep_to = None if keep_to is None else Path(keep_to)
        self.progress = progress
        self._tracker = config.logger if tracker else "none"
        check_tracker(self._tracker)  # before the run folder, as the device: a refused tracker leaves nothing
        check_numerics(config.numerics)
        self.device = resolve_device(config.device)
        fresh = not self.run_dir.exists()
        self.run_dir.mkdir(parents=True, exist_ok=True)
        try:
            self._build(config, _resume_step)
        except BaseException:
            pool = getattr(self, "pool", None)
            if pool is not None:
                pool.close()
            if fresh:  # a run that could not start leaves no folder behind
                shutil.rmtree(self.run_dir, ignore_errors=True)
            raise

    def _build(self, config: TrainConfig, resume_step: int | None) -> None:
        remove_stale_temporaries(self.run_dir)
        if config.network == "paper" and self.device.type == "cpu":
            warnings.warn("the paper network costs seconds per update on a CPU; network=fast is made for CPUs",
                          stacklevel=2)  # fmt: skip
        self.threads = learner_threads(config)
        torch.set_num_threads(self.threads)
        keep_freed_memory()  # the update's activations reuse heap space instead of fresh pages (marl_agents.memory)
        random.seed(config.seed)
        np.random.seed(config.seed)
        torch.manual_seed(config.seed)
        self.rng = np.random.default_rng(config.seed)
        probe = make_env(config)
        self.channel_names = probe.channel_names()
        self.policy = TeamPolicy(probe, config, self.device)
        probe.close()
        self.pool = EnvPool(env_kwargs(config), config.num_workers, config.seed,
                            processes=uses_worker_processes(config), backend=config.workers_backend)  # fmt: skip
        self.stitchers = [MacroTransitionStitcher(config.bootstrap_truncation) for _ in range(config.num_workers)]
        self.held: list[StepResult | None] = list(self.pool.reset_all())
        self.in_flight = [False] * config.num_workers
        self.returns = [0.0] * config.num_workers
        self.step = 0
        self.episodes = 0
        self.update_stats: dict[str, list[float]] = defaultdict(list)
        # What a kept state needs to rebuild the buffers (marl_agents.kept_state): every decision's action, where
        # each episode started, the transitions stored per type and each replay slot's digest.
        self.decisions: DecisionLog | None = DecisionLog()
        self.stored = {kind: 0 for kind in self.policy.learners}
        self.digests = {kind: DigestRing(config.buffer_size) for kind in self.policy.learners}
        self._episode_seen = [-1] * config.num_workers
        self.run_info: dict[str, Any] = {"run_id": uuid.uuid4().hex, "segments": [new_segment(0)]}
        self.rebuild_report: RebuildReport | None = None
        self._executor = ThreadPoolExecutor(1, thread_name_prefix="learner") if config.overlap_updates else None
        self._pending: Future | None = None
        self._rate_mark = (0, time.perf_counter())  # (step, time) of the last logged episode, for decisions_per_s
        # Wall seconds per section of the loop since the trainer was built (env, act, store, sample, update,
        # update_wait, checkpoint): where a training decision's time goes (nox -s bench_learner prints it).
        self.timings: dict[str, float] = defaultdict(float)
        save_config(config, self.run_dir / "config.yaml")
        # A fresh start in a folder that a killed attempt left (no checkpoint yet) logs from step 0 again.
        self.logger = RunLogger(self.run_dir, self._tracker, resume_step=resume_step or 0, config=config.to_dict())

    # -- resume --------------------------------------------------------------------------------------------------
    @classmethod
    def resume(cls, run_dir: Path, *, take_over: bool = False, **kwargs: Any) -> Trainer:
        """Continue the run in ``run_dir`` exactly where its last checkpoint left it (refused if ``keep_to``'s claim
        says the run moved on elsewhere, or another machine holds it)."""
        run_dir = Path(run_dir)
        config = load_config(run_dir / "config.yaml")
        payload = load_checked(run_dir / "checkpoint.pt", kind="train", experiment=config.experiment)
        try:
            saved = from_dict(payload["config"])
        except (ConfigError, TypeError, AttributeError) as exc:
            raise CheckpointError(f"{run_dir}/checkpoint.pt holds no valid config: {exc}") from exc
        diff = config_differences(saved, config)
        if diff:
            raise CheckpointError(f"{run_dir}/config.yaml differs from its checkpoint in {', '.join(diff)}")
        keep_to = kwargs.get("keep_to")
        if keep_to is not None and "run" in payload:
            check_claim_for_resume(Path(keep_to), payload["run"]["run_id"], int(payload["step"]), take_over=take_over)
        trainer = cls(config, run_dir, _resume_step=int(payload["step"]), **kwargs)
        try:
            trainer._load(payload)
        except BaseException:
            trainer.close()
            raise
        return trainer

    @classmethod
    def resume_from_kept(cls, folder: Path, run_dir: Path, config: TrainConfig | None = None, *,
                         take_over: bool = False, other_commit: bool = False, **kwargs: Any) -> Trainer:  # fmt: skip
        """Continue a run from the kept state in ``folder`` in a fresh ``run_dir``, rebuilding its replay buffers
        by re-simulating the logged decisions (``marl_agents.kept_state``). Refuses a damaged, foreign, stale or
        claimed kept state, and a ``run_dir`` that already holds a run, before anything is trained."""
        kept = load_kept_state(folder, config, take_over=take_over, other_commit=other_commit)
        run_dir = Path(run_dir)
        if (run_dir / "checkpoint.pt").exists() or (run_dir / "policies").exists():
            raise CheckpointError(f"{run_dir} already holds a run; resume it with Trainer.resume, or rebuild the kept "
                                  "state in a fresh folder")  # fmt: skip
        config = from_dict(kept["config"])
        step = int(kept["step"])
        run_dir.mkdir(parents=True, exist_ok=True)
        rows = episode_rows(kept)
        with (run_dir / "episodes.csv").open("w", newline="") as f:  # the logs so far, as the run wrote them
            if rows:
                writer = csv.DictWriter(f, fieldnames=list(rows[0]))
                writer.writeheader()
                writer.writerows(rows)
        trainer = cls(config, run_dir, _resume_step=step, **kwargs)
        try:
            trainer._load_kept(kept, rows)
        except BaseException:
            trainer.close()
            raise
        return trainer

    def _load_kept(self, kept: dict, rows: list[dict]) -> None:
        self.step = int(kept["step"])
        self.episodes = int(kept["episodes"])
        restore_learners(self, kept)
        self.update_stats = defaultdict(list, {k: [float(v) for v in vs] for k, vs in kept["update_stats"].items()})
        self.decisions = DecisionLog.from_state_dict(kept["decisions"])
        self.stored = {kind: int(n) for kind, n in kept["stored"].items()}
        self.run_info = kept["run"]
        report = rebuild(self, kept, lambda res, a: self.policy.stored_state(res.observations[a], res.infos[a]))
        self.rebuild_report = report
        # The episode each worker last acted in (ended or not); -1 before its first action.
        self._episode_seen = list(report.acted_episodes)
        rebuilt = {"seconds": round(report.seconds, 2), "decisions_replayed": report.decisions_replayed,
                   "differing_transitions": report.differing, "same_platform": report.same_platform,
                   "realigned_episodes": report.realigned}  # fmt: skip
        self.run_info["segments"].append({**new_segment(self.step), "rebuilt": rebuilt})
        self.logger.replay_rows(rows)
        self._set_rng(kept["rng"])

    # -- the loop ------------------------------------------------------------------------------------------------
    def train(self) -> Path:
        """Run to the end of the budget; returns the final policy snapshot's path.

        Ctrl-C stops the loop after the current step, saves a checkpoint and raises ``TrainingInterrupted``.
        """
        cfg = self.config
        start_time, start_step = time.perf_counter(), self.step
        self._rate_mark = (self.step, start_time)
        bar = tqdm(total=cfg.total_steps, initial=self.step, disable=not self.progress, unit="dec",
                   desc=cfg.experiment, dynamic_ncols=True, mininterval=1.0)  # fmt: skip
        try:
            with _stop_on_sigint() as stop:
                while self.step < cfg.total_steps:
                    if stop.is_set():
                        self.save_checkpoint()
                        if self.keep_to is not None:  # a clean stop: another machine may take the run on
                            release_claim(self.keep_to)
                        raise TrainingInterrupted(self.step, self.run_dir / "checkpoint.pt")
                    self._one_step()
                    bar.update(1)
                    if self.step % 50 == 0 or self.step == cfg.total_steps:
                        rate = (self.step - start_step) / max(1e-9, time.perf_counter() - start_time)
                        recent = self.logger.recent_objects
                        bar.set_postfix(dec_s=f"{rate:.1f}", eps=f"{epsilon(self.step, cfg):.2f}",
                                        objects=f"{np.mean(recent):.1f}" if recent else "-")  # fmt: skip
                    if self.step % cfg.checkpoint_every == 0 or self.step == cfg.total_steps:
                        with self._timed("checkpoint"):
                            self.save_checkpoint()
        finally:
            bar.close()
        if not policy_path(self.run_dir, self.step).is_file():  # a run rebuilt from the kept state of its last step
            self.save_checkpoint()
        return policy_path(self.run_dir, self.step)

    @contextmanager
    def _timed(self, section: str) -> Iterator[None]:
        start = time.perf_counter()
        try:
            yield
        finally:
            self.timings[section] += time.perf_counter() - start

    def _one_step(self) -> None:
        cfg, t = self.config, self.step
        k = t % cfg.num_workers
        with self._timed("env"):
            taken = self._take(k)
        with self._timed("store"):
            result = self._absorb(k, taken)
        agent = result.ready_agent
        if agent is None:
            raise RuntimeError(f"env worker {k} returned a step with no ready agent and no episode end")
        if self.decisions is not None and result.episode != self._episode_seen[k]:
            self.decisions.record_start(k, result.episode, t, self.stored)
        self._episode_seen[k] = result.episode
        eps = epsilon(t, cfg)
        with self._timed("act"):
            action = self.policy.act(agent, result.observations[agent], result.infos[agent], eps, self.rng,
                                     acts_on_ground_truth_intention(t, cfg))  # fmt: skip
            state = self.policy.stored_state(result.observations[agent], result.infos[agent])
        self.stitchers[k].opened(agent, state, action)
        if self.decisions is not None:
            self.decisions.record_action(t, action)
        with self._timed("env"):  # a single env in this process steps here
            self.pool.send(k, {agent: action})
        self.in_flight[k] = True
        if t >= cfg.warmup_decisions and (t + 1) % cfg.train_every == 0:
            self._start_updates()
        for learner in self.policy.learners.values():
            if learner.target_copy_due():
                self._finish_updates()  # the copy reads the online weights: the update must be done
            learner.step_target()
        self.step = t + 1
        if self.step % TRIM_EVERY == 0:
            trim_heap()

    # -- updates -------------------------------------------------------------------------------------------------
    def _start_updates(self) -> None:
        """One update of every type that can: sampled here, run here or in the background thread."""
        self._finish_updates()
        with self._timed("sample"):
            batches = {kind: learner.sample() for kind, learner in self.policy.learners.items()
                       if learner.can_update()}  # fmt: skip
        if not batches:
            return
        if self._executor is None:
            with self._timed("update"):
                self._record(self._run_updates(batches))
        for learner in self.policy.learners.values():
            # Sequential: the weights after this update. Overlapped: after every update finished so far (joins for
            # target copies and checkpoints do not refresh them, so acting is the same with or without those joins).
            learner.sync_acting()
        if self._executor is not None:
            self._pending = self._executor.submit(self._run_updates, batches)

    def _run_updates(self, batches: dict) -> dict[str, dict[str, float]]:
        return {kind: self.policy.learners[kind].update(batch) for kind, batch in batches.items()}

    def _finish_updates(self) -> None:
        """Wait for the background update, if one is running, and record its losses."""
        if self._pending is not None:
            pending, self._pending = self._pending, None
            with self._timed("update_wait"):
                self._record(pending.result())

    def _record(self, results: dict[str, dict[str, float]]) -> None:
        for kind, stats in results.items():
            for key, value in stats.items():
                self.update_stats[f"{kind}/{key}"].append(value)

    # -- env results ---------------------------------------------------------------------------------------------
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
            by_type[self.policy.agent_types[transition.agent]].append(transition)
        for kind, transitions in by_type.items():
            self.policy.learners[kind].store(transitions)
            self.digests[kind].write(self.stored[kind], transitions)
            self.stored[kind] += len(transitions)
        self.returns[k] += sum(result.rewards.values())
        if not result.done:
            return result
        self._log_episode(k, result)
        self.stitchers[k].reset()
        self.returns[k] = 0.0
        assert result.next_episode is not None
        return result.next_episode

    def _log_episode(self, k: int, result: StepResult) -> None:
        team = team_stats(next(iter(result.infos.values())))
        losses = {key: float(np.mean(v)) for key, v in self.update_stats.items() if v}
        self.update_stats.clear()
        self.episodes += 1
        mean_of = lambda suffix: float(np.mean([v for key, v in losses.items() if key.endswith(suffix)]))  # noqa: E731
        now = time.perf_counter()
        mark_step, mark_time = self._rate_mark
        self._rate_mark = (self.step, now)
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
            # Training decisions per second of wall time since the previous episode ended (or the run resumed).
            "decisions_per_s": round((self.step - mark_step) / (now - mark_time), 2) if now > mark_time else "",
        }
        self.logger.episode(row)
        self.logger.scalars(self.step, {f"train/{key}": v for key, v in losses.items()})

    # -- checkpoints ---------------------------------------------------------------------------------------------
    def save_checkpoint(self) -> Path:
        """Write ``checkpoint.pt`` (everything to resume) and ``policies/policy_<step>.pt`` (networks only)."""
        self._finish_updates()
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
            "update_stats": {key: list(values) for key, values in self.update_stats.items()},
            "envs": self.pool.snapshots(),
            "rng": self.rng_state(),
            **self._kept_bookkeeping(),
        }
        path = self.run_dir / "checkpoint.pt"
        save_atomic(payload, path)
        if self.decisions is not None:  # a run started before decision logs existed has no kept state
            write_kept_state(self, *(f for f in (self.run_dir, self.keep_to) if f is not None))
        return path

    def rng_state(self) -> dict:
        return {
            "numpy_generator": self.rng.bit_generator.state,
            "numpy_global": _numpy_global_state(),
            "python": random.getstate(),
            "torch": torch.get_rng_state(),
            "cuda": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else [],
        }

    def _kept_bookkeeping(self) -> dict:
        self.run_info["segments"][-1]["to_step"] = self.step
        digests = {kind: torch.from_numpy(ring.values.copy()) for kind, ring in self.digests.items()}
        out = {"run": self.run_info, "stored": dict(self.stored), "episode_seen": list(self._episode_seen),
               "digests": digests}  # fmt: skip
        if self.decisions is not None:
            out["decisions"] = self.decisions.state_dict()
        return out

    def _load_bookkeeping(self, payload: dict) -> None:
        if "run" not in payload:  # a checkpoint from before kept states: it resumes, but keeps no state
            self.decisions = None
            return
        self.run_info = payload["run"]
        self.run_info["segments"].append(new_segment(self.step))
        self.stored = {kind: int(n) for kind, n in payload["stored"].items()}
        self._episode_seen = [int(e) for e in payload["episode_seen"]]
        for kind, ring in self.digests.items():
            ring.values[:] = payload["digests"][kind].numpy()
        self.decisions = DecisionLog.from_state_dict(payload["decisions"]) if "decisions" in payload else None

    def _load(self, payload: dict) -> None:
        self.step = int(payload["step"])
        self.episodes = int(payload["episodes"])
        for kind, learner in self.policy.learners.items():
            learner.load_state_dict(payload["learners"][kind])
            import_buffer(learner.buffer, payload["buffers"][kind])
        for stitcher, state in zip(self.stitchers, payload["stitchers"], strict=True):
            stitcher.load_state_dict({a: {**v, "state": v["state"].numpy()} for a, v in state.items()})
        self.returns = [float(r) for r in payload["returns"]]
        saved_stats = payload.get("update_stats", {})  # losses of updates since the last logged episode
        self.update_stats = defaultdict(list, {k: [float(v) for v in vs] for k, vs in saved_stats.items()})
        self.held = list(self.pool.restore(payload["envs"]))
        self.in_flight = [False] * self.config.num_workers
        self._load_bookkeeping(payload)
        self._set_rng(payload["rng"])

    def _set_rng(self, rng: dict) -> None:
        self.rng.bit_generator.state = rng["numpy_generator"]
        np.random.set_state(_numpy_global_from(rng["numpy_global"]))
        random.setstate(_tuples(rng["python"]))
        torch.set_rng_state(rng["torch"])
        if rng["cuda"]:
            torch.cuda.set_rng_state_all(rng["cuda"])

    def close(self) -> None:
        self._finish_updates()
        if self._executor is not None:
            self._executor.shutdown()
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


def _refuse_another_config(run_dir: Path, config: TrainConfig) -> None:
    """Raise ``CheckpointError`` if the run in ``run_dir`` was started with another config than ``config``: skipping
    or resuming it would hand back a run of settings nobody asked for (an override such as a noisy radio, lost)."""
    try:
        saved = load_config(run_dir / "config.yaml")
    except ConfigError as exc:
        raise CheckpointError(f"{run_dir} holds a run without a readable config.yaml: {exc}") from exc
    diff = config_differences(saved, config)
    if diff:
        shown = describe_differences(saved, config, diff)
        raise CheckpointError(f"{run_dir} holds a run of another config, which differs in {shown}: train this "
                              "config in another folder (another runs root), or resume that run as it is")  # fmt: skip


def train_or_resume(config: TrainConfig, run_dir: Path, progress: bool = True, keep_to: Path | None = None,
                    take_over: bool = False) -> tuple[Path, str]:  # fmt: skip
    """Train ``config`` in ``run_dir``: skip a finished run, resume an interrupted one from its checkpoint or, when
    the run folder is gone, from the kept state in ``keep_to``, else start it (keeping its state in ``keep_to``).

    Returns the final policy snapshot and what was done (``"skipped"``, ``"resumed"``, ``"rebuilt"`` or
    ``"trained"``).
    """
    run_dir = Path(run_dir)
    final = policy_path(run_dir, config.total_steps)
    if final.is_file() or (run_dir / "checkpoint.pt").is_file():
        _refuse_another_config(run_dir, config)
    if final.is_file():
        return final, "skipped"
    if (run_dir / "checkpoint.pt").is_file():
        trainer = Trainer.resume(run_dir, progress=progress, keep_to=keep_to, take_over=take_over)
        action = "resumed"
    elif keep_to is not None and (Path(keep_to) / KEPT_NAME).is_file():
        if run_dir.exists():  # what a killed attempt left before its first checkpoint: nothing to keep
            shutil.rmtree(run_dir)
        trainer = Trainer.resume_from_kept(keep_to, run_dir, config, take_over=take_over, progress=progress,
                                           keep_to=keep_to)  # fmt: skip
        action = "rebuilt"
    else:
        trainer, action = Trainer(config, run_dir, progress=progress, keep_to=keep_to), "trained"
    try:
        return trainer.train(), action
    finally:
        trainer.close()
