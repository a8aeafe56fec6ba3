"""Simulator throughput: random actions on the paper's benchmark configurations, against the reference's figures.

For each configuration the env runs seeded uniformly random actions for about ``--seconds`` of wall time per pass
(``--repeats`` passes, the best one reported), resetting episodes as they end, and measures decisions and physics
ticks per second, the share of wall time inside ``pybullet.stepSimulation``, where the rest goes (camera captures,
map updates, observations, shortest paths), the reset time and the memory. The reference figures are DESIGN.md
section 4, measured with intention maps and rendered partial observations; each configuration runs with the
observation modes asked for (``ground_truth``, ``raycast``: the default camera, ``render``: PyBullet rendering).

    python -m benchmarks.bench_env [--seconds S] [--configs NAME ...] [--observations MODE ...] [--output PATH]

The goals (GOALS) are checked and printed, never enforced: ground truth spends under a third of its time outside
physics; the raycast camera reaches 3x the reference with at most 40 % outside physics; rendering reaches 1.5x.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import resource
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from datetime import datetime, timezone
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

import sim_env
from sim_env.profiling import STAGES

DEFAULT_OUTPUT = Path("benchmarks/results/bench_env.json")
OUTSIDE_PHYSICS_GOAL = 1.0 / 3.0  # issue 2: the share of wall time outside physics on 4-robot teams
OBSERVATION_MODES = ("ground_truth", "raycast", "render")


@dataclass(frozen=True)
class Goal:
    """What a mode must reach on the 4-robot configurations (issues 2 and 3)."""

    max_outside_physics: float | None
    min_ratio: float | None


GOALS = {
    "ground_truth": Goal(max_outside_physics=OUTSIDE_PHYSICS_GOAL, min_ratio=None),
    "raycast": Goal(max_outside_physics=0.40, min_ratio=3.0),
    "render": Goal(max_outside_physics=None, min_ratio=1.5),
}
GOAL_TEAM_SIZE = 4
RESET_SAMPLES = 3
REFERENCE_SOURCE = "DESIGN.md section 4 (reference: 2-core machine, one core, best of four ~75 s passes)"


@dataclass(frozen=True)
class Reference:
    """One row of the reference's throughput table."""

    experiment: str
    """The reference row's experiment name (team-layout-variant)."""
    decisions_per_s: float
    ticks_per_decision: float


@dataclass(frozen=True)
class BenchConfig:
    """A benchmarked configuration: built with keywords so it does not depend on experiment names."""

    name: str
    team: str
    layout: str
    task: str
    reference: Reference
    note: str = "reference row: intention maps ('ours') and rendered partial camera observations"

    def make_env(self, observations: str = "ground_truth") -> sim_env.SpatialIntentionParallelEnv:
        """The env for an observation mode: ``ground_truth`` (the base variant, issue 2's goal) or a camera
        (``raycast``, the default, or ``render``) on the reference row's own variant."""
        if observations == "ground_truth":
            return sim_env.parallel_env(team=self.team, layout=self.layout, task=self.task,
                                        partial_observations=False)  # fmt: skip
        return sim_env.parallel_env(self.reference.experiment, partial_observations=True, camera=observations)


CONFIGS: dict[str, BenchConfig] = {
    c.name: c
    for c in (
        BenchConfig("lifting_4-small_empty", "lifting_4", "small_empty", "foraging",
                    Reference("lifting_4-small_empty-ours", 21.0, 29),
                    note="reference row: intention maps ('ours') and rendered partial camera observations (29.1 "
                         "decisions/s with the overhead camera, full observability)"),
        BenchConfig("lifting_4-large_doors", "lifting_4", "large_doors", "foraging",
                    Reference("lifting_4-large_doors-ours", 15.3, 42)),
        BenchConfig("pushing_4-small_divider", "pushing_4", "small_divider", "foraging",
                    Reference("pushing_4-small_divider-ours", 21.2, 25)),
        BenchConfig("lifting_2_throwing_2-large_empty", "lifting_2_throwing_2", "large_empty", "foraging",
                    Reference("lifting_2_throwing_2-large_empty-ours", 15.6, 42)),
        BenchConfig("rescue_4-small_empty", "rescue_4", "small_empty", "rescue",
                    Reference("rescue_4-small_empty-ours", 21.1, 28)),
        BenchConfig("lifting_1-small_empty", "lifting_1", "small_empty", "foraging",
                    Reference("lifting_1-small_empty-base", 15.0, 165),
                    note="reference row: base variant, rendered partial camera observations"),
    )
}  # fmt: skip


# -- instrumentation: the env's own stage profiler (sim_env.profiling) ----------------------------------------
SECTIONS = tuple(stage for stage in STAGES if stage != "physics")
"""Where the time outside physics goes: camera captures (rendered or raycast), writing them into the agents' maps,
building the deciding agent's observation (its shortest-path images included), and the shortest-path searches
outside observations (robot paths, partial rewards). The rest is controllers, contacts and bookkeeping."""


@dataclass(frozen=True)
class MemorySnapshot:
    """The process's memory now (VmRSS), its peak (VmHWM) and ``ru_maxrss``, in MiB."""

    rss_mib: float
    hwm_mib: float
    maxrss_mib: float

    @classmethod
    def take(cls) -> MemorySnapshot:
        status = _proc_status()
        maxrss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # KiB on Linux
        return cls(status.get("VmRSS", float("nan")), status.get("VmHWM", float("nan")), maxrss)


def _proc_status() -> dict[str, float]:
    """``/proc/self/status`` memory lines in MiB (empty where /proc is missing, e.g. macOS)."""
    try:
        lines = Path("/proc/self/status").read_text().splitlines()
    except OSError:
        return {}
    values = {}
    for line in lines:
        key, _, rest = line.partition(":")
        if key in ("VmRSS", "VmHWM"):
            values[key] = float(rest.split()[0]) / 1024  # kB
    return values


# -- measurement -------------------------------------------------------------------------------------------------
@dataclass
class PassStats:
    """One timed pass of random actions."""

    wall_s: float = 0.0
    decisions: int = 0
    """Env steps (decision events)."""
    ticks: int = 0
    """Simulated physics ticks, from ``infos[a]["team_simulated_ticks"]`` (settling ticks at reset excluded)."""
    physics_s: float = 0.0
    """Wall time inside ``stepSimulation``, settling ticks of in-run resets included."""
    physics_calls: int = 0
    episodes_ended: int = 0
    reset_s: float = 0.0
    """Wall time of the resets done inside the pass (episode ends)."""
    reset_physics_s: float = 0.0
    """The part of ``reset_s`` inside ``stepSimulation`` (settling), already in ``physics_s``."""
    section_s: dict[str, float] = field(default_factory=lambda: dict.fromkeys(SECTIONS, 0.0))
    """Wall time inside each of :data:`SECTIONS` (in-run resets excluded)."""

    def time_shares(self) -> dict[str, float]:
        """Shares of the wall time: physics, each section, in-run resets and the rest."""
        if not self.wall_s:
            return {}
        shares = {"physics": self.physics_share, **{k: v / self.wall_s for k, v in self.section_s.items()}}
        shares["resets"] = (self.reset_s - self.reset_physics_s) / self.wall_s
        shares["rest"] = max(0.0, 1.0 - sum(shares.values()))
        return shares

    @property
    def decisions_per_s(self) -> float:
        return self.decisions / self.wall_s if self.wall_s else 0.0

    @property
    def ticks_per_s(self) -> float:
        return self.ticks / self.wall_s if self.wall_s else 0.0

    @property
    def ticks_per_decision(self) -> float:
        return self.ticks / self.decisions if self.decisions else 0.0

    @property
    def physics_share(self) -> float:
        return self.physics_s / self.wall_s if self.wall_s else 0.0

    def summary(self) -> dict[str, float]:
        """The figures of this pass, rounded, for the JSON."""
        return {
            "wall_s": round(self.wall_s, 4),
            "decisions": self.decisions,
            "ticks": self.ticks,
            "decisions_per_s": round(self.decisions_per_s, 3),
            "physics_share": round(self.physics_share, 4),
            "episodes_ended": self.episodes_ended,
        }


def _team_ticks(infos: dict[str, dict]) -> int:
    """Ticks simulated so far this episode (every agent's info carries the same team statistics)."""
    for info in infos.values():
        return int(info["team_simulated_ticks"])
    return 0


def random_actions(env: sim_env.SpatialIntentionParallelEnv, infos: dict[str, dict], rng: np.random.Generator):
    """A uniformly random action for each ready agent (busy agents' actions would be ignored anyway)."""
    actions = {}
    for agent in env.agents:
        if infos[agent]["ready"]:
            space = env.action_space(agent)
            actions[agent] = int(space.start + rng.integers(space.n))
    return actions


def run_pass(env: sim_env.SpatialIntentionParallelEnv, rng: np.random.Generator, seconds: float, seed: int,
             max_decisions: int | None = None) -> PassStats:  # fmt: skip
    """Step random actions for ``seconds`` of wall time (or ``max_decisions`` steps), resetting as episodes end."""
    stats = PassStats()
    profiler = env.profiler
    profiler.clear()
    clock = time.perf_counter
    _, infos = env.reset(seed=seed)
    with profiler.recording():
        start = clock()
        deadline = start + seconds
        prev_ticks = 0
        while clock() < deadline and (max_decisions is None or stats.decisions < max_decisions):
            _, _, _, _, infos = env.step(random_actions(env, infos, rng))
            stats.decisions += 1
            ticks = _team_ticks(infos)
            stats.ticks += ticks - prev_ticks
            prev_ticks = ticks
            if not env.agents:
                stats.episodes_ended += 1
                reset_start = clock()
                before = dict(profiler.seconds)
                _, infos = env.reset()
                stats.reset_s += clock() - reset_start
                stats.reset_physics_s += profiler.seconds["physics"] - before["physics"]
                for section in SECTIONS:  # a reset's captures belong to the reset
                    profiler.seconds[section] = before[section]
                prev_ticks = 0
        stats.wall_s = clock() - start
    stats.section_s = {section: profiler.seconds[section] for section in SECTIONS}
    stats.physics_s, stats.physics_calls = profiler.seconds["physics"], profiler.calls["physics"]
    return stats


def measure_resets(env: sim_env.SpatialIntentionParallelEnv, count: int, seed: int) -> list[float]:
    """Wall seconds of ``count`` resets timed on their own (the first seeded, the rest continuing its sequence)."""
    times = []
    for k in range(count):
        start = time.perf_counter()
        env.reset(seed=seed if k == 0 else None)
        times.append(time.perf_counter() - start)
    return times


@dataclass
class ConfigResult:
    """Everything measured for one configuration; the headline figures are those of the best pass."""

    config: str
    team: str
    layout: str
    task: str
    num_robots: int
    reference_experiment: str
    note: str
    decisions: int
    wall_s: float
    ticks: int
    decisions_per_s: float
    ticks_per_s: float
    ticks_per_decision: float
    physics_share: float
    outside_physics_share: float
    in_run_reset_share: float
    physics_ms_per_tick: float
    reset_s_mean: float
    reset_s_samples: list[float]
    in_run_resets: int
    rss_start_mib: float
    rss_warm_mib: float
    rss_end_mib: float
    rss_growth_mib: float
    """VmRSS after the passes minus VmRSS after construction and the timed resets."""
    hwm_mib: float
    maxrss_mib: float
    reference_decisions_per_s: float
    reference_ticks_per_decision: float
    ratio_to_reference: float
    observations: str
    """``ground_truth``, ``raycast`` or ``render``."""
    meets_outside_physics_goal: bool | None
    """The mode's goal (GOALS: outside-physics share and/or ratio to the reference); None unless four robots."""
    time_shares: dict[str, float] = field(default_factory=dict)
    """Of the best pass's wall time: physics, :data:`SECTIONS`, in-run resets and the rest."""
    passes: list[dict[str, float]] = field(default_factory=list)


def benchmark_config(config: BenchConfig, seconds: float, repeats: int = 1, seed: int = 0,
                     reset_samples: int = RESET_SAMPLES, max_decisions: int | None = None,
                     observations: str = "ground_truth") -> ConfigResult:  # fmt: skip
    """Construct the env, time a few resets, run ``repeats`` passes and keep the best (most decisions per second)."""
    rss_start = MemorySnapshot.take()
    env = config.make_env(observations)
    try:
        num_robots = len(env.possible_agents)
        reset_times = measure_resets(env, reset_samples, seed)
        rss_warm = MemorySnapshot.take()
        rng = np.random.default_rng(seed)
        passes = [run_pass(env, rng, seconds, seed + 1 + k, max_decisions) for k in range(repeats)]
        rss_end = MemorySnapshot.take()
    finally:
        env.close()
    best = max(passes, key=lambda s: s.decisions_per_s)
    ref = config.reference
    outside = 1.0 - best.physics_share
    return ConfigResult(
        config=config.name,
        team=config.team,
        layout=config.layout,
        task=config.task,
        num_robots=num_robots,
        reference_experiment=ref.experiment,
        note=config.note,
        decisions=best.decisions,
        wall_s=best.wall_s,
        ticks=best.ticks,
        decisions_per_s=best.decisions_per_s,
        ticks_per_s=best.ticks_per_s,
        ticks_per_decision=best.ticks_per_decision,
        physics_share=best.physics_share,
        outside_physics_share=outside,
        in_run_reset_share=best.reset_s / best.wall_s if best.wall_s else 0.0,
        physics_ms_per_tick=1e3 * best.physics_s / best.physics_calls if best.physics_calls else 0.0,
        reset_s_mean=float(np.mean(reset_times)) if reset_times else float("nan"),
        reset_s_samples=reset_times,
        in_run_resets=best.episodes_ended,
        rss_start_mib=rss_start.rss_mib,
        rss_warm_mib=rss_warm.rss_mib,
        rss_end_mib=rss_end.rss_mib,
        rss_growth_mib=rss_end.rss_mib - rss_warm.rss_mib,
        hwm_mib=rss_end.hwm_mib,
        maxrss_mib=rss_end.maxrss_mib,
        reference_decisions_per_s=ref.decisions_per_s,
        reference_ticks_per_decision=ref.ticks_per_decision,
        ratio_to_reference=best.decisions_per_s / ref.decisions_per_s,
        observations=observations,
        meets_outside_physics_goal=_meets(GOALS[observations], outside, best.decisions_per_s / ref.decisions_per_s)
        if num_robots == GOAL_TEAM_SIZE
        else None,
        time_shares=best.time_shares(),
        passes=[s.summary() for s in passes],
    )


def _meets(goal: Goal, outside: float, ratio: float) -> bool:
    ok = True
    if goal.max_outside_physics is not None:
        ok &= outside <= goal.max_outside_physics
    if goal.min_ratio is not None:
        ok &= ratio >= goal.min_ratio
    return bool(ok)


# -- reporting ---------------------------------------------------------------------------------------------------
def _goal_text(result: ConfigResult) -> str:
    return {True: "yes", False: "no", None: "n/a"}[result.meets_outside_physics_goal]


def progress_line(index: int, total: int, result: ConfigResult) -> str:
    """The one line printed as a configuration finishes."""
    return (f"[{index}/{total}] {result.config} ({result.observations}): {result.decisions_per_s:.1f} decisions/s "
            f"({result.ratio_to_reference:.2f}x reference), {result.ticks_per_decision:.0f} ticks/decision, "
            f"outside physics {100 * result.outside_physics_share:.0f}% (goal met: {_goal_text(result)}), "
            f"{result.decisions} decisions in {result.wall_s:.1f} s")  # fmt: skip


TABLE_COLUMNS: tuple[tuple[str, Callable[[ConfigResult], str]], ...] = (
    ("config", lambda r: r.config),
    ("observations", lambda r: r.observations),
    ("dec/s", lambda r: f"{r.decisions_per_s:.1f}"),
    ("ticks/s", lambda r: f"{r.ticks_per_s:.0f}"),
    ("ticks/dec", lambda r: f"{r.ticks_per_decision:.1f}"),
    ("ms/tick", lambda r: f"{r.physics_ms_per_tick:.3f}"),
    ("physics %", lambda r: f"{100 * r.physics_share:.1f}"),
    ("outside %", lambda r: f"{100 * r.outside_physics_share:.1f}"),
    ("reset s", lambda r: f"{r.reset_s_mean:.3f}"),
    ("RSS growth MiB", lambda r: f"{r.rss_growth_mib:+.1f}"),
    ("peak MiB", lambda r: f"{r.maxrss_mib:.0f}"),
    ("ref dec/s", lambda r: f"{r.reference_decisions_per_s:.1f}"),
    ("ref ticks/dec", lambda r: f"{r.reference_ticks_per_decision:.0f}"),
    ("ratio", lambda r: f"{r.ratio_to_reference:.2f}"),
    ("goal met", _goal_text),
)


PROFILE_COLUMNS = ("physics", *SECTIONS, "resets", "rest")


def format_profile(results: Sequence[ConfigResult]) -> str:
    """Where the wall time goes, per configuration and observation mode, in percent."""
    headers = ["config", "observations", *(f"{name} %" for name in PROFILE_COLUMNS)]
    rows = [[r.config, r.observations, *(f"{100 * r.time_shares.get(n, 0.0):.1f}" for n in PROFILE_COLUMNS)]
            for r in results]  # fmt: skip
    widths = [max(len(h), *(len(row[i]) for row in rows)) for i, h in enumerate(headers)]

    def line(cells: Sequence[str]) -> str:
        return "  ".join(
            c.ljust(w) if i < 2 else c.rjust(w) for i, (c, w) in enumerate(zip(cells, widths, strict=True))
        )

    return "\n".join([line(headers), line(["-" * w for w in widths]), *(line(row) for row in rows)])


def format_table(results: Sequence[ConfigResult]) -> str:
    """An aligned text table of the headline figures (text left-aligned, numbers right-aligned)."""
    rows = [[fmt(r) for _, fmt in TABLE_COLUMNS] for r in results]
    headers = [name for name, _ in TABLE_COLUMNS]
    widths = [max(len(h), *(len(row[i]) for row in rows)) for i, h in enumerate(headers)]

    def line(cells: Sequence[str]) -> str:
        return "  ".join(
            c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(zip(cells, widths, strict=True))
        )

    return "\n".join([line(headers), line(["-" * w for w in widths]), *(line(row) for row in rows)])


def machine_info() -> dict[str, Any]:
    """Where the figures were measured."""
    try:
        pybullet_version = metadata.version("pybullet")
    except metadata.PackageNotFoundError:
        pybullet_version = "unknown"
    return {
        "platform": platform.platform(),
        "machine": platform.machine(),
        "processor": platform.processor(),
        "python": sys.version.split()[0],
        "pybullet": pybullet_version,
        "numpy": np.__version__,
        "sim_env": sim_env.__version__,
        "cpu_count": os.cpu_count(),
        "cpu_affinity": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None,
    }


def write_json(path: Path, results: Sequence[ConfigResult], settings: dict[str, Any]) -> None:
    """All figures with machine info, settings and a timestamp (the folder is created)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = {
        "benchmark": "bench_env",
        "timestamp": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "machine": machine_info(),
        "settings": settings,
        "reference_source": REFERENCE_SOURCE,
        "goals": {mode: dataclasses.asdict(goal) for mode, goal in GOALS.items()},
        "results": [dataclasses.asdict(r) for r in results],
    }
    path.write_text(json.dumps(payload, indent=2) + "\n")


# -- command -----------------------------------------------------------------------------------------------------
def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.bench_env", description=__doc__.split("\n")[0])
    parser.add_argument("--seconds", type=float, default=20.0, help="wall seconds per pass and configuration")
    parser.add_argument("--configs", nargs="+", choices=list(CONFIGS), default=list(CONFIGS), metavar="NAME",
                        help=f"configurations to run (default: all): {', '.join(CONFIGS)}")  # fmt: skip
    parser.add_argument("--observations", nargs="+", choices=OBSERVATION_MODES, default=list(OBSERVATION_MODES),
                        help="observation modes: ground_truth (issue 2's goal), raycast (the default camera), "
                             "render (the reference's rendered camera)")  # fmt: skip
    parser.add_argument("--output", type=Path, default=DEFAULT_OUTPUT, help="JSON results path")
    parser.add_argument("--repeats", type=int, default=1, help="passes per configuration; the best is reported")
    parser.add_argument("--seed", type=int, default=0, help="seed of the episodes and the random actions")
    parser.add_argument("--max-decisions", type=int, default=None,
                        help="also stop a pass after this many decisions (for smoke tests)")  # fmt: skip
    args = parser.parse_args(argv)
    if args.seconds <= 0 or args.repeats < 1:
        parser.error("--seconds must be > 0 and --repeats >= 1")
    return args


def main(argv: Sequence[str] | None = None) -> int:
    """Run the selected configurations one after another in this process, print the table, write the JSON."""
    args = parse_args(argv)
    results = []
    runs = [(mode, name) for mode in args.observations for name in args.configs]
    for index, (mode, name) in enumerate(runs, start=1):
        result = benchmark_config(CONFIGS[name], args.seconds, args.repeats, args.seed,
                                  max_decisions=args.max_decisions, observations=mode)  # fmt: skip
        results.append(result)
        print(progress_line(index, len(runs), result), flush=True)
    print()
    print(format_table(results))
    print("\nwhere the time goes (share of wall time; camera = captures, map_update = writing them into the maps,")
    print("observation = the deciding agent's observation with its path images, paths = other shortest-path searches)")
    print(format_profile(results))
    settings = {"seconds": args.seconds, "repeats": args.repeats, "seed": args.seed,
                "max_decisions": args.max_decisions, "configs": list(args.configs),
                "observations": list(args.observations)}  # fmt: skip
    write_json(args.output, results, settings)
    print(f"\nwrote {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
