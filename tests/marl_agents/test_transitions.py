"""The macro-transition stitcher, the exploration schedule and the training config."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from marl_agents.config import ConfigError, parse_overrides, schedule, train_config
from marl_agents.exploration import acts_on_ground_truth_intention, epsilon, in_warmup
from marl_agents.transitions import MacroTransitionStitcher

AGENTS = ("lifting_0", "lifting_1")


def _infos(ready: str | None, durations: dict[str, int] | None = None) -> dict:
    durations = durations or {}
    return {a: {"ready": a == ready, "duration": durations.get(a, 0)} for a in AGENTS}


def _step(stitcher, rewards=None, ready=None, durations=None, terminated=False, truncated=False):
    rewards = {a: 0.0 for a in AGENTS} | (rewards or {})
    states = {a: np.full((1, 2, 2), i + 10.0) for i, a in enumerate(AGENTS)}
    return stitcher.step(rewards, dict.fromkeys(AGENTS, terminated), dict.fromkeys(AGENTS, truncated),
                         _infos(ready, durations), states.__getitem__)  # fmt: skip


def _state(v: float) -> np.ndarray:
    return np.full((1, 2, 2), v)


def test_first_decisions_open_transitions_without_emitting():
    st = MacroTransitionStitcher()
    assert _step(st, ready="lifting_0") == []  # the reset result: nothing is open yet
    st.opened("lifting_0", _state(0), 5)
    assert _step(st, ready="lifting_1") == []  # lifting_1's first decision, zero ticks later
    st.opened("lifting_1", _state(1), 6)
    with pytest.raises(RuntimeError, match="already has an open transition"):
        st.opened("lifting_1", _state(1), 6)


def test_rewards_during_other_agents_turns_land_in_the_right_transition():
    st = MacroTransitionStitcher()
    st.opened("lifting_0", _state(0), 5)
    st.opened("lifting_1", _state(1), 6)
    # lifting_1 becomes ready: it gets its own delivered reward; lifting_0's reward keeps accumulating.
    out = _step(st, rewards={"lifting_0": 0.5, "lifting_1": 2.0}, ready="lifting_1", durations={"lifting_1": 120})
    assert [(t.agent, t.action, t.reward, t.duration) for t in out] == [("lifting_1", 6, 2.0, 120)]
    assert out[0].state[0, 0, 0] == 1 and out[0].next_state[0, 0, 0] == 11
    assert not out[0].terminated and not out[0].truncated
    st.opened("lifting_1", _state(11), 7)
    out = _step(st, rewards={"lifting_0": 1.0}, ready="lifting_0", durations={"lifting_0": 300})
    assert [(t.agent, t.action, t.reward, t.duration) for t in out] == [("lifting_0", 5, 1.5, 300)]


def test_termination_closes_every_open_transition_as_terminal():
    st = MacroTransitionStitcher()
    st.opened("lifting_0", _state(0), 1)
    st.opened("lifting_1", _state(1), 2)
    out = _step(st, rewards={"lifting_0": 1.0, "lifting_1": -0.25}, terminated=True, durations={"lifting_0": 40})
    assert sorted((t.agent, t.reward, t.terminated, t.truncated) for t in out) == [
        ("lifting_0", 1.0, True, False),
        ("lifting_1", -0.25, True, False),
    ]
    assert _step(st, ready="lifting_0") == []


@pytest.mark.parametrize("bootstrap", [False, True])
def test_truncation_is_terminal_by_default_and_bootstraps_as_an_option(bootstrap):
    st = MacroTransitionStitcher(bootstrap_truncation=bootstrap)
    st.opened("lifting_0", _state(0), 1)
    (t,) = _step(st, truncated=True)
    assert t.truncated and t.terminated == (not bootstrap)


def test_epsilon_schedule_warms_up_then_decays_linearly():
    cfg = train_config("lifting_4-small_empty-ours")  # T = 160k, warm-up 4000, decay over 16k
    assert epsilon(0, cfg) == 1.0 and epsilon(3999, cfg) == 1.0 and in_warmup(3999, cfg) and not in_warmup(4000, cfg)
    assert epsilon(4000 + 8000, cfg) == pytest.approx(1 - 0.99 * 0.5)
    assert epsilon(4000 + 16000, cfg) == pytest.approx(0.01)
    assert epsilon(150_000, cfg) == pytest.approx(0.01)
    values = [epsilon(t, cfg) for t in range(0, 30_000, 500)]
    assert all(a >= b for a, b in itertools.pairwise(values))
    assert acts_on_ground_truth_intention(4000 + 144_000, cfg)
    assert not acts_on_ground_truth_intention(4000 + 144_001, cfg)


@pytest.mark.parametrize(
    ("experiment", "total", "warmup", "every", "gamma"),
    [
        ("lifting_1-small_empty-base", 40_000, 1000, 1, 0.75),
        ("pushing_1-small_empty-base", 60_000, 1500, 1, 0.75),
        ("rescue_1-small_empty-base", 3_750, 94, 1, 0.2),
        ("lifting_4-small_divider-ours", 160_000, 4000, 4, 0.85),
        ("pushing_4-small_divider-ours", 240_000, 6000, 4, 0.85),
        ("rescue_4-small_empty-ours", 15_000, 375, 4, 0.35),
        ("lifting_2_pushing_2-large_empty-ours", 240_000, 6000, 4, 0.85),
        ("lifting_2_throwing_2-large_empty-ours", 160_000, 4000, 4, 0.85),
    ],
)
def test_schedule_matches_the_paper(experiment, total, warmup, every, gamma):
    s = schedule(experiment)
    assert (s["total_decisions"], s["warmup_decisions"], s["train_every"], s["gamma"]) == (total, warmup, every, gamma)
    cfg = train_config(experiment)
    assert (cfg.batch_size, cfg.buffer_size, cfg.lr, cfg.momentum, cfg.weight_decay, cfg.grad_clip) == (
        32, 10_000, 0.01, 0.9, 1e-4, 100.0)  # fmt: skip
    assert (cfg.target_update_every, cfg.exploration_fraction, cfg.final_epsilon) == (1000, 0.1, 0.01)


def test_overrides_parse_and_bad_keys_or_values_are_refused():
    assert parse_overrides(["network=fast", "gamma=0.5", "env.max_cycles=20", "bootstrap_truncation=true"]) == {
        "network": "fast", "gamma": 0.5, "env": {"max_cycles": 20}, "bootstrap_truncation": True}  # fmt: skip
    with pytest.raises(ConfigError, match="unknown config key 'learning_rate'"):
        parse_overrides(["learning_rate=0.1"])
    with pytest.raises(ConfigError, match="key=value"):
        parse_overrides(["network"])
    with pytest.raises(ConfigError, match="unknown network 'huge'; valid: paper, fast"):
        train_config("rescue_1-small_empty-base", network="huge")
    with pytest.raises(ConfigError, match="batch_size must be an integer"):
        train_config("rescue_1-small_empty-base", batch_size=3.5)
    with pytest.raises(ConfigError, match=r"gamma must lie in \[0, 1\]"):
        train_config("rescue_1-small_empty-base", gamma=1.5)
    with pytest.raises(ConfigError, match="unknown config key"):
        train_config("rescue_1-small_empty-base", gama=0.5)
    with pytest.raises(ValueError, match="unknown experiment"):
        train_config("lifting_9-small_empty-ours")
    cfg = train_config("rescue_1-small_empty-base", env={"max_cycles": 5})
    with pytest.raises(TypeError):
        cfg.env["max_cycles"] = 6  # frozen, env included


@pytest.mark.parametrize("value", [".nan", ".inf", "-.inf"])  # YAML's spellings, as on the command line
@pytest.mark.parametrize("key", ["lr", "grad_clip", "momentum", "smdp_ticks_per_step"])
def test_numbers_must_be_finite(key, value):
    with pytest.raises(ConfigError, match=f"{key} must be a finite number"):
        train_config("rescue_1-small_empty-base", **parse_overrides([f"{key}={value}"]))


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"lr": "0.1"}, "lr must be a number, got '0.1'"),
        ({"batch_size": 3.0}, "batch_size must be an integer, got 3.0"),
        ({"amp": "yes"}, "amp must be true or false"),
        ({"env": [1]}, "env must be a mapping"),
        ({"experiment": 3}, "experiment must be a paper experiment name"),
        ({"momentum": -0.1}, "momentum must be >= 0"),
        ({"weight_decay": -1e-4}, "weight_decay must be >= 0"),
        ({"seed": 2**32}, "seed must be an integer in 0..4294967295"),
        ({"env": {"bogus": 1}}, r"env override \(env.bogus=1\): unknown keyword argument 'bogus'"),
    ],
)
def test_a_config_built_directly_is_checked_as_a_parsed_one(overrides, message):
    from marl_agents.config import TrainConfig

    with pytest.raises(ConfigError, match=message):
        TrainConfig(**{"experiment": "rescue_1-small_empty-base", **overrides})


def test_the_warm_up_follows_an_overridden_budget():
    assert train_config("lifting_4-small_empty-ours", total_decisions=2000).warmup_decisions == 50  # 1/40
    assert train_config("rescue_1-small_empty-base", total_decisions=900).warmup_decisions == 22
    assert train_config("lifting_4-small_empty-ours", total_decisions=2000, warmup_decisions=7).warmup_decisions == 7
    assert train_config("lifting_4-small_empty-ours").warmup_decisions == 4000


@pytest.mark.parametrize(
    ("overrides", "cores", "threads"),
    [
        ({}, 2, 2),  # one env in the learner's process, sequential: every core for the update
        ({"overlap_updates": True}, 2, 1),  # an env worker process and the acting thread take one core each...
        ({"overlap_updates": True}, 16, 14),
        ({"num_workers": 4}, 16, 12),  # ...and every env worker process one
        ({"num_workers": 4}, 2, 1),  # never fewer than one
        ({"torch_threads": 3}, 2, 3),  # asked for: as asked
    ],
)
def test_learner_threads_leave_a_core_to_each_env_worker_and_the_acting_thread(overrides, cores, threads):
    from marl_agents.trainer import learner_threads

    assert learner_threads(train_config("lifting_4-small_empty-ours", **overrides), cores=cores) == threads
