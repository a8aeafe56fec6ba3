"""Learning on the env that only a bootstrapping learner can do (slow: ``nox -s slow``, about 35 minutes).

On ``lifting_1-small_empty`` a lift earns nothing by itself: the partial rewards and the success reward come in the
decisions after it, while the robot carries the object to the receptacle and drops it there. A learner with the
paper's discount (gamma 0.75 per decision) learns to go for objects through gamma * Q'(s'); a myopic one (gamma 0)
learns only what the next reward pays for (carrying and dropping) and picks objects up no more often than chance.
Both train the paper's schedule for lifting_1 (a 1000-decision warm-up, epsilon down to 0.01 over 4000 decisions)
for its first 9000 decisions, and are tested on the same 20 seeded episodes. Measured when the test was written
(2026-12-15, commit 5ddb6bd, one torch thread each): gamma 0.75 gathered 6.45 objects per episode, gamma 0 0.30,
and the uniform random policy 1.25; the thresholds leave room for other numerical libraries.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from marl_agents.config import train_config
from marl_agents.evaluate import load_policy, run_episodes
from marl_agents.trainer import train_or_resume

MIN_BOOTSTRAPPING = 4.0  # objects per test episode (of 10)
MAX_MYOPIC = 1.5  # about what chance gathers


def _objects_per_episode(gamma: float, run_dir) -> float:
    config = train_config("lifting_1-small_empty-base", network="fast", seed=0, total_decisions=9000,
                          warmup_decisions=1000, exploration_fraction=4 / 9, gamma=gamma, torch_threads=1)  # fmt: skip
    train_or_resume(config, run_dir, progress=False)
    _, policy, _ = load_policy(run_dir)
    episodes = run_episodes(config, policy, 20, seed=0, progress=False)
    return float(np.mean([e["objects"][-1] for e in episodes]))


@pytest.mark.slow
def test_only_the_bootstrapping_learner_learns_to_fetch_objects(tmp_path):
    bootstrapping = _objects_per_episode(0.75, tmp_path / "gamma_0.75")
    myopic = _objects_per_episode(0.0, tmp_path / "gamma_0")
    print(json.dumps({"objects_per_episode": {"gamma_0.75": bootstrapping, "gamma_0": myopic}}))
    assert bootstrapping >= MIN_BOOTSTRAPPING, f"gamma 0.75 gathered {bootstrapping:.2f} objects per episode"
    assert myopic <= MAX_MYOPIC, f"gamma 0 gathered {myopic:.2f} objects per episode: the test cannot tell them apart"
