"""Env workers: each env steps in its own process (or in this one when there is one), round robin.

One timestep = one env step in one worker (docs/behaviour.md#learner): the learner reads worker k's last result,
chooses the ready agent's action, sends it, and moves to worker k + 1 while worker k steps. Workers run concurrently
with the learner; the order of everything the learner sees is fixed, so runs are reproducible.

Every worker seeds episode e from ``(seed, worker, e)`` and logs the episode's actions; a checkpoint keeps that log
and a resume replays it on a fresh env (the simulator is deterministic), so training resumes exactly mid-episode.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import signal
from typing import Any

from marl_agents.env_runner import EnvRunner, StepResult
from marl_agents.errors import CheckpointError, ConfigError, WorkerError
from marl_agents.memory import keep_freed_memory


def _worker_main(conn, env_kwargs: dict, seed: int, worker: int) -> None:
    # Ctrl-C reaches the whole process group; the learner handles it (a final checkpoint needs these workers).
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    keep_freed_memory()  # as the learner's process does (marl_agents.memory)
    runner = EnvRunner(env_kwargs, seed, worker)
    try:
        while True:
            command, payload = conn.recv()
            if command == "close":
                break
            try:
                conn.send(("ok", getattr(runner, command)(*payload)))
            except Exception as exc:  # hand the error to the learner, which raises it
                conn.send(("error", f"{type(exc).__name__}: {exc}"))
    except (EOFError, KeyboardInterrupt):
        pass
    finally:
        runner.close()
        conn.close()


class _LocalWorker:
    """The single env, stepping in this process (a step runs at ``send``; ``receive`` hands its result over)."""

    def __init__(self, env_kwargs: dict[str, Any], seed: int):
        self.runner = EnvRunner(env_kwargs, seed, 0)
        self._result: StepResult | None = None

    def call(self, k: int, command: str, *payload: Any) -> Any:
        return getattr(self.runner, command)(*payload)

    def send(self, k: int, actions: dict[str, int]) -> None:
        self._result = self.runner.step(actions)

    def receive(self, k: int) -> StepResult:
        result, self._result = self._result, None
        return result

    def close(self) -> None:
        self.runner.close()


class _ProcessWorkers:
    """``n`` env runners in spawned subprocesses, one pipe each."""

    def __init__(self, env_kwargs: dict[str, Any], n: int, seed: int):
        ctx = mp.get_context("spawn")
        self._conns: list = []
        self._procs: list = []
        for k in range(n):
            parent, child = ctx.Pipe()
            proc = ctx.Process(target=_worker_main, args=(child, env_kwargs, seed, k), daemon=True)
            proc.start()
            child.close()
            self._conns.append(parent)
            self._procs.append(proc)

    def call(self, k: int, command: str, *payload: Any) -> Any:
        self._conns[k].send((command, payload))
        return self.receive(k)

    def send(self, k: int, actions: dict[str, int]) -> None:
        self._conns[k].send(("step", (actions,)))

    def receive(self, k: int) -> Any:
        status, value = self._conns[k].recv()
        if status == "error":
            raise WorkerError(f"env worker {k}: {value}")
        return value

    def close(self) -> None:
        for conn in self._conns:
            with contextlib.suppress(BrokenPipeError, OSError):
                conn.send(("close", ()))
        for proc in self._procs:
            proc.join(timeout=10)
            if proc.is_alive():
                proc.terminate()
        self._conns, self._procs = [], []


class EnvPool:
    """``n`` envs stepped round robin: in spawned subprocesses, in this process (``processes=False``, one env only),
    or as Ray actors (``backend="ray"``). Every kind of worker offers ``call``, ``send``, ``receive`` and ``close``."""

    def __init__(self, env_kwargs: dict[str, Any], n: int, seed: int, processes: bool | None = None,
                 backend: str = "process"):  # fmt: skip
        self.n = n
        self._pending: list[bool] = [False] * n
        if backend == "ray":  # Ray actors, anywhere in the cluster (marl_agents.ray_workers)
            from marl_agents.ray_workers import RayWorkers

            self.workers = RayWorkers(env_kwargs, n, seed)
            return
        if backend != "process":
            raise ConfigError(f"unknown workers backend {backend!r}; valid: process, ray")
        processes = n > 1 if processes is None else processes
        if not processes and n > 1:
            raise ValueError(f"{n} env workers need processes; only a single env can step in this process")
        self.workers = _ProcessWorkers(env_kwargs, n, seed) if processes else _LocalWorker(env_kwargs, seed)

    def _call(self, k: int, command: str, *payload: Any) -> Any:
        return self.workers.call(k, command, *payload)

    def reset_all(self) -> list[StepResult]:
        return [self._call(k, "reset") for k in range(self.n)]

    def send(self, k: int, actions: dict[str, int]) -> None:
        """Start worker k's step; ``receive`` collects it."""
        self.workers.send(k, actions)
        self._pending[k] = True

    def receive(self, k: int) -> StepResult:
        if not self._pending[k]:
            raise RuntimeError(f"worker {k} has no step in flight")
        self._pending[k] = False
        return self.workers.receive(k)

    def snapshots(self) -> list[dict]:
        return [self._call(k, "snapshot") for k in range(self.n)]

    def restore(self, snapshots: list[dict]) -> list[StepResult]:
        if len(snapshots) != self.n:
            raise CheckpointError(f"the checkpoint has {len(snapshots)} env workers; this run has {self.n}")
        return [self._call(k, "restore", s) for k, s in enumerate(snapshots)]

    def close(self) -> None:
        if self.workers is not None:
            self.workers.close()
            self.workers = None

    def __enter__(self) -> EnvPool:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
