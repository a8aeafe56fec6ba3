"""Kept state across CPU models: a short run recorded on one machine, resumed from its kept state on another.

A kept state resumes bit for bit on the numerics platform that wrote it (``tests/marl_agents/test_kept_state.py``).
On another CPU model the env and the networks may round differently; this measures how much, with what one
machine can do alone: ``record`` on machine A, commit the folder, ``check`` on machine B.

    python -m benchmarks.cross_machine record [--out benchmarks/results/cross_machine]
    python -m benchmarks.cross_machine check [--out benchmarks/results/cross_machine]

``record`` trains the fixed short run twice on this machine: once uninterrupted, once stopped at its midpoint with
its kept state written. It keeps, under ``OUT/<platform>/``, the kept state at the midpoint, the uninterrupted run's
final policy and its evaluation, and ``record.json`` (the machine, CPU, platform and commit). ``check`` takes every
record of another platform, resumes its kept state in a temporary folder here (so it must run from a checkout of
the record's commit, or a later one, which the check names beside the record's), trains to the end, and writes
``OUT/<record platform>/check_<this platform>.json``: the transitions whose rebuilt digests differ and the episodes
realigned, whether the final policy equals the recorded one bit for bit (and the largest weight difference), and
both policies' evaluations on this platform's seeded test episodes beside the record's own.

Under portable numerics (``marl_agents.numerics``: every library pinned to its AVX2 code and float32) the platform
is ``x86_64-portable-avx2`` on every CPU model, and the check compares by CPU model (``host_cpu``):

    python -m marl_agents.numerics python -m benchmarks.cross_machine record
    python -m marl_agents.numerics python -m benchmarks.cross_machine check   # on another CPU model
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path

import torch

EXPERIMENT = "rescue_4-small_empty-ours"
CONFIG = dict(network="fast", total_decisions=1600, warmup_decisions=200, batch_size=16, buffer_size=800,
              checkpoint_every=400, target_update_every=200, torch_threads=1, eval_episodes=5)  # fmt: skip
MIDPOINT = 800
EVAL_EPISODES = 5
DEFAULT_OUT = Path("benchmarks/results/cross_machine")


def _final_policy(run_dir: Path) -> dict:
    from marl_agents.checkpoint import load_checked
    from marl_agents.trainer import latest_policy

    return load_checked(latest_policy(run_dir), kind="policy")["policy"]


def _evaluate(run_dir: Path, episodes: int, weights: dict | None = None) -> dict:
    """The run's final policy (or ``weights`` in its networks) on the run's seeded test episodes, here."""
    from marl_agents.evaluate import load_policy, run_episodes, summarize

    config, policy, _ = load_policy(run_dir)
    if weights is not None:
        policy.load_policy_state_dict(weights)
    records = run_episodes(config, policy, episodes, progress=False)
    summary = summarize(records, cutoffs=(1000, 2000))
    return {"summary": summary, "objects": [int(r["objects"][-1]) for r in records],
            "ticks": [int(r["ticks"][-1]) for r in records]}  # fmt: skip


def host_cpu() -> str:
    from marl_agents.provenance import host_cpu_name

    return host_cpu_name()


def _same_machine_kind(info: dict, platform: str) -> bool:
    recorded_cpu = info.get("host_cpu", info["platform"].rsplit("-", 1)[-1])
    return info["platform"] == platform and recorded_cpu == host_cpu()


def _tensors(tree) -> list[tuple[str, torch.Tensor]]:
    out = []

    def walk(prefix, value):
        if isinstance(value, torch.Tensor):
            out.append((prefix, value))
        elif isinstance(value, dict):
            for k in sorted(value):
                walk(f"{prefix}/{k}", value[k])

    walk("", tree)
    return out


def compare_policies(a: dict, b: dict) -> dict:
    """Whether two policy state trees are bit-identical, and the largest absolute difference of a float tensor."""
    ta, tb = _tensors(a), _tensors(b)
    if [k for k, _ in ta] != [k for k, _ in tb]:
        return {"identical": False, "max_abs_difference": None, "reason": "different tensors"}
    identical = all(torch.equal(x, y) for (_, x), (_, y) in zip(ta, tb, strict=True))
    diffs = [float((x.double() - y.double()).abs().max()) for (_, x), (_, y) in zip(ta, tb, strict=True)
             if x.is_floating_point() and x.numel()]  # fmt: skip
    return {"identical": identical, "max_abs_difference": max(diffs, default=0.0)}


def record(out: Path, experiment: str = EXPERIMENT, values: dict | None = None, midpoint: int = MIDPOINT,
           episodes: int = EVAL_EPISODES) -> Path:  # fmt: skip
    """Record this platform's run (the module's fixed one unless given) under ``out/<platform>``."""
    from marl_agents.config import train_config
    from marl_agents.provenance import cpu_model, git_commit, machine_id, numerics_platform
    from marl_agents.trainer import Trainer

    values = dict(CONFIG if values is None else values)

    platform = numerics_platform()
    folder = out / platform
    if folder.exists():
        raise SystemExit(f"cross_machine: {folder} exists; remove it to record this platform again")
    config = train_config(experiment, **values)
    with tempfile.TemporaryDirectory() as tmp:
        reference = Trainer(config, Path(tmp) / "reference", progress=False, tracker=False)
        reference.train()
        reference.close()
        stopped = Trainer(config, Path(tmp) / "stopped", progress=False, tracker=False, keep_to=folder / "kept")
        while stopped.step < midpoint:
            stopped._one_step()
            if stopped.step % config.checkpoint_every == 0:
                stopped.save_checkpoint()
        stopped.close()
        (folder / "kept" / "claim.json").unlink()  # nobody advances this run: any machine may resume it
        torch.save(_final_policy(Path(tmp) / "reference"), folder / "reference_policy.pt")
        evaluation = _evaluate(Path(tmp) / "reference", episodes)
    info = {"experiment": experiment, "config": values, "midpoint": midpoint, "episodes": episodes,
            "machine": machine_id(), "cpu": cpu_model(), "host_cpu": host_cpu(), "platform": platform,
            "code": git_commit(),
            "evaluation": evaluation}  # fmt: skip
    (folder / "record.json").write_text(json.dumps(info, indent=1) + "\n")
    return folder


def check(out: Path) -> list[Path]:
    """Resume every record of another platform under ``out`` here; write ``check_<this platform>.json`` beside it."""
    from marl_agents.provenance import cpu_model, git_commit, numerics_platform
    from marl_agents.trainer import Trainer

    here = numerics_platform()
    written = []
    for record_file in sorted(out.glob("*/record.json")):
        info = json.loads(record_file.read_text())
        if _same_machine_kind(info, here):
            continue
        folder = record_file.parent
        with tempfile.TemporaryDirectory() as tmp:
            # From a later commit too (the record names its own): the rebuild code is what changes between them.
            trainer = Trainer.resume_from_kept(folder / "kept", Path(tmp) / "resumed", progress=False, tracker=False,
                                               other_commit=True)  # fmt: skip
            report = trainer.rebuild_report
            trainer.train()
            trainer.close()
            reference = torch.load(folder / "reference_policy.pt", weights_only=True)
            result = {"record_platform": info["platform"], "platform": here, "cpu": cpu_model(),
                      "record_host_cpu": info.get("host_cpu"), "host_cpu": host_cpu(), "code": git_commit(),
                      "record_code": info["code"],
                      "rebuild": {"transitions": report.transitions, "differing": report.differing,
                                  "realigned_episodes": report.realigned, "seconds": round(report.seconds, 2)},
                      "final_policy": compare_policies(_final_policy(Path(tmp) / "resumed"), reference),
                      "evaluation_here": _evaluate(Path(tmp) / "resumed", info["episodes"]),
                      # The recorded policy on this platform's env: what the env's own rounding changes alone.
                      "evaluation_recorded_policy_here": _evaluate(Path(tmp) / "resumed", info["episodes"], reference),
                      "evaluation_recorded": info["evaluation"]}  # fmt: skip
        path = folder / f"check_{here if host_cpu() in here else f'{here}-{host_cpu()}'}.json"
        path.write_text(json.dumps(result, indent=1) + "\n")
        written.append(path)
    return written


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.cross_machine", description=__doc__.splitlines()[0])
    parser.add_argument("command", choices=("record", "check"))
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help=f"the records' folder (default {DEFAULT_OUT})")
    args = parser.parse_args(argv)
    from marl_agents.checkpoint import CheckpointError

    torch.set_num_threads(1)
    try:
        if args.command == "record":
            print(f"recorded {record(args.out)}")
        else:
            written = check(args.out)
            for path in written:
                print(f"wrote {path}: {json.loads(path.read_text())['final_policy']}")
            if not written:
                print(f"cross_machine: no record of another platform under {args.out}", file=sys.stderr)
                return 2
    except CheckpointError as exc:
        print(f"cross_machine: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
