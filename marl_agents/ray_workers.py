"""Env workers as Ray actors (``workers_backend=ray``): the same runners, round robin and results as the process
workers, anywhere in a Ray cluster. Imported only when a run asks for them, so ``import marl_agents`` never imports
Ray.

``ray.init()`` joins the cluster that ``RAY_ADDRESS`` names (``ray start`` sets it up), or starts Ray on this
machine. Each actor declares one CPU. What crosses the network per decision: the ready agent's action to the actor
and the step's result back (every agent's observation, float32 C x 96 x 96, and the infos: pickled, 109 KB for
rescue_1-small_empty-base, 579 KB for rescue_4-small_empty-ours, 723 KB for lifting_4-small_empty-ours).
"""

from __future__ import annotations

import contextlib
from typing import Any

import numpy as np
import ray

from marl_agents.env_runner import EnvRunner, StepResult
from marl_agents.errors import WorkerError


@ray.remote(num_cpus=1)
class _RayEnvRunner(EnvRunner):
    def node(self) -> str:
        return ray.get_runtime_context().get_node_id()

    def call(self, command: str, *payload: Any) -> Any:
        return getattr(self, command)(*payload)


class RayWorkers:
    """``n`` env runners as Ray actors; ``call`` / ``send`` / ``receive`` as the process workers' pipes."""

    def __init__(self, env_kwargs: dict[str, Any], n: int, seed: int):
        if not ray.is_initialized():
            ray.init(include_dashboard=False, log_to_driver=False)
        self.actors = [_RayEnvRunner.remote(env_kwargs, seed, k) for k in range(n)]
        self.nodes = ["?"] * n  # what an error names until the actors have said where they run
        self.nodes = [self._get(k, actor.node.remote()) for k, actor in enumerate(self.actors)]
        self._in_flight: list[ray.ObjectRef | None] = [None] * n

    def _get(self, k: int, ref: ray.ObjectRef) -> Any:
        try:
            return ray.get(ref)
        except ray.exceptions.RayActorError as error:
            raise WorkerError(f"env worker {k} (Ray actor on node {self.nodes[k]}) died: {error}; the run's last "
                              "checkpoint is intact, resume from it") from error  # fmt: skip
        except ray.exceptions.RayTaskError as error:
            raise WorkerError(f"env worker {k} (Ray actor on node {self.nodes[k]}): {error}") from error

    def call(self, k: int, command: str, *payload: Any) -> Any:
        return _writable(self._get(k, self.actors[k].call.remote(command, *payload)))

    def send(self, k: int, actions: dict[str, int]) -> None:
        self._in_flight[k] = self.actors[k].step.remote(actions)

    def receive(self, k: int) -> StepResult:
        ref, self._in_flight[k] = self._in_flight[k], None
        return _writable(self._get(k, ref))

    def close(self) -> None:
        for actor in self.actors:
            with contextlib.suppress(ray.exceptions.RayError, TimeoutError):  # a dead actor has nothing to close
                ray.get(actor.close.remote(), timeout=30)
            ray.kill(actor)
        self.actors = []


def _writable(result: Any) -> Any:
    # Arrays from Ray's object store are read-only views; the learner owns its observations (as with the pipes).
    if isinstance(result, StepResult):
        result.observations = {a: np.array(o) for a, o in result.observations.items()}
        result.infos = {a: {k: np.array(v) if isinstance(v, np.ndarray) else v for k, v in info.items()}
                        for a, info in result.infos.items()}  # fmt: skip
        if result.next_episode is not None:
            _writable(result.next_episode)
    return result
