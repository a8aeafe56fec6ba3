"""Learning that only a bootstrapping learner can do: the reward comes one decision after the action that earns it.

A two-decision problem fed through the learner's real path (stitcher -> store -> sample -> DQNLoss -> SGD): at the
start state the left half of the map is marked, and a first action anywhere in the left half leads to a state where
every action earns 1; an action in the right half leads to one where nothing does. The first action itself earns
nothing, so its value comes only from the bootstrap term gamma * Q'(s'). A learner with the paper's discount learns
Q(start, left) about gamma above Q(start, right); a myopic one (here gamma ** ticks, the defect this test was written
for: an effective discount of about 1e-3) cannot tell the halves apart, and the test checks that it cannot.
"""

from __future__ import annotations

import numpy as np
import torch

from marl_agents.config import train_config
from marl_agents.learner import TypeLearner
from marl_agents.transitions import MacroTransitionStitcher

AGENT = "lifting_0"
TICKS = 40  # each decision lasts 40 ticks, a typical macro-action
N_ACTIONS = 2 * 96 * 96


def _maps() -> dict[str, np.ndarray]:
    start, good, bad = np.zeros((3, 3, 96, 96), np.float32)
    start[0, :, :48] = 1.0  # the left half: first actions there lead to the rewarding state
    good[1] = 1.0
    bad[2] = 1.0
    return {"start": start, "good": good, "bad": bad}


def _train(episodes: int = 400, **overrides) -> tuple[TypeLearner, np.ndarray]:
    cfg = train_config(
        "lifting_4-small_empty-ours",
        network="fast",
        batch_size=16,
        buffer_size=512,
        target_update_every=20,
        **overrides,
    )  # fmt: skip  (gamma 0.85)
    torch.manual_seed(0)
    learner = TypeLearner("lifting", 3, 2, cfg, torch.device("cpu"))
    maps, rng = _maps(), np.random.default_rng(0)
    stitcher = MacroTransitionStitcher()
    info = {AGENT: {"ready": True, "duration": TICKS}}

    def close(reward: float, state: np.ndarray, terminated: bool):
        return stitcher.step({AGENT: reward}, {AGENT: terminated}, {AGENT: False}, info, lambda _: state)

    for _ in range(episodes):
        first = int(rng.integers(N_ACTIONS))  # uniform behaviour: Q-learning is off-policy
        reached = maps["good"] if first % 96 < 48 else maps["bad"]
        stitcher.opened(AGENT, maps["start"], first)
        learner.store(close(0.0, reached, terminated=False))
        stitcher.opened(AGENT, reached, int(rng.integers(N_ACTIONS)))
        learner.store(close(1.0 if reached is maps["good"] else 0.0, reached, terminated=True))
        stitcher.reset()
        if learner.can_update():
            learner.update()
            learner.sync_acting()
        learner.step_target()
    return learner, maps["start"]


def _halves(learner: TypeLearner, start: np.ndarray) -> tuple[float, float]:
    """Mean Q-values of the start state's left and right halves (over both action channels)."""
    q = learner.q_values(start[None])[0]
    return float(q[..., :48].mean()), float(q[..., 48:].mean())


# The learnt values are noisy (each update trains 16 of 18,432 pixels, and the max over the next state's pixels is
# biased upward), so the criterion is a clear gap rather than gamma exactly, and the myopic learner is held to the
# same criterion and must fail it. Measured over 400 episodes: gaps of 0.4 to 2.2 with the paper's discount (three
# seeds), -0.16 to 0.02 with the myopic one.
PASSING_GAP = 0.3


def test_the_paper_discount_learns_the_value_of_a_delayed_reward():
    learner, start = _train()
    left, right = _halves(learner, start)
    assert left - right > PASSING_GAP, f"Q(start, left) {left:.3f} vs Q(start, right) {right:.3f}; expected ~0.85 apart"


def test_a_myopic_learner_fails_the_same_problem():
    # The target r + gamma**40 * Q': what the defective learner computed.
    learner, start = _train(discount="smdp", smdp_ticks_per_step=1.0)
    left, right = _halves(learner, start)
    assert left - right < PASSING_GAP, f"a myopic learner passed: Q(start, left) {left:.3f} vs right {right:.3f}"
