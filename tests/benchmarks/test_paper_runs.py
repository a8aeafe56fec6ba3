"""The paper suite's command line, and what a result records of where it ran: the CPU and its updates' precision."""

from __future__ import annotations

import torch

from benchmarks import paper_runs
from marl_agents.learner import Precision


def test_device_names_the_cpu_threads_and_update_precision(monkeypatch):
    monkeypatch.setattr(paper_runs, "cpu_model", lambda: "x86_64 Some CPU")
    monkeypatch.setattr(Precision, "for_device", classmethod(lambda cls, device, amp: cls("cpu", torch.bfloat16)))
    assert paper_runs.device_description("cpu") == (
        f"cpu: x86_64 Some CPU, {torch.get_num_threads()} torch threads, bfloat16 autocast updates"
    )
    monkeypatch.setattr(Precision, "for_device", classmethod(lambda cls, device, amp: cls("cpu", None)))
    assert paper_runs.device_description("cpu").endswith("torch threads, float32 updates")


def test_amp_off_means_float32_updates_whatever_the_cpu():
    assert paper_runs.device_description("cpu", amp=False).endswith("float32 updates")


def test_cpu_model_is_never_empty():
    assert paper_runs.cpu_model().strip()


def test_overrides_after_the_experiment_names_are_read_as_overrides(tmp_path, capsys):
    # --experiments takes one or more names; "key=value" after them is an override (no name holds "="), so the
    # config is checked, and refused, before any run.
    from benchmarks import paper

    runs = tmp_path / "runs"
    code = paper.main(["--experiments", "rescue_1-small_empty-base", "network=nonsense", "--runs-root", str(runs),
                       "--results", str(tmp_path / "results")])  # fmt: skip
    err = capsys.readouterr().err
    assert code != 0 and "unknown experiment" not in err
    assert "network" in err and "nonsense" in err and not runs.exists()
