"""A training run's progress by decision window: objects per 1000 decisions and robot collisions per decision.

The probes of docs/reproduction.md are read this way: a team that stops lifting shows falling objects and falling
collisions; one that learns, rising objects. Each source is a run folder (its ``episodes.csv``) or a kept-state
folder (its ``kept_state.pt``, which carries the episode log: a run whose folder is gone is still readable).

    python -m benchmarks.training_windows RUN_OR_KEPT ... [--window 4000] [--plot windows.png] [--json windows.json]
        [--side-by-side]

An episode counts in the window in which it ended (its ``step``: the run's decision count then), so a window holds
whole episodes; a window with no finished episode is left out, and the last one is marked partial when the run has
not reached its end.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

from sim_env.cli import bounded_int

EPISODES_NAME = "episodes.csv"


@dataclass(frozen=True)
class Window:
    """The episodes that ended in decisions ``[start, end)`` of one run."""

    start: int
    end: int
    episodes: int
    decisions: int
    objects: int
    robot_collisions: int
    partial: bool

    @property
    def objects_per_1000(self) -> float:
        return 1000.0 * self.objects / self.decisions

    @property
    def collisions_per_decision(self) -> float:
        return self.robot_collisions / self.decisions


def episode_rows(source: Path) -> list[dict[str, str]]:
    """The episode log of a run folder or a kept-state folder (checked: a damaged kept state is refused)."""
    source = Path(source)
    if (source / EPISODES_NAME).is_file():
        with open(source / EPISODES_NAME, newline="") as f:
            return list(csv.DictReader(f))
    from marl_agents import kept_state  # torch is needed only for kept states
    from marl_agents.checkpoint import load_checked

    if (source / kept_state.KEPT_NAME).is_file():
        return kept_state.episode_rows(load_checked(source / kept_state.KEPT_NAME, kind="kept"))
    raise ValueError(f"{source} holds neither {EPISODES_NAME} (a run folder) nor {kept_state.KEPT_NAME} (a kept state)")


def windows(rows: Sequence[dict[str, str]], width: int) -> list[Window]:
    """Group episodes by the window of ``width`` decisions in which each ended."""
    if width < 1:
        raise ValueError(f"window width must be a positive number of decisions, got {width}")
    groups: dict[int, list[dict[str, str]]] = {}
    for row in rows:
        groups.setdefault(int(row["step"]) // width, []).append(row)
    last = max(groups, default=None)
    out = []
    for index in sorted(groups):
        group = groups[index]
        out.append(Window(
            start=index * width, end=(index + 1) * width, episodes=len(group),
            decisions=sum(int(r["decisions"]) for r in group), objects=sum(int(r["objects"]) for r in group),
            robot_collisions=sum(int(r["robot_collisions"]) for r in group),
            partial=index == last and max(int(r["step"]) for r in group) < (index + 1) * width - 1,
        ))  # fmt: skip
    return out


def _span(w: Window) -> str:
    if w.start % 1000 == 0 and w.end % 1000 == 0:
        return f"{w.start // 1000}-{w.end // 1000}k"
    return f"{w.start}-{w.end}"


def table(name: str, ws: Sequence[Window]) -> str:
    lines = [f"{name}", "| decisions | episodes | objects / 1000 decisions | robot collisions / decision |",
             "|---|---|---|---|"]  # fmt: skip
    for w in ws:
        span = _span(w) + (" (partial)" if w.partial else "")
        lines.append(f"| {span} | {w.episodes} | {w.objects_per_1000:.2f} | {w.collisions_per_decision:.3f} |")
    return "\n".join(lines)


def _cell(w: Window | None) -> str:
    if w is None:
        return ""
    return f"{w.objects_per_1000:.2f} ({w.collisions_per_decision:.3f})" + ("*" if w.partial else "")


def side_by_side(runs: dict[str, list[Window]]) -> str:
    """One table of every run: a row per window, a column per run, each cell the window's objects per 1000
    decisions and (in brackets) robot collisions per decision; blank where that run has no episode ending in the
    window, and marked ``*`` where its window is partial."""
    names = short_names(list(runs))
    by_start = [{w.start: w for w in ws} for ws in runs.values()]
    spans = {w.start: w for ws in runs.values() for w in ws}  # every window width is the same: one --window
    lines = ["| decisions | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
    for start in sorted(spans):
        cells = [_cell(windows_of_run.get(start)) for windows_of_run in by_start]
        lines.append(f"| {_span(spans[start])} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def short_names(sources: Sequence[str]) -> list[str]:
    """Each source's path without the leading folders every source shares (the last three parts for one source):
    ``.../lifting_4-small_empty-ours/smooth_ego/seed_0`` and ``...-base/...`` read as what tells them apart."""
    parts = [Path(source).parts for source in sources]
    if len(parts) == 1:
        return ["/".join(parts[0][-3:])]
    shared = 0
    while all(len(p) > shared + 1 and p[shared] == parts[0][shared] for p in parts):
        shared += 1
    return ["/".join(p[shared:]) for p in parts]


def plot(runs: dict[str, list[Window]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (top, bottom) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    for name, ws in zip(short_names(list(runs)), runs.values(), strict=True):
        mids = [(w.start + w.end) / 2 for w in ws]
        top.plot(mids, [w.objects_per_1000 for w in ws], marker="o", label=name)
        bottom.plot(mids, [w.collisions_per_decision for w in ws], marker="o", label=name)
    top.set_ylabel("objects / 1000 decisions")
    bottom.set_ylabel("robot collisions / decision")
    bottom.set_xlabel("training decisions")
    top.legend(fontsize=7)
    for ax in (top, bottom):
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.training_windows", description=__doc__.splitlines()[0])
    parser.add_argument("sources", nargs="+", type=Path, help="run folders or kept-state folders")
    parser.add_argument("--window", type=bounded_int(1, 10**7), default=4000, help="decisions per window")
    parser.add_argument("--plot", type=Path, help="write a PNG of both measures against the decisions")
    parser.add_argument("--json", type=Path, help="write every window as JSON")
    parser.add_argument("--side-by-side", action="store_true",
                        help="print one table of all runs (a column each) instead of a table per run")  # fmt: skip
    args = parser.parse_args(argv)
    runs = {}
    for source in args.sources:
        try:
            rows = episode_rows(source)
        except Exception as exc:  # a missing or damaged source is one line, never a traceback
            print(f"training_windows: {exc}", file=sys.stderr)
            return 2
        runs[str(source)] = windows(rows, args.window)
        if not args.side_by_side:
            print(table(str(source), runs[str(source)]) + "\n")
    if args.side_by_side:
        legend = "objects per 1000 decisions, robot collisions per decision in brackets; * a partial window"
        print(f"{side_by_side(runs)}\n\n({legend})")
    if args.plot:
        plot(runs, args.plot)
    if args.json:
        payload = {name: [asdict(w) | {"objects_per_1000": w.objects_per_1000,
                                       "collisions_per_decision": w.collisions_per_decision} for w in ws]
                   for name, ws in runs.items()}  # fmt: skip
        args.json.write_text(json.dumps(payload, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
