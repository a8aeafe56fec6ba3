"""benchmarks.qmap_probe: its measures on Q-maps whose answers are known, and the command on a committed kept state."""

from __future__ import annotations

import json

import numpy as np
import pytest

from benchmarks import qmap_probe as qp

NAMES = ("overhead", "agents", "receptacle_distance", "agent_distance", "intention")
TRUNK24 = "benchmarks/runs/probes/trunk24/lifting_4-small_empty-ours/trunk24/seed_0"


def _state() -> np.ndarray:
    state = np.zeros((5, 96, 96), np.float32)
    state[0] = qp.FLOOR
    state[0, 20:24, 60:64] = qp.OBJECT  # one object
    rows, cols = np.mgrid[:96, :96]
    state[2] = 0.25 * np.hypot(rows - 5, cols - 5) / 96  # the receptacle near the top-left corner
    return state


def test_a_q_map_that_follows_the_reward_scores_high_and_noise_scores_about_zero():
    state = _state()
    rng = np.random.default_rng(0)
    learnt = np.stack([-state[2], rng.normal(0, 0.1, (96, 96))])
    learnt[1, 18:24, 58:64] += 3.0  # the lift channel peaks at the object's near side
    answers = qp.state_answers(learnt, state, NAMES)
    assert answers["rank_correlation"] == pytest.approx(1.0)
    assert answers["lift_contrast"] > 10
    noise = rng.normal(0, 1, (2, 96, 96))
    answers = qp.state_answers(noise, state, NAMES)
    assert abs(answers["rank_correlation"]) < 0.05 and answers["lift_contrast"] < 4
    # the greedy action: channel 1 at the peak, 32 pixels right and 28 up of the robot at the centre
    assert qp.state_answers(learnt, state, NAMES)["greedy_lift"] == 1.0


def test_the_command_probes_a_kept_state_beside_an_untrained_network(tmp_path, capsys):
    out = tmp_path / "probe.json"
    assert qp.main([TRUNK24, "--untrained", "smooth", "--decisions", "12", "--json", str(out)]) == 0
    summary = json.loads(out.read_text())
    assert [s["step"] for s in summary["sources"]] == [21868, 0]
    assert summary["sources"][0]["carrying_states"] + summary["sources"][0]["empty_states"] == 12
    assert "| untrained smooth | 0 |" in capsys.readouterr().out


def test_bad_sources_are_refused_in_one_line(tmp_path, capsys):
    assert qp.main([str(tmp_path / "nothing")]) == 2
    assert qp.main([TRUNK24, "--untrained", "smoth"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and "neither a kept-state folder" in err[0] and "unknown network 'smoth'" in err[1]


def test_a_pushers_single_move_channel_is_asked_the_object_question():
    state = _state()
    rng = np.random.default_rng(0)
    learnt = rng.normal(0, 0.1, (1, 96, 96))
    learnt[0, 18:24, 58:64] += 3.0  # a pusher values driving into the object
    answers = qp.state_answers(learnt, state, NAMES)
    assert "lift_contrast" not in answers and answers["push_contrast"] > 10
    assert qp.state_answers(rng.normal(0, 1, (1, 96, 96)), state, NAMES)["push_contrast"] < 4
    assert answers["greedy_lift"] == 0.0


def test_a_pushing_teams_states_are_collected_without_lifts_and_never_carrying():
    from marl_agents.config import train_config

    states = qp.collect_states(train_config("pushing_4-small_empty-ours"), decisions=8, seed=3)
    assert len(states) == 8 and not any(s.carrying for s in states)
    # the collecting policy drives at a visible object (channel 0: a pusher has no other) half the time
    rng = np.random.default_rng(0)
    actions = [qp._collecting_action(_state(), 0, False, 96 * 96, rng) for _ in range(200)]
    assert max(actions) < 96 * 96
    at_object = sum(_state()[0].flat[a] == qp.OBJECT for a in actions)
    assert 70 < at_object < 130
