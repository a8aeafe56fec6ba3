"""One (experiment, seed) of the paper's suite: train (or resume, or skip), evaluate, and record the result.

``benchmarks.paper`` runs these here, one after another; ``benchmarks.ray_sweep`` runs each as a Ray task. Where a
run and its result are kept: ``benchmarks.paper_layout``.
"""

from __future__ import annotations

import json
import platform
import shutil
import time
from pathlib import Path
from typing import Any

import torch

import sim_env
from benchmarks.paper_layout import result_path, run_folder
from marl_agents.config import (
    ConfigError,
    TrainConfig,
    describe_differences,
    from_dict,
    method_differences,
    train_config,
)
from marl_agents.evaluate import evaluate_run
from marl_agents.learner import Precision
from marl_agents.provenance import cpu_model, git_commit
from marl_agents.trainer import resolve_device, train_or_resume


def device_description(name: str, amp: bool = True) -> str:
    """Where a run trained and at what precision: the same config updates in bfloat16 on a CPU with native bfloat16
    (AMX, AVX512-BF16) and in float32 on one without, and the two learn differently."""
    device = resolve_device(name)
    dtype = Precision.for_device(device, amp).dtype
    updates = f"{str(dtype).removeprefix('torch.')} autocast updates" if dtype is not None else "float32 updates"
    if device.type == "cuda":
        return f"cuda: {torch.cuda.get_device_name(device)}, {updates}"
    return f"cpu: {cpu_model()}, {torch.get_num_threads()} torch threads, {updates}"


def network_for(experiment: str, overrides: dict[str, Any]) -> str:
    """The Q-network a run of ``experiment`` with ``overrides`` trains."""
    return train_config(experiment, **overrides).network


def train_and_evaluate(experiment: str, seed: int, overrides: dict[str, Any], runs_root: Path,
                       episodes: int | None = None, progress: bool = True, keep_root: Path | None = None,
                       take_over: bool = False) -> dict[str, Any]:  # fmt: skip
    """Train (or resume, or skip a finished run) and evaluate one (experiment, seed); returns the result record.

    With ``keep_root`` the run keeps its state in ``<keep_root>/<experiment>/<network>/seed_<s>`` at every
    checkpoint, and resumes from it when its run folder is gone (a fresh machine)."""
    config = train_config(experiment, **{**overrides, "seed": seed})
    run_dir = run_folder(runs_root, experiment, config.network, seed)
    keep_to = None if keep_root is None else run_folder(keep_root, experiment, config.network, seed)
    start = time.perf_counter()
    _, action = train_or_resume(config, run_dir, progress=progress, keep_to=keep_to, take_over=take_over)
    train_seconds = time.perf_counter() - start
    evaluation = evaluate_run(run_dir, episodes=episodes, progress=progress)
    return {
        "experiment": experiment,
        "seed": seed,
        "config": config.to_dict(),
        **git_commit(),
        "device": device_description(config.device, config.amp),
        "train": {
            "action": action,
            "wall_seconds_this_invocation": train_seconds,
            "decisions": config.total_steps,
        },
        "versions": {"sim_env": sim_env.__version__, "torch": torch.__version__, "python": platform.python_version()},
        "evaluation": {"summary": evaluation["summary"], "episodes": evaluation["episodes"]},
    }


def write_result(results_root: Path, result: dict[str, Any]) -> Path:
    """Write one result record atomically (a crash never leaves half a file) and print its summary."""
    path = result_path(results_root, result["experiment"], result["config"]["network"], result["seed"])
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_suffix(".json.tmp")
    partial.write_text(json.dumps(result) + "\n")
    partial.replace(path)
    s, train = result["evaluation"]["summary"], result["train"]
    minutes = train["wall_seconds_this_invocation"] / 60
    print(f"[{train['action']}] {result['experiment']} seed {result['seed']}: {s['objects_mean']:.2f} +- "
          f"{s['objects_std']:.2f} objects ({minutes:.1f} min of training here)")  # fmt: skip
    return path


def refuse_another_method(path: Path, config: TrainConfig) -> None:
    """Raise ``ConfigError`` if the result in ``path`` was made by another method than ``config`` (another recipe,
    env keyword or precision; the seed and how the run executed aside): reporting it as done would put a result of
    settings nobody asked for in their place."""
    try:
        made_by = from_dict(json.loads(path.read_text())["config"])
    except (ConfigError, TypeError, KeyError, ValueError) as exc:  # a damaged file too: never read as done
        raise ConfigError(
            f"{path} records a config this code cannot read ({exc}): move it aside to redo the run"
        ) from exc
    diff = method_differences(made_by, config)
    if diff:
        shown = describe_differences(made_by, config, diff)
        raise ConfigError(f"{path} is a result of another method, which differs in {shown}: give these overrides "
                          "their own --results, --runs-root and --keep-root")  # fmt: skip


def run_experiment(experiment: str, seed: int, overrides: dict[str, Any], runs_root: Path, results_root: Path,
                   episodes: int | None = None, keep_root: Path | None = None,
                   take_over: bool = False) -> Path:  # fmt: skip
    """Train, evaluate and record one (experiment, seed) here; returns the result file (existing ones are kept).

    The run's kept state (``keep_root``) is removed once its result has landed."""
    network = network_for(experiment, overrides)
    path = result_path(results_root, experiment, network, seed)
    if path.is_file():
        refuse_another_method(path, train_config(experiment, **{**overrides, "seed": seed}))
        print(f"[done] {path}")
        return path
    result = train_and_evaluate(experiment, seed, overrides, runs_root, episodes, keep_root=keep_root,
                                take_over=take_over)  # fmt: skip
    written = write_result(results_root, result)
    if keep_root is not None:
        kept = run_folder(keep_root, experiment, network, seed)
        shutil.rmtree(kept, ignore_errors=True)
        for parent in (kept.parent, kept.parent.parent):  # the network's and the experiment's folders, once empty
            if parent.is_dir() and not any(parent.iterdir()):
                parent.rmdir()
    return written
