"""The paper's Tables I, II and III from whatever results exist, with the paper's protocol (reference §9.2).

    python -m benchmarks.tables [--results benchmarks/results/paper] [--fixed-cutoff 20000] [--output DIR]

Per run: each test episode's objects-versus-ticks curve on a 100-tick grid (interpolated, floored), edge-padded to
the longest and averaged over the run's episodes. Per experiment: the mean of its runs' curves. The cutoff of a
(team, layout) is the earliest tick at which the fastest method evaluated there has essentially finished (its mean
curve first exceeds its final value minus 0.5), taken over every experiment of that team and layout present. A cell
is mean +- population std over runs of each run's curve at the cutoff. Cells without results are marked "-", and
the paper's published value stands beside ours. ``--fixed-cutoff`` also reports every cell at a fixed tick, which
stays comparable when methods are added (the paper's cutoff moves with the set of methods).
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from benchmarks.paper_values import TABLES
from marl_agents.evaluate import TICK_GRID, mean_curve

DEFAULT_RESULTS = Path("benchmarks/results/paper")
MISSING = "-"


def split_name(experiment: str) -> tuple[str, str, str]:
    team, layout, variant = experiment.split("-")
    return team, layout, variant


def load_results(root: Path) -> dict[str, list[dict]]:
    """``<root>/<experiment>/seed_<s>.json`` files, grouped by experiment name."""
    results: dict[str, list[dict]] = defaultdict(list)
    for path in sorted(Path(root).glob("*/seed_*.json")):
        run = json.loads(path.read_text())
        results[run["experiment"]].append(run)
    return dict(results)


def run_curve(run: Mapping) -> np.ndarray:
    return mean_curve(run["evaluation"]["episodes"])


def _pad(curves: Sequence[np.ndarray], length: int) -> np.ndarray:
    return np.stack([np.pad(c, (0, max(0, length - len(c))), mode="edge")[:length] for c in curves])


def experiment_curve(runs: Sequence[Mapping]) -> np.ndarray:
    curves = [run_curve(r) for r in runs]
    return _pad(curves, max(len(c) for c in curves)).mean(axis=0)


def finish_index(curve: np.ndarray) -> int:
    """The first grid index where the curve exceeds its final value minus 0.5 (the method has essentially finished)."""
    return int(np.argmax(curve > curve[-1] - 0.5))


def cutoffs(results: Mapping[str, Sequence[Mapping]]) -> dict[tuple[str, str], int]:
    """Per (team, layout): the minimum finishing index over every experiment of that team and layout."""
    out: dict[tuple[str, str], int] = {}
    for experiment, runs in results.items():
        team, layout, _ = split_name(experiment)
        index = finish_index(experiment_curve(runs))
        out[(team, layout)] = min(index, out.get((team, layout), index))
    return out


@dataclass(frozen=True)
class CellValue:
    mean: float
    std: float
    runs: int

    def text(self) -> str:
        return f"{self.mean:.2f} +- {self.std:.2f} ({self.runs})"


def cell_at(runs: Sequence[Mapping], index: int) -> CellValue:
    """Mean +- population std over runs of each run's curve at grid index ``index`` (runs edge-padded)."""
    values = _pad([run_curve(r) for r in runs], index + 1)[:, index]
    return CellValue(float(values.mean()), float(values.std()), len(values))


def build_table(name: str, results: Mapping[str, Sequence[Mapping]], fixed_cutoff: int | None = None) -> dict:
    """One paper table: rows of (team, layout), per variant our cell, the paper's, and the cutoff used."""
    spec = TABLES[name]
    cut = cutoffs(results)
    rows = []
    for (team, layout), published in spec["cells"].items():
        index = cut.get((team, layout))
        row = {"team": team, "layout": layout, "cutoff_ticks": None if index is None else index * TICK_GRID,
               "cells": {}}  # fmt: skip
        for variant in spec["variants"]:
            runs = results.get(f"{team}-{layout}-{variant}", [])
            ours = cell_at(runs, index) if runs and index is not None else None
            fixed = cell_at(runs, fixed_cutoff // TICK_GRID) if runs and fixed_cutoff is not None else None
            row["cells"][variant] = {"ours": ours, "fixed": fixed, "paper": published[variant]}
        rows.append(row)
    return {"name": name, "title": spec["title"], "variants": spec["variants"], "rows": rows,
            "fixed_cutoff": fixed_cutoff}  # fmt: skip


def to_markdown(table: dict) -> str:
    variants = table["variants"]
    head = ["team", "layout", "cutoff (ticks)", *[f"{v}: ours \\| paper" for v in variants]]
    lines = [f"## {table['title']}", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for row in table["rows"]:
        cells = []
        for v in variants:
            c = row["cells"][v]
            ours = c["ours"].text() if c["ours"] is not None else MISSING
            cells.append(f"{ours} \\| {c['paper'][0]:.2f} +- {c['paper'][1]:.2f}")
        cutoff = MISSING if row["cutoff_ticks"] is None else str(row["cutoff_ticks"])
        lines.append("| " + " | ".join([row["team"], row["layout"], cutoff, *cells]) + " |")
    if table["fixed_cutoff"] is not None:
        lines += ["", f"At a fixed cutoff of {table['fixed_cutoff']} ticks (ours only):", "",
                  "| team | layout | " + " | ".join(variants) + " |", "|" + "---|" * (2 + len(variants))]  # fmt: skip
        for row in table["rows"]:
            values = [row["cells"][v]["fixed"].text() if row["cells"][v]["fixed"] else MISSING for v in variants]
            lines.append("| " + " | ".join([row["team"], row["layout"], *values]) + " |")
    lines += ["", "Cells: objects at the cutoff, mean +- population std over training runs (runs in brackets); "
              f"'{MISSING}': no results."]  # fmt: skip
    return "\n".join(lines) + "\n"


def plot_curves(results: Mapping[str, Sequence[Mapping]], output: Path) -> list[Path]:
    """Objects versus ticks per (team, layout): mean +- std over runs per experiment, the cutoff in red."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cut = cutoffs(results)
    groups: dict[tuple[str, str], list[str]] = defaultdict(list)
    for experiment in sorted(results):
        team, layout, _ = split_name(experiment)
        groups[(team, layout)].append(experiment)
    paths = []
    for (team, layout), experiments in groups.items():
        fig, ax = plt.subplots(figsize=(6, 4))
        for experiment in experiments:
            curves = [run_curve(r) for r in results[experiment]]
            stacked = _pad(curves, max(len(c) for c in curves))
            x = np.arange(stacked.shape[1]) * TICK_GRID
            mean, std = stacked.mean(0), stacked.std(0)
            ax.plot(x, mean, label=f"{split_name(experiment)[2]} ({len(curves)} runs)")
            ax.fill_between(x, mean - std, mean + std, alpha=0.2)
        ax.axvline(cut[(team, layout)] * TICK_GRID, color="red", lw=1)
        ax.set_xlabel("simulated ticks (1/240 s)")
        ax.set_ylabel("objects gathered")
        ax.set_title(f"{team} in {layout}")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        fig.tight_layout()
        path = output / f"curves_{team}_{layout}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        paths.append(path)
    return paths


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.tables", description=__doc__.split("\n\n")[0])
    parser.add_argument("--results", type=Path, default=DEFAULT_RESULTS, help="folder of <experiment>/seed_*.json")
    parser.add_argument("--fixed-cutoff", type=int, help="also report every cell at this simulated tick")
    parser.add_argument("--output", type=Path, help="where tables.md and the curves go (default: --results)")
    parser.add_argument("--tables", nargs="+", default=list(TABLES), choices=list(TABLES))
    args = parser.parse_args(argv)
    results = load_results(args.results)
    output = args.output or args.results
    output.mkdir(parents=True, exist_ok=True)
    text = [f"# Paper tables from {sum(len(r) for r in results.values())} runs of {len(results)} experiments", ""]
    for name in args.tables:
        text.append(to_markdown(build_table(name, results, args.fixed_cutoff)))
    (output / "tables.md").write_text("\n".join(text))
    plots = plot_curves(results, output) if results else []
    print("\n".join(text))
    print(f"wrote {output / 'tables.md'} and {len(plots)} curve plot(s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
