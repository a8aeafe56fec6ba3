"""The discount, through the path the data takes in training: stitcher -> store -> sample -> DQNLoss.

Each test builds macro-transitions with :class:`MacroTransitionStitcher` from step results, stores them in a real
:class:`TypeLearner`, samples a batch as training does and compares the TD targets TorchRL computes with a hand
computation from the transitions themselves (matched by their unique actions), for both discount modes, terminal and
truncated transitions included. A second group lists every key the TorchRL parts read by default and holds each to
what the learner stores.
"""

from __future__ import annotations

import copy
import dataclasses

import numpy as np
import pytest
import torch

from marl_agents.config import train_config
from marl_agents.learner import DISCOUNT_EXPONENT_KEY, TypeLearner
from marl_agents.replay import DURATION_KEY, TRANSITION_KEYS, transitions_to_tensordict
from marl_agents.transitions import MacroTransition, MacroTransitionStitcher

AGENTS = ("rescue_0", "rescue_1", "rescue_2")
GAMMA = 0.35  # rescue_4's


def _learner(**overrides) -> TypeLearner:
    values = dict(network="fast", batch_size=64, buffer_size=64, amp=False)
    values.update(overrides)
    cfg = train_config("rescue_4-small_empty-ours", **values)
    torch.manual_seed(0)
    return TypeLearner("rescue", 4, 2, cfg, torch.device("cpu"))


def _episode(stitcher: MacroTransitionStitcher, rng: np.random.Generator, end: str) -> list[MacroTransition]:
    """One short episode of three agents: decisions with rewards during others' turns, then ``end``."""
    out: list[MacroTransition] = []
    state = lambda a: rng.random((4, 96, 96)).astype(np.float32)  # noqa: E731
    action = iter(rng.permutation(2 * 96 * 96)[:40].tolist())  # unique: they identify transitions in a batch

    def step(rewards, ready, durations, terminated=False, truncated=False):
        infos = {a: {"ready": a == ready, "duration": durations.get(a, 0)} for a in AGENTS}
        out.extend(stitcher.step({a: rewards.get(a, 0.0) for a in AGENTS}, dict.fromkeys(AGENTS, terminated),
                                 dict.fromkeys(AGENTS, truncated), infos, state))  # fmt: skip

    for agent in AGENTS:
        stitcher.opened(agent, state(agent), next(action))
    step({"rescue_1": 1.0}, "rescue_1", {"rescue_1": 47})
    stitcher.opened("rescue_1", state("rescue_1"), next(action))
    step({"rescue_0": -0.25, "rescue_2": 1.0}, "rescue_0", {"rescue_0": 95})
    stitcher.opened("rescue_0", state("rescue_0"), next(action))
    step({"rescue_2": 0.5}, "rescue_2", {"rescue_2": 130})
    stitcher.opened("rescue_2", state("rescue_2"), next(action))
    step({"rescue_0": 1.0, "rescue_1": -1.0}, None, {"rescue_0": 12, "rescue_1": 60, "rescue_2": 31},
         terminated=end == "terminated", truncated=end == "truncated")  # fmt: skip
    return out


def _transitions(bootstrap_truncation: bool) -> list[MacroTransition]:
    rng = np.random.default_rng(7)
    stitcher = MacroTransitionStitcher(bootstrap_truncation)
    transitions = _episode(stitcher, rng, "terminated")
    stitcher.reset()
    return transitions + _episode(stitcher, rng, "truncated")


def _hand_targets(learner: TypeLearner, batch, by_action: dict[int, MacroTransition], discount: str) -> torch.Tensor:
    """r + gamma^k (1 - terminal) Q_target(s', argmax_a Q_online(s', a)), from the transitions themselves."""
    online = copy.deepcopy(learner.q_network).train()  # the argmax pass runs in train mode, as the paper's code
    target = copy.deepcopy(learner.q_network).eval()  # the target normalises with its running statistics
    with torch.no_grad():
        s2 = batch["next", "observation"]
        a_star = online(s2).argmax(1)
        q_next = target(s2).gather(1, a_star[:, None])[:, 0]
    rows = [by_action[int(a)] for a in batch["action"]]
    reward = torch.tensor([t.reward for t in rows])
    exponent = torch.tensor([t.duration / learner.config.smdp_ticks_per_step if discount == "smdp" else 1.0
                             for t in rows])  # fmt: skip
    alive = torch.tensor([0.0 if t.terminated else 1.0 for t in rows])
    return reward + GAMMA**exponent * alive * q_next


def _q_taken(learner: TypeLearner, batch) -> torch.Tensor:
    online = copy.deepcopy(learner.q_network).train()
    with torch.no_grad():
        return online(batch["observation"]).gather(1, batch["action"][:, None])[:, 0]


@pytest.mark.parametrize("discount", ["constant", "smdp"])
@pytest.mark.parametrize("bootstrap_truncation", [False, True])
def test_td_targets_through_the_training_path_match_a_hand_computation(discount, bootstrap_truncation):
    learner = _learner(discount=discount, bootstrap_truncation=bootstrap_truncation)
    transitions = _transitions(bootstrap_truncation)
    assert {t.terminated for t in transitions} == {True, False}
    assert all(t.terminated == (not bootstrap_truncation) for t in transitions if t.truncated)
    learner.store(transitions)
    by_action = {t.action: t for t in transitions}
    batch = learner.sample()
    assert (DISCOUNT_EXPONENT_KEY in batch.keys()) == (discount == "smdp")  # noqa: SIM118
    expected = _hand_targets(learner, batch, by_action, discount)
    q_sa = _q_taken(learner, batch)
    learner.q_network.train()
    loss = learner.loss(batch)["loss"]
    # TorchRL writes the squared TD error of the target it used; the loss is the mean smooth L1 of the same.
    torch.testing.assert_close(batch["td_error"][:, 0], (q_sa - expected) ** 2, rtol=1e-4, atol=1e-6)
    torch.testing.assert_close(loss, torch.nn.functional.smooth_l1_loss(q_sa, expected), rtol=1e-5, atol=1e-6)


def test_the_constant_discount_is_gamma_per_macro_transition_whatever_its_duration():
    """The defect this guards against: a batch key that made the target r + gamma**ticks * Q' (about 1e-22)."""
    learner = _learner()
    transitions = _transitions(False)
    learner.store(transitions)
    batch = learner.sample()
    assert (batch[DURATION_KEY] > 1).all()  # real durations in ticks are stored...
    by_action = {t.action: t for t in transitions}
    paper = _hand_targets(learner, batch, by_action, "constant")  # before the loss moves the running statistics
    q_sa = _q_taken(learner, batch)
    learner.q_network.train()
    learner.loss(batch)
    rows = [by_action[int(a)] for a in batch["action"]]
    reward = torch.tensor([t.reward for t in rows])
    ticks = torch.tensor([float(t.duration) for t in rows])
    defective = reward + (paper - reward) * GAMMA ** (ticks - 1)  # r + gamma**ticks * Q'
    alive = torch.tensor([not t.terminated for t in rows])
    torch.testing.assert_close(batch["td_error"][:, 0], (q_sa - paper) ** 2, rtol=1e-4, atol=1e-6)
    # ...and they do not enter the target: on every bootstrapped row the defective target is far off.
    off = ((q_sa - defective) ** 2 - batch["td_error"][:, 0]).abs()
    assert alive.any() and (off[alive] > 1e-4).all()


def test_mixed_precision_targets_stay_close_to_float32():
    learner = _learner(amp=True)
    if learner.precision.dtype is None:
        pytest.skip("this CPU has no native bfloat16: updates run in float32")
    transitions = _transitions(True)
    learner.store(transitions)
    batch = learner.sample()
    expected = _hand_targets(learner, batch, {t.action: t for t in transitions}, "constant")
    q_sa = _q_taken(learner, batch)
    learner.q_network.train()
    with learner.precision.autocast():
        learner.loss(batch)
    # bfloat16 keeps 8 bits of mantissa: TD errors of Q-values of order 1 agree to a few hundredths.
    torch.testing.assert_close(batch["td_error"][:, 0].sqrt(), (q_sa - expected).abs(), rtol=0.05, atol=0.05)


# -- the keys TorchRL reads ------------------------------------------------------------------------------------------

# Every key the DQN loss and its TD(0) estimator know, and what this learner does with each. A TorchRL release that
# adds a key fails test_every_key_torchrl_reads_is_accounted_for until someone decides which group it belongs to.
READ_FROM_THE_BATCH = {"action", "reward", "done", "terminated"}  # stored by the learner, read as TorchRL documents
WRITTEN_BY_TORCHRL = {"action_value", "value", "priority", "advantage", "value_target"}  # outputs, never stored
ABSENT_BY_DESIGN = {
    "steps_to_next_obs",  # gamma ** this: only the SMDP exponent, under DISCOUNT_EXPONENT_KEY
    "priority_weight",  # would weight the loss (prioritized replay); the sampler is uniform
    "sample_log_prob",  # policy-gradient estimators only
}
OPTIONAL_KEYS_THAT_CHANGE_THE_MATH = ("steps_to_next_obs", "priority_weight", "action_mask", "shifted_valid",
                                      ("collector", "mask"), "truncated_mask")  # fmt: skip


def test_every_key_torchrl_reads_is_accounted_for():
    learner = _learner()
    known = READ_FROM_THE_BATCH | WRITTEN_BY_TORCHRL | ABSENT_BY_DESIGN
    loss_keys = {f.name for f in dataclasses.fields(learner.loss.tensor_keys)}
    estimator_keys = {f.name for f in dataclasses.fields(learner.loss.value_estimator.tensor_keys)}
    assert loss_keys | estimator_keys <= known, f"unaudited TorchRL keys: {(loss_keys | estimator_keys) - known}"
    # The estimator's gamma exponent points at the learner's own key, not at the default name.
    assert learner.loss.value_estimator.tensor_keys.steps_to_next_obs == DISCOUNT_EXPONENT_KEY
    # No action mask: every pixel of the action map is a valid action.
    assert learner.actor.module[1].action_mask_key is None
    # Priorities are written but never used: uniform sampling.
    assert type(learner.buffer.sampler).__name__ == "RandomSampler"


@pytest.mark.parametrize("discount", ["constant", "smdp"])
def test_sampled_batches_hold_only_the_keys_the_learner_defines(discount):
    learner = _learner(discount=discount)
    learner.store(_transitions(False))
    batch = learner.sample()
    keys = {".".join(k) if isinstance(k, tuple) else k for k in batch.keys(True, True)}
    expected = TRANSITION_KEYS | {"index"} | ({DISCOUNT_EXPONENT_KEY} if discount == "smdp" else set())
    assert keys == expected
    for key in OPTIONAL_KEYS_THAT_CHANGE_THE_MATH:
        assert key not in batch.keys(True)
    # done and terminated differ exactly on bootstrapped truncations; TorchRL masks the bootstrap by terminated.
    assert batch["next", "done"].dtype == batch["next", "terminated"].dtype == torch.bool


def test_a_stray_key_in_the_buffer_is_refused():
    learner = _learner()
    stored = transitions_to_tensordict(_transitions(False))
    stored["steps_to_next_obs"] = stored[DURATION_KEY]  # what the defective learner stored
    learner.buffer.extend(stored.flatten_keys("."))
    with pytest.raises(KeyError, match="steps_to_next_obs"):
        learner.sample()
