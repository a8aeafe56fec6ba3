"""Every command ends in one line and exit status 2 on bad input, never a traceback, and leaves no run folder."""

from __future__ import annotations

import importlib.util

import pytest
import torch

from marl_agents import demo, enjoy, evaluate, train
from marl_agents.checkpoint import save_atomic
from sim_env import demo as env_demo

EXPERIMENT = "rescue_1-small_empty-base"
TINY = ["network=fast", "total_decisions=8", "warmup_decisions=2", "batch_size=2", "buffer_size=8",
        "checkpoint_every=4", "env.max_cycles=6"]  # fmt: skip


def _one_line(capsys, prog: str) -> str:
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"{prog}: ") and "Traceback" not in err
    return lines[0]


def _exit_status(command, argv) -> int:
    try:
        return command(argv)
    except SystemExit as stop:  # argparse exits instead of returning
        return stop.code


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["rescue_1-small_emtpy-base"], "did you mean 'rescue_1-small_empty-base'"),
        (["nonsense"], "unknown experiment 'nonsense'"),
        ([EXPERIMENT, "env.bogus=1"], "unknown keyword argument 'bogus'"),
        ([EXPERIMENT, "env.layout=small_emtpy"], "did you mean 'small_empty'"),
        ([EXPERIMENT, "env.max_cycles=-1"], "max_cycles must be an integer >= 1, got -1"),
        ([EXPERIMENT, "env.task=foraging"], "rescue robots do the rescue task"),
        ([EXPERIMENT, "env.rewards={success: .nan}"], "reward weight success must be a finite number"),
        ([EXPERIMENT, "momentum=-5"], "momentum must be >= 0"),
        ([EXPERIMENT, "seed=-1"], "seed must be an integer in 0..4294967295"),
        ([EXPERIMENT, "lr=[1,"], "the value is not valid YAML"),
        ([EXPERIMENT, "lr=.nan"], "lr must be a finite number"),
        ([EXPERIMENT, "lr=.inf"], "lr must be a finite number"),
        ([EXPERIMENT, "netwrk=fast"], "did you mean 'network'"),
        ([EXPERIMENT, "network=fsat"], "did you mean 'fast'"),
    ],
)
def test_marl_train_refuses_bad_input_in_one_line_and_leaves_no_run_folder(tmp_path, capsys, args, message):
    run = tmp_path / "run"
    status = _exit_status(train.main, [*args, "--run-dir", str(run), "--no-progress"])
    assert status == 2
    assert message in _one_line(capsys, "marl-train")
    assert not run.exists()


def test_unrecognized_options_name_the_closest_ones(capsys):
    assert _exit_status(evaluate.main, ["somewhere", "--epsiodes", "3"]) == 2
    assert "'--epsiodes' (did you mean --episodes?)" in _one_line(capsys, "marl-eval")


@pytest.mark.skipif(torch.cuda.is_available(), reason="needs a machine without CUDA")
def test_cuda_without_cuda_leaves_no_run_folder(tmp_path, capsys):
    run = tmp_path / "run"
    assert train.main([EXPERIMENT, "device=cuda", "--run-dir", str(run), "--no-progress"]) == 2
    assert "no CUDA device" in _one_line(capsys, "marl-train")
    assert not run.exists()


@pytest.fixture(scope="module")
def trained_run(tmp_path_factory):
    run = tmp_path_factory.mktemp("cli") / "run"
    assert train.main([EXPERIMENT, *TINY, "--run-dir", str(run), "--no-progress"]) == 0
    return run


@pytest.mark.parametrize(
    ("command", "prog", "args", "message"),
    [
        (evaluate.main, "marl-eval", ["--seed", "-2000000"], "-2000000 is out of range"),
        (evaluate.main, "marl-eval", ["--episodes", "0"], "0 is out of range"),
        (evaluate.main, "marl-eval", ["--episodes", "x"], "'x' is not an integer"),
        (enjoy.main, "marl-enjoy", ["--seed", "-1"], "-1 is out of range"),
        (enjoy.main, "marl-enjoy", ["--max-steps", "0"], "0 is out of range"),
    ],
)
def test_eval_and_enjoy_refuse_bad_numbers(trained_run, capsys, command, prog, args, message):
    assert _exit_status(command, [str(trained_run), *args]) == 2
    assert message in _one_line(capsys, prog)


def _only_format_fields(path):
    save_atomic({"kind": "train" if path.name == "checkpoint.pt" else "policy", "experiment": EXPERIMENT}, path)


def test_checkpoints_holding_only_their_format_fields_are_refused_in_one_line(trained_run, tmp_path, capsys):
    import shutil

    run = tmp_path / "copy"
    shutil.copytree(trained_run, run)
    _only_format_fields(run / "checkpoint.pt")
    assert train.main(["--resume", str(run), "--no-progress"]) == 2
    assert "incomplete train checkpoint: it lacks step, config" in _one_line(capsys, "marl-train")
    policy = sorted((run / "policies").glob("policy_*.pt"))[-1]
    _only_format_fields(policy)
    assert evaluate.main([str(run), "--episodes", "1", "--no-progress"]) == 2
    assert "incomplete policy checkpoint" in _one_line(capsys, "marl-eval")


def test_a_binary_config_is_refused_in_one_line(trained_run, tmp_path, capsys):
    import shutil

    run = tmp_path / "copy"
    shutil.copytree(trained_run, run)
    (run / "config.yaml").write_bytes(bytes(range(256)) * 4)
    assert train.main(["--resume", str(run), "--no-progress"]) == 2
    assert "cannot read the run config" in _one_line(capsys, "marl-train")
    assert evaluate.main([str(run), "--no-progress"]) == 2
    assert "cannot read the run config" in _one_line(capsys, "marl-eval")


@pytest.mark.parametrize(
    ("command", "prog", "args", "message"),
    [
        (demo.main, "marl-demo", ["--experiment", "rescue_1-small_emtpy-base"], "did you mean"),
        (demo.main, "marl-demo", ["--decisions", "5"], "5 is out of range"),
        (demo.main, "marl-demo", ["--seed", "-3"], "-3 is out of range"),
        (env_demo.main, "sim-env-demo", ["--team", "lifting_x"], "not a positive integer"),
        (env_demo.main, "sim-env-demo", ["--team", "flying_2"], "unknown robot type 'flying'"),
        (env_demo.main, "sim-env-demo", ["--max-steps", "0"], "0 is out of range"),
        (env_demo.main, "sim-env-demo", ["--layout", "small_emtpy"], "invalid choice"),
    ],
)
def test_demos_refuse_bad_input_in_one_line(tmp_path, capsys, command, prog, args, message):
    assert _exit_status(command, [*args, "--output", str(tmp_path / "out")]) == 2
    assert message in _one_line(capsys, prog)
    assert not (tmp_path / "out").exists()


@pytest.mark.skipif(importlib.util.find_spec("imageio_ffmpeg") is not None, reason="imageio-ffmpeg is installed")
def test_mp4_without_an_ffmpeg_writer_is_refused_before_the_episode(trained_run, tmp_path, capsys):
    out = tmp_path / "episode.mp4"
    assert enjoy.main([str(trained_run), "--out", str(out)]) == 2
    assert "writing MP4 needs imageio-ffmpeg" in _one_line(capsys, "marl-enjoy")
    assert not out.exists()
