"""What one of the campaign's runs costs: training decisions per second as the campaign trains, and the core-hours
of a full-budget ``lifting_4`` run at that rate, against the goal of 2; beside an older commit in the same run.

    python -m benchmarks.bench_campaign [--decisions 300] [--rounds 2] [--numerics portable native]
                                        [--baseline-commit REV [--side-by-side]] [--output FILE]

The campaign (``benchmarks/campaign.sh``) trains ``lifting_4-small_empty-ours`` with ``smooth_ego``, one PyTorch
thread a run and ``numerics=portable``, one run per core; ``native`` is what a run that stays on one machine costs
(bfloat16 updates where the CPU has it natively). Each measurement is a child process (started through
``marl_agents.numerics`` for ``portable``: the pins are read when the libraries load) that times ``--decisions``
training decisions after a 40-decision warm-up (``bench_learner.training_speed``: the trainer's own loop, env,
acting, storing, sampling and one batch-32 update every 4 decisions). With ``--baseline-commit`` the same child runs
the code of that commit (a git worktree) in every round, alternating order, or with ``--side-by-side`` at the same
time as the current one, each on a core of its own (as the campaign's two lanes train), so that a slow stretch of
the shared machine hits both alike; the ratio is given per round and as the median. The core-hours assume the rate
holds over the run's 164,000 decisions (an update's cost does not grow with the buffer).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import statistics
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

EXPERIMENT = "lifting_4-small_empty-ours"
NETWORK = "smooth_ego"
FULL_BUDGET_DECISIONS = 164_000
CORE_HOURS_GOAL = 2.0
DEFAULT_OUTPUT = Path("benchmarks/results/bench_campaign.json")


def _child_code(decisions: int, numerics: str) -> str:
    """What the child runs, from the tree under test: ``training_speed(steps, **overrides)`` has this form from
    commit 7083ac4 on, and ``numerics`` is a training setting from the portable pins' commit on."""
    return (
        "import json\n"
        "from benchmarks.bench_learner import training_speed\n"
        f"row = training_speed({decisions}, network={NETWORK!r}, torch_threads=1, numerics={numerics!r})\n"
        "print('RESULT ' + json.dumps(row))\n"
    )


def _start(tree: Path, decisions: int, numerics: str) -> subprocess.Popen:
    command = [sys.executable, "-c", _child_code(decisions, numerics)]
    if numerics == "portable":
        command = [sys.executable, "-m", "marl_agents.numerics", *command]
    env = {**os.environ, "PYTHONPATH": str(tree)}
    return subprocess.Popen(command, cwd=tree, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _finish(child: subprocess.Popen, tree: Path) -> dict:
    stdout, stderr = child.communicate()
    if child.returncode != 0:
        raise RuntimeError(f"the measurement in {tree} failed:\n{stderr[-2000:]}")
    line = next(line for line in stdout.splitlines() if line.startswith("RESULT "))
    row = json.loads(line.removeprefix("RESULT "))
    rate = row["decisions_per_s"]
    return {"decisions_per_s": rate, "core_hours_full_budget": FULL_BUDGET_DECISIONS / rate / 3600,
            "ms_per_decision": row["ms_per_decision"]}  # fmt: skip


def measure(tree: Path, decisions: int, numerics: str) -> dict:
    """One child's figures: decisions per second and ms per decision by the trainer's sections."""
    return _finish(_start(tree, decisions, numerics), tree)


def measure_side_by_side(trees: Sequence[Path], decisions: int, numerics: str) -> list[dict]:
    """One child per tree, all at once (one core each, as the campaign's two lanes train): a slow stretch of the
    shared machine then hits them together, and their ratio holds where sequential children drift apart."""
    children = [_start(tree, decisions, numerics) for tree in trees]
    return [_finish(child, tree) for child, tree in zip(children, trees, strict=True)]


@contextlib.contextmanager
def _tree(commit: str | None):
    if commit is None:
        yield None
        return
    from benchmarks.bench_learner import checkout

    with checkout(commit) as tree:
        yield tree


def _report(r: int, rounds: int, code: str, mode: str, row: dict) -> None:
    print(f"round {r + 1}/{rounds} {code} {mode}: {row['decisions_per_s']:.2f} decisions/s, "
          f"{row['core_hours_full_budget']:.2f} core-hours a full-budget run", file=sys.stderr, flush=True)  # fmt: skip


def run(decisions: int, rounds: int, numerics: Sequence[str], baseline_commit: str | None,
        side_by_side: bool = False) -> dict:  # fmt: skip
    from marl_agents.provenance import cpu_model, git_commit

    here = Path(__file__).resolve().parents[1]
    with _tree(baseline_commit) as old:
        trees = {"current": here} | ({"baseline": old} if old is not None else {})
        keys = [(code, mode) for mode in numerics for code in trees]
        samples: dict[str, list[dict]] = {f"{code} {mode}": [] for code, mode in keys}
        for r in range(rounds):
            if side_by_side:
                for mode in numerics if r % 2 == 0 else reversed(numerics):
                    rows = measure_side_by_side(list(trees.values()), decisions, mode)
                    for code, row in zip(trees, rows, strict=True):
                        samples[f"{code} {mode}"].append(row)
                        _report(r, rounds, code, mode, row)
                continue
            for code, mode in keys if r % 2 == 0 else reversed(keys):
                row = measure(trees[code], decisions, mode)
                samples[f"{code} {mode}"].append(row)
                _report(r, rounds, code, mode, row)
    median = {
        key: {
            "decisions_per_s": statistics.median(s["decisions_per_s"] for s in rows),
            "core_hours_full_budget": statistics.median(s["core_hours_full_budget"] for s in rows),
            "ms_per_decision": {
                k: statistics.median(s["ms_per_decision"].get(k, 0.0) for s in rows) for k in rows[0]["ms_per_decision"]
            },
        }
        for key, rows in samples.items()
    }
    result = {"cpu": cpu_model(), "code": git_commit(), "baseline_commit": baseline_commit, "experiment": EXPERIMENT,
              "network": NETWORK, "torch_threads": 1, "numerics": list(numerics), "decisions": decisions,
              "rounds": rounds, "side_by_side": side_by_side, "core_hours_goal": CORE_HOURS_GOAL, "median": median,
              "samples": samples}  # fmt: skip
    if baseline_commit is not None:
        result["current_over_baseline"] = {}
        for mode in numerics:
            pairs = zip(samples[f"current {mode}"], samples[f"baseline {mode}"], strict=True)
            ratios = [c["decisions_per_s"] / b["decisions_per_s"] for c, b in pairs]
            result["current_over_baseline"][mode] = {"per_round": ratios, "median": statistics.median(ratios)}
    return result


def format_table(result: dict) -> str:
    sections = sorted({k for row in result["median"].values() for k in row["ms_per_decision"]})
    rows = [
        "| code | numerics | decisions/s | core-hours a full-budget run | "
        + " | ".join(f"{s} ms" for s in sections)
        + " |",
        "|---|---|---|---|" + "---|" * len(sections),
    ]
    for key, row in result["median"].items():
        code, mode = key.split(" ")
        label = (
            (result["code"]["commit"] or "not a git checkout")[:7] if code == "current" else result["baseline_commit"]
        )
        cells = " | ".join(f"{row['ms_per_decision'].get(s, 0.0):.1f}" for s in sections)
        rows.append(f"| {code} ({label}) | {mode} | {row['decisions_per_s']:.2f} | "
                    f"{row['core_hours_full_budget']:.2f} | {cells} |")  # fmt: skip
    for mode, ratio in result.get("current_over_baseline", {}).items():
        per_round = ", ".join(f"{r:.2f}" for r in ratio["per_round"])
        rows.append(f"current / baseline, {mode}: {ratio['median']:.2f}x (rounds {per_round})")
    rows.append(f"goal: at most {result['core_hours_goal']:.0f} core-hours a full-budget run")
    return "\n".join(rows)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.bench_campaign", description=__doc__.split("\n\n")[0])
    parser.add_argument("--decisions", type=int, default=300, help="timed training decisions per child")
    parser.add_argument("--rounds", type=int, default=2, help="children per code and numerics, alternating order")
    parser.add_argument("--numerics", nargs="+", choices=("portable", "native"), default=["portable", "native"],
                        help="the numerics to time (the campaign's: portable)")  # fmt: skip
    parser.add_argument("--baseline-commit", metavar="REV", help="also time this commit's code (a git worktree)")
    parser.add_argument("--side-by-side", action="store_true",
                        help="run the current and the baseline child at once, one core each, as the campaign's lanes "
                        "train (the ratio then survives the shared machine's drift)")  # fmt: skip
    parser.add_argument("--output", type=Path, default=DEFAULT_OUTPUT)
    args = parser.parse_args(argv)
    for name in ("decisions", "rounds"):
        if getattr(args, name) < 1:
            parser.error(f"--{name} must be at least 1, got {getattr(args, name)}")
    if args.side_by_side and not args.baseline_commit:
        parser.error("--side-by-side needs --baseline-commit: it runs the current code beside that commit's")
    result = run(args.decisions, args.rounds, args.numerics, args.baseline_commit, args.side_by_side)
    print(format_table(result))
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(result, indent=1) + "\n")
    print(f"wrote {args.output}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
