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


def test_a_result_or_run_of_another_method_is_refused_not_reported_as_done(tmp_path, capsys):
    # An override that changes the method (here a radio that drops half the messages) on a folder that holds the
    # perfect-channel run: neither the finished result nor the run folder may stand in for it.
    from benchmarks import paper

    results, runs = tmp_path / "results", tmp_path / "runs"
    args = ["--experiments", "rescue_1-small_empty-base", "--episodes", "1", "--runs-root", str(runs),
            "--results", str(results), "network=fast", "total_decisions=4", "warmup_decisions=2", "batch_size=2",
            "buffer_size=8", "env.max_cycles=5"]  # fmt: skip
    assert paper.main(args) == 0
    capsys.readouterr()
    assert paper.main([*args, "torch_threads=1"]) == 0  # how it executes is not the method: done
    assert "[done]" in capsys.readouterr().out
    assert paper.main([*args, "env.communication={drop: 0.5}"]) == 2
    err = capsys.readouterr().err
    assert "seed_0.json is a result of another method, which differs in env" in err and "'drop': 0.5" in err
    result = results / "rescue_1-small_empty-base" / "fast" / "seed_0.json"
    result.unlink()  # the run folder is still there, finished
    run = runs / "rescue_1-small_empty-base" / "fast" / "seed_0"
    before = sorted(p.relative_to(run) for p in run.rglob("*"))
    assert paper.main([*args, "batch_size=4"]) == 2
    err = capsys.readouterr().err
    assert "holds a run of another config, which differs in batch_size (2 there, 4 asked)" in err
    assert sorted(p.relative_to(run) for p in run.rglob("*")) == before and not result.exists()
    assert paper.main(args) == 0  # its own config: skipped in the folder, evaluated again
    assert result.is_file()
    result.write_text('{"experiment": "rescue_1-small_empty-base"')  # cut short (a disk filled up, say)
    capsys.readouterr()
    assert paper.main(args) == 2
    assert "records a config this code cannot read" in capsys.readouterr().err


def test_runs_on_a_cpu_without_a_named_network_train_the_suites_cpu_network():
    from benchmarks.paper import CPU_NETWORK, suite_overrides
    from marl_agents.networks import NETWORKS

    assert CPU_NETWORK in NETWORKS
    assert suite_overrides({}, cuda=False)[0] == {"network": CPU_NETWORK}
    assert CPU_NETWORK in suite_overrides({}, cuda=False)[1]
    assert suite_overrides({"device": "cpu"}, cuda=True)[0] == {"device": "cpu", "network": CPU_NETWORK}
    for overrides, cuda in (({}, True), ({"network": "paper"}, False), ({"network": "fast", "device": "cpu"}, True),
                            ({"device": "cuda"}, False)):  # fmt: skip
        assert suite_overrides(overrides, cuda) == (overrides, None)  # a GPU's runs, or a network named
    # on a Ray cluster the workers decide where "auto" trains: only device=cpu picks the CPU network
    assert suite_overrides({}, cuda=False, backend="ray") == ({}, None)
    assert suite_overrides({"device": "cpu"}, cuda=False, backend="ray")[0]["network"] == CPU_NETWORK


def test_the_suite_trains_its_cpu_network_when_none_is_named(tmp_path, capsys, monkeypatch):
    from benchmarks import paper

    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    results = tmp_path / "results"
    assert paper.main(["--experiments", "rescue_1-small_empty-base", "--episodes", "1", "--runs-root",
                       str(tmp_path / "runs"), "--results", str(results), "total_decisions=4", "warmup_decisions=2",
                       "batch_size=2", "buffer_size=8", "env.max_cycles=5"]) == 0  # fmt: skip
    assert f"network={paper.CPU_NETWORK}, the suite's CPU network" in capsys.readouterr().err
    assert (results / "rescue_1-small_empty-base" / paper.CPU_NETWORK / "seed_0.json").is_file()
