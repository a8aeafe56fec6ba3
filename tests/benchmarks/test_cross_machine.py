"""benchmarks.cross_machine: a record made here, checked as if from another platform, resumes bit for bit."""

from __future__ import annotations

import json

import pytest

from benchmarks import cross_machine as cm
from marl_agents import provenance

TINY = dict(network="fast", total_decisions=40, warmup_decisions=6, batch_size=4, buffer_size=16,
            checkpoint_every=10, target_update_every=7, torch_threads=1, env={"max_cycles": 9})  # fmt: skip


def test_a_record_checked_on_the_platform_that_wrote_it_is_identical(tmp_path, monkeypatch):
    folder = cm.record(tmp_path, "rescue_1-small_empty-base", TINY, midpoint=20, episodes=2)
    info = json.loads((folder / "record.json").read_text())
    assert sorted(p.name for p in (folder / "kept").iterdir()) == ["kept_state.pt"]  # no claim: anyone may resume
    with pytest.raises(SystemExit, match="exists"):
        cm.record(tmp_path, "rescue_1-small_empty-base", TINY, midpoint=20, episodes=2)
    assert cm.check(tmp_path) == []  # this platform's own record is not checked against itself
    # Pretend the record came from another platform: on the same one, the resumed run must equal the reference.
    info["platform"] = "x86_64-elsewhere"
    (folder / "record.json").write_text(json.dumps(info))
    [written] = cm.check(tmp_path)
    result = json.loads(written.read_text())
    assert result["rebuild"]["differing"] == {"rescue": 0}
    assert result["final_policy"] == {"identical": True, "max_abs_difference": 0.0}
    assert result["evaluation_here"] == result["evaluation_recorded"] == result["evaluation_recorded_policy_here"]
    assert result["rebuild"]["realigned_episodes"] == 0 and result["record_code"] == info["code"]
    assert written.name == f"check_{provenance.numerics_platform()}.json"


def test_policies_that_differ_are_told_apart():
    import torch

    a = {"rescue": {"q_network": {"w": torch.zeros(3)}}}
    b = {"rescue": {"q_network": {"w": torch.tensor([0.0, 0.5, 0.0])}}}
    assert cm.compare_policies(a, a) == {"identical": True, "max_abs_difference": 0.0}
    assert cm.compare_policies(a, b) == {"identical": False, "max_abs_difference": 0.5}
