"""benchmarks.reward_fit: the supervised probe's mechanics on a synthetic buffer, and its refusals."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from benchmarks import reward_fit as rf

NAMES = ["overhead", "agents", "receptacle_distance", "agent_distance", "intention"]


def _buffer(n=40, carrying=20):
    g = torch.Generator().manual_seed(0)
    states = torch.rand(n, 5, 96, 96, generator=g)
    states[:, 0] = rf.FLOOR
    states[:, 1, 48, 48] = 0.5
    states[:carrying, 1, 48, 48] = 1.0
    actions = torch.randint(0, 96 * 96, (n,), generator=g)  # all on the move channel
    rewards = -2 * states[torch.arange(n), 2].flatten(1).gather(1, actions[:, None]).squeeze(1)
    return states, actions, rewards, NAMES, "lifting"


def test_fit_scores_the_held_out_carrying_moves_on_schedule():
    scores = rf.fit(*_buffer(), "fast", steps=3, every=2)
    assert [s["step"] for s in scores] == [2, 3]
    assert all(s["held_out"] == 4 for s in scores)  # a fifth of the 20 carrying moves
    assert all(-1 <= s["reward_correlation"] <= 1 and -1 <= s["carry_rank_correlation"] <= 1 for s in scores)


def test_too_few_carrying_moves_and_unknown_networks_are_refused(tmp_path, capsys):
    with pytest.raises(ValueError, match="holds 2 carrying moves"):
        rf.fit(*_buffer(carrying=2), "fast", steps=1, every=1)
    assert rf.main([str(tmp_path), "--networks", "smoth"]) == 2
    assert rf.main([str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "unknown network 'smoth'" in err and "no checkpoint at" in err


def test_a_pushers_buffer_holds_out_its_pushes_and_fits_one_channel():
    states, actions, rewards, names, _ = _buffer(n=40, carrying=0)
    states[:, 1, 48, 48] = 1.0  # a pusher's own pixel, which is not a carried object
    rewards[:] = torch.tensor([0.0, -0.25, -1.0, -1.25] * 10)  # penalties alone: nothing moved
    rewards[::2] = torch.linspace(-0.9, 1.0, 20)  # -0.9, -0.8, ..., 1.0: nineteen pushes, and a 0 (index 18)
    pool, what = rf.held_out_pool(states, actions, rewards, names, "pushing")
    assert what == "pushes" and list(pool) == [i for i in range(0, 40, 2) if i != 18]
    scores = rf.fit(states, actions, rewards, names, "pushing", "fast", steps=2, every=2)
    assert scores[0]["held_out"] == 3 and scores[0]["held_out_kind"] == "pushes"
    assert -1 <= scores[0]["reward_correlation"] <= 1
    assert scores[0]["carry_rank_correlation"] != scores[0]["carry_rank_correlation"]  # nan: no carry to score


def test_a_rescuers_buffer_without_a_receptacle_holds_out_its_rescues():
    states, actions, rewards, _, _ = _buffer(n=40, carrying=0)
    names = ["overhead", "agents", "agent_distance", "intention", "people"]  # no receptacle_distance
    states[:, 1, 48, 48] = 1.0
    rewards[:] = torch.tensor([0.0, -0.25, -1.0, -1.25] * 10)
    rewards[::4] = torch.tensor([1.0, 0.75, 0.0, 1.0, 2.0, 1.0, 1.0, 0.0, 1.0, 1.0])  # 8 rescues (and two 0s)
    pool, what = rf.held_out_pool(states, actions, rewards, names, "rescue")
    assert what == "rescues" and list(pool) == [0, 4, 12, 16, 20, 24, 32, 36]
    scores = rf.fit(states, actions, rewards, names, "rescue", "fast", steps=2, every=2)
    assert scores[0]["held_out"] == 1 and scores[0]["held_out_kind"] == "rescues"
    assert scores[0]["reward_correlation"] != scores[0]["reward_correlation"]  # nan: one rescue, no spread
    assert 0 <= scores[0]["action_percentile"] <= 1
    assert scores[0]["carry_rank_correlation"] != scores[0]["carry_rank_correlation"]  # nan: nothing carried


def test_the_action_percentile_is_the_share_of_the_states_q_values_below_the_taken_actions():
    q = torch.arange(2 * 2 * 4 * 4, dtype=torch.float32).reshape(2, 2, 4, 4)  # 32 Q-values a state, all distinct
    q[1] = q[1].flip(0)  # the second state's channels swapped: its highest values are on channel 0
    # state 0 took its 9th smallest (8 below), state 1 its highest (channel 0's last pixel: 31 below)
    assert rf.action_percentile(q, torch.tensor([8, 15])) == pytest.approx((8 / 32 + 31 / 32) / 2)
    assert rf.action_percentile(q[:1], torch.tensor([31])) == pytest.approx(31 / 32)
    # within its own channel: state 0's 9th value is its channel 0's (16 values) 9th, state 1's channel-0 top
    assert rf.channel_percentile(q, torch.tensor([8, 15])) == pytest.approx((8 / 16 + 15 / 16) / 2)
    assert rf.channel_percentile(q[:1], torch.tensor([16])) == 0.0  # channel 1's lowest, above all of channel 0


def test_the_correlation_is_nan_where_a_side_is_constant():
    assert rf.correlation(np.array([1.0, 2.0, 3.0]), np.array([2.0, 4.0, 7.0])) == pytest.approx(0.9934, abs=1e-4)
    assert np.isnan(rf.correlation(np.array([1.0, 2.0]), np.array([1.0, 1.0])))


def test_a_trained_policy_is_scored_on_the_fits_held_out_fifth_without_fitting(monkeypatch, capsys):
    from types import SimpleNamespace

    from benchmarks import qmap_probe

    states, actions, rewards, names, kind = _buffer()
    test, _, what = rf.split(states, actions, rewards, names, kind, np.random.default_rng(0))
    seen = []

    def q_values(batch):  # a map that peaks at each held-out state's taken target
        seen.append(len(batch))
        q = torch.zeros(len(batch), 2, 96, 96)
        for i, j in enumerate(test[sum(seen) - len(batch) : sum(seen)]):
            q.view(len(batch), -1)[i, actions[j]] = 1.0
        return q

    policy = SimpleNamespace(learners={"lifting": SimpleNamespace(q_values=q_values)})
    monkeypatch.setattr(qmap_probe, "load_source", lambda path: (SimpleNamespace(network="smooth_ego"), policy, 7))
    score = rf.score_policy(states, actions, rewards, names, kind, "run/policy.pt")
    assert score["held_out"] == len(test) == 4 and score["held_out_kind"] == what == "carrying moves"
    assert score["network"] == "smooth_ego" and score["step"] == 7 and score["policy"] == "run/policy.pt"
    assert score["action_percentile"] == pytest.approx(1 - 1 / (2 * 96 * 96))  # every other value is below
    assert score["channel_percentile"] == pytest.approx(1 - 1 / (96 * 96))
    assert "smooth_ego step 7: held-out 4 carrying moves" in capsys.readouterr().out
    monkeypatch.setattr(qmap_probe, "load_source", lambda path: (None, SimpleNamespace(learners={"pushing": 0}), 0))
    with pytest.raises(ValueError, match="has no lifting robots .it has pushing."):
        rf.score_policy(states, actions, rewards, names, kind, "run/policy.pt")
