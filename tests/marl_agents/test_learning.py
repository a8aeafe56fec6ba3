"""Learning, not just running: the fast network learns on the env (slow: ``nox -s slow``, about 11 minutes).

Single-robot rescue on the paper's full schedule (3750 decisions after a 94-decision warm-up, one update per
decision, gamma 0.2): the learnt policy must rescue at least twice as many objects as the uniform random policy
within the same simulated-tick budget, over 20 seeded test episodes. (The learning test that needs bootstrapping
is ``tests/marl_agents/test_learning_bootstrap.py``, in the fast suite.)
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from marl_agents.config import train_config
from marl_agents.evaluate import load_policy, objects_at, run_episodes
from marl_agents.trainer import Trainer


def _train_and_compare(config, run_dir, episodes: int = 20) -> tuple[float, float, int]:
    trainer = Trainer(config, run_dir, progress=False)
    try:
        trainer.train()
    finally:
        trainer.close()
    _, policy, _ = load_policy(run_dir)
    trained = run_episodes(config, policy, episodes, seed=0, progress=False)
    random = run_episodes(config, None, episodes, seed=0, progress=False)
    # The same tick budget for both: the shorter of the two mean episode lengths.
    budget = int(min(np.mean([e["ticks"][-1] for e in trained]), np.mean([e["ticks"][-1] for e in random])))
    learnt, chance = objects_at(trained, budget).mean(), objects_at(random, budget).mean()
    print(json.dumps({"experiment": config.experiment, "tick_budget": budget, "trained": learnt, "random": chance}))
    return float(learnt), float(chance), budget


@pytest.mark.slow
def test_fast_network_learns_single_robot_rescue(tmp_path):
    config = train_config("rescue_1-small_empty-base", network="fast", seed=0)
    learnt, chance, budget = _train_and_compare(config, tmp_path / "run")
    assert learnt >= 1.0
    assert learnt >= 2.0 * chance, f"trained {learnt:.2f} vs random {chance:.2f} objects by tick {budget}"
