"""The CPU networks' updates compute what they computed when the campaign's runs began.

The campaign's runs move between CPU models under portable numerics, and a row's seeds may come from different
commits (benchmarks/campaign.sh): a change to the learner that keeps these digests keeps every number of a run. The
digests are those of commit 5630298, whose patch convolution (a 2 x 2 stride-2 convolution of the input) sums in
another order than the rearranged copy and 1x1 convolution before it: 9af5d03 and older give the weight digests
843d0ebd0f6f, d34cd0b21c55 and ed098173cd02 (docs/benchmarks.md, "One campaign run's cost"). Six double-DQN updates
of each network on seeded synthetic transitions, in a child started under the pins.
"""

from __future__ import annotations

import json
import platform
import subprocess
import sys

import pytest
import torch

RECORDED_TORCH = "2.13.0+cpu"
DIGESTS = {  # network: (weights after six updates, the acting Q-map of one state), sha256 prefixes
    "fast": ("0b4147d04ccf", "260286f52239"),
    "smooth_ego": ("5135df6a1b80", "d253b5ea02a5"),
    "trunk24": ("ac23bc82b5b4", "7f4dc232e638"),
}
_CHILD = """
import hashlib, json, sys
import numpy as np, torch
from marl_agents.config import train_config
from marl_agents.learner import TypeLearner
from marl_agents.transitions import MacroTransition
torch.set_num_threads(1)
out = {}
for network in sys.argv[1:]:
    torch.manual_seed(0)
    cfg = train_config("lifting_4-small_empty-ours", network=network, buffer_size=128)
    learner = TypeLearner("lifting", 5, 1, cfg, torch.device("cpu"))
    rng = np.random.default_rng(0)
    transitions = [MacroTransition("lifting_0", rng.random((5, 96, 96), np.float32).round(1), int(rng.integers(9216)),
                                   float(rng.random()), rng.random((5, 96, 96), np.float32).round(1),
                                   bool(rng.random() < 0.1), False, 30) for _ in range(128)]
    learner.store(transitions)
    torch.manual_seed(1)
    for _ in range(6):
        learner.update()
        learner.step_target()
    weights = hashlib.sha256()
    for key, value in learner.q_network.state_dict().items():
        weights.update(key.encode())
        weights.update(value.contiguous().numpy().tobytes())
    q = learner.q_values(transitions[0].state[None]).numpy().tobytes()
    out[network] = [weights.hexdigest()[:12], hashlib.sha256(q).hexdigest()[:12]]
print(json.dumps(out))
"""


@pytest.mark.skipif(platform.machine() not in ("x86_64", "AMD64"), reason="portable numerics pin x86-64 CPUs")
@pytest.mark.skipif(torch.__version__ != RECORDED_TORCH, reason=f"digests recorded with torch {RECORDED_TORCH}")
def test_portable_updates_compute_the_recorded_numbers():
    command = [sys.executable, "-m", "marl_agents.numerics", sys.executable, "-c", _CHILD, *DIGESTS]
    done = subprocess.run(command, capture_output=True, text=True, check=True)
    digests = {name: tuple(pair) for name, pair in json.loads(done.stdout.strip().splitlines()[-1]).items()}
    assert digests == DIGESTS
