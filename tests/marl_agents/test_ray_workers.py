"""Env workers as Ray actors (workers_backend=ray): the same run as process workers, bit for bit, and a dead actor
stops training with an error naming the worker and its node, the checkpoint intact."""

from __future__ import annotations

import csv

import pytest

ray = pytest.importorskip("ray")
torch = pytest.importorskip("torch")

from marl_agents.checkpoint import load_checked  # noqa: E402
from marl_agents.config import ConfigError, train_config  # noqa: E402
from marl_agents.envs import WorkerError  # noqa: E402
from marl_agents.trainer import Trainer  # noqa: E402

EXPERIMENT = "rescue_1-small_empty-base"


def _config(**overrides):
    values = dict(network="fast", total_decisions=24, warmup_decisions=6, batch_size=4, buffer_size=32,
                  checkpoint_every=12, target_update_every=5, num_workers=2, torch_threads=1,
                  env={"max_cycles": 8})  # fmt: skip
    values.update(overrides)
    return train_config(EXPERIMENT, **values)


@pytest.fixture(scope="module")
def local_ray():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


def _train(config, run_dir):
    trainer = Trainer(config, run_dir, progress=False, tracker=False)
    actions = []
    send = trainer.pool.send
    trainer.pool.send = lambda k, a: (actions.append((trainer.step, k, dict(a))), send(k, a))[-1]
    try:
        trainer.train()
        weights = {kind: {k: v.clone() for k, v in learner.q_network.state_dict().items()}
                   for kind, learner in trainer.policy.learners.items()}  # fmt: skip
    finally:
        trainer.close()
    with (run_dir / "episodes.csv").open() as f:
        episodes = [{k: v for k, v in row.items() if k != "decisions_per_s"} for row in csv.DictReader(f)]
    return actions, weights, episodes


def test_ray_workers_give_the_same_run_as_process_workers(tmp_path, local_ray):
    process = _train(_config(), tmp_path / "process")
    actors = _train(_config(workers_backend="ray"), tmp_path / "ray")
    assert actors[0] == process[0]  # the same actions to the same workers in the same round-robin order
    assert actors[2] == process[2] and len(process[2]) > 0  # the same episodes
    for kind, weights in process[1].items():
        assert all(torch.equal(weights[k], actors[1][kind][k]) for k in weights)  # the same networks, bit for bit


def test_a_dead_ray_worker_names_itself_and_its_node_and_leaves_the_checkpoint(tmp_path, local_ray):
    config = _config(workers_backend="ray", total_decisions=40, checkpoint_every=8)
    trainer = Trainer(config, tmp_path, progress=False, tracker=False)
    save = trainer.save_checkpoint

    def save_then_kill_worker_1():
        path = save()
        ray.kill(trainer.pool.workers.actors[1])  # the actor's process dies, as on a lost node
        return path

    trainer.save_checkpoint = save_then_kill_worker_1
    with pytest.raises(WorkerError, match=r"env worker 1 \(Ray actor on node [0-9a-f]+\) died"):
        trainer.train()
    trainer.close()
    payload = load_checked(tmp_path / "checkpoint.pt", kind="train", experiment=EXPERIMENT)
    assert payload["step"] == 8  # the checkpoint written before the failure, whole
    resumed = Trainer.resume(tmp_path, progress=False, tracker=False)  # new actors replay the episodes
    try:
        resumed.train()
    finally:
        resumed.close()


def test_an_unknown_backend_is_refused():
    with pytest.raises(ConfigError, match="workers_backend.*process, ray"):
        _config(workers_backend="threads")
