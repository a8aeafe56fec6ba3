"""All throughput benchmarks in one place: run the env and learner benchmarks, write one summary.

    python -m benchmarks.summary [--seconds 15] [--repeats 1] [--skip-run]      # nox -s bench

Runs ``benchmarks.bench_env`` (default camera and rendered camera, the five paper configurations) and
``benchmarks.bench_learner``, then writes ``benchmarks/results/summary.json`` and ``summary.md``: every figure next
to its reference (DESIGN.md section 4) or goal, with the ratio. ``--skip-run`` only rebuilds the summary from the
existing JSON files.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

from benchmarks import bench_env

RESULTS = Path("benchmarks/results")


def summarize(env: dict, learner: dict) -> dict:
    rows = []
    for r in env["results"]:
        goal = env["goals"][r["observations"]]
        rows.append({
            "what": f"{r['config']} ({r['observations']})",
            "value": r["decisions_per_s"], "unit": "decisions/s",
            "reference": r["reference_decisions_per_s"], "ratio": r["ratio_to_reference"],
            "goal": goal["min_ratio"], "outside_physics": r["outside_physics_share"],
            "goal_outside_physics": goal["max_outside_physics"], "peak_mib": r["hwm_mib"],
        })  # fmt: skip
    lr = learner["results"]
    goals = learner["goals"]
    for key, value in lr["updates_per_s"].items():
        rows.append({"what": f"{key} updates per second (batch 32)", "value": value, "unit": "updates/s",
                     "reference": 0.1 if key.startswith("paper/cpu") else None, "ratio": None,
                     "goal": None})  # fmt: skip
    paper = lr["update_speedup"]["paper"]
    rows.append({"what": "paper network CPU update, current / baseline", "value": paper, "unit": "x",
                 "reference": None, "ratio": paper, "goal": goals["paper_update_speedup"]})  # fmt: skip
    memory = lr["replay_memory"]
    rows.append({"what": f"replay memory, {memory['transitions']} transitions x {memory['channels']} channels",
                 "value": memory["mib"], "unit": "MiB", "reference": memory["reference_mib_float32"],
                 "ratio": memory["fraction_of_reference"], "goal": memory["goal_fraction"]})  # fmt: skip
    for t in lr["training"]:
        current = t["configuration"] == "current"
        rows.append({"what": f"training decisions per second, {t['configuration']}", "value": t["decisions_per_s"],
                     "unit": "decisions/s", "reference": None, "ratio": t["over_baseline"],
                     "goal": goals["training_speedup"] if current else None})  # fmt: skip
    profile = [{"what": f"{r['config']} ({r['observations']})", **r["time_shares"]}
               for r in env["results"] if r.get("time_shares")]  # fmt: skip
    return {"env_timestamp": env["timestamp"], "learner_timestamp": learner["timestamp"], "machine": env["machine"],
            "rows": rows, "time_profile": profile}  # fmt: skip


def to_markdown(summary: dict) -> str:
    def fmt(v, digits=2):
        return "-" if v is None else f"{v:.{digits}f}"

    lines = [f"# Benchmark summary (env {summary['env_timestamp']}, learner {summary['learner_timestamp']})", "",
             "| what | value | unit | reference | ratio | goal | outside physics | peak MiB |",
             "|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for r in summary["rows"]:
        cells = [r["what"], fmt(r["value"]), r["unit"], fmt(r["reference"]), fmt(r["ratio"]), fmt(r.get("goal")),
                 fmt(r.get("outside_physics")), fmt(r.get("peak_mib"), 0)]  # fmt: skip
        lines.append("| " + " | ".join(cells) + " |")
    if summary.get("time_profile"):
        columns = bench_env.PROFILE_COLUMNS
        lines += ["", "Where the env's wall time goes, in percent (camera: captures; map_update: writing them into the "
                  "agents' maps; observation: the deciding agent's observation, its shortest-path images included; "
                  "paths: other shortest-path searches; rest: controllers, contacts, bookkeeping):", "",
                  "| configuration | " + " | ".join(columns) + " |", "|---" * (len(columns) + 1) + "|"]  # fmt: skip
        for p in summary["time_profile"]:
            lines.append(f"| {p['what']} | " + " | ".join(f"{100 * p.get(c, 0.0):.1f}" for c in columns) + " |")
    lines += ["", "Env ratios: decisions per second against the reference implementation's figures on the same kind of "
              "machine (DESIGN.md section 4); replay memory against the reference's float32 arrays (1.5 GB at C = 4, "
              "scaled to C); the paper network's reference is about 10 s per update on two CPU cores."]  # fmt: skip
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.summary", description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=15.0, help="env benchmark seconds per configuration")
    parser.add_argument("--repeats", type=int, default=1, help="env benchmark passes per configuration (best kept)")
    parser.add_argument("--skip-run", action="store_true", help="only rebuild the summary from existing results")
    args = parser.parse_args(argv)
    env_path, learner_path = RESULTS / "bench_env.json", RESULTS / "bench_learner.json"
    if not args.skip_run:
        # Each benchmark in its own process, so one's memory (torch, the env's buffers) does not enter the other's.
        run = [sys.executable, "-m"]
        subprocess.run([*run, "benchmarks.bench_env", "--seconds", str(args.seconds), "--repeats", str(args.repeats),
                        "--observations", "raycast", "render"], check=True)  # fmt: skip
        subprocess.run([*run, "benchmarks.bench_learner"], check=True)
    summary = summarize(json.loads(env_path.read_text()), json.loads(learner_path.read_text()))
    (RESULTS / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    text = to_markdown(summary)
    (RESULTS / "summary.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
