"""benchmarks.gpu_probe, tried on the CPU: it trains for its minutes, keeps the episode log, and sets the CPU run's
windows over the same decisions beside it."""

from __future__ import annotations

import json

import pytest
import torch

from benchmarks import gpu_probe


def test_the_probe_trains_for_its_minutes_and_compares_over_the_same_decisions(tmp_path):
    cpu_run = tmp_path / "cpu_run"
    cpu_run.mkdir()
    (cpu_run / "episodes.csv").write_text("step,decisions,objects,robot_collisions\n"
                                          "5,5,1,2\n900000,400,10,3\n")  # fmt: skip
    out = tmp_path / "out"
    argv = ["--device", "cpu", "--network", "fast", "--rate-networks", "fast", "--updates", "1", "--minutes", "0.05",
            "--workers", "1", "--window", "1000", "--compare", str(cpu_run), "--output", str(out)]  # fmt: skip
    assert gpu_probe.main(argv) == 0
    result = json.loads((out / "gpu_probe.json").read_text())
    assert result["device"]["device"] == "cpu" and result["updates_per_s"]["fast"] > 0
    training = result["training"]
    assert 5 < training["decisions"] < 900000 and training["decisions_per_s"] > 0
    assert training["seconds"] == pytest.approx(3.0, abs=60)  # stopped by its minutes, not by the budget
    assert training["config"]["network"] == "fast" and (out / "run" / "config.yaml").is_file()
    # Only the CPU run's episodes within the decisions the probe reached are compared.
    (window,) = result["compare"][str(cpu_run)]
    assert (window["start"], window["objects"]) == (0, 1)


def test_without_cuda_the_probe_says_so(monkeypatch, capsys):
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    assert gpu_probe.main(["--minutes", "1"]) == 2
    assert "no CUDA device here" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        gpu_probe.main(["--device", "cpu", "--network", "nope"])
    assert "unknown network(s) nope" in capsys.readouterr().err
