"""The paper's Tables I, II and III from whatever results exist, with the paper's protocol.

The protocol is docs/behaviour.md#evaluation-protocol.

    python -m benchmarks.tables [--results benchmarks/results/paper] [--fixed-cutoff TICKS] [--output DIR]

It reads ``<results>/<experiment>/<network>/seed_<s>.json``, the files ``benchmarks.paper`` writes.

Per run: each test episode's objects-versus-ticks curve on a 100-tick grid (interpolated, floored), edge-padded to
the longest and averaged over the run's episodes. Per experiment: the mean of its runs' curves.

The cutoff of a (team, layout) is the paper's: the earliest tick at which the fastest method evaluated there has
essentially finished (its mean curve first exceeds its final value minus 0.5), taken over every experiment of that
team and layout present. A cell is mean +- population std over runs of each run's curve at the cutoff, with the
paper's published value beside it; cells without results are marked "-".

Because that cutoff moves with the set of methods present (adding a faster method moves it earlier for every
method), each table also reports every cell at a fixed simulated tick, which stays comparable as results are added:
20000 ticks for the foraging tables (I and III) and 1000 ticks for rescue (Table II; the first full-budget rescue
runs finished ``small_empty`` in about 900 to 1000 ticks). ``--fixed-cutoff TICKS`` sets that tick for every table.

Each row that has both an ``ours`` and a ``base`` experiment with results gets two two-sided tests of ours against
base on the per-run values at the cutoff (the values each cell's mean and std are over): Welch's t-test (unequal
variances) and the Mann-Whitney U rank test (scipy's "auto" method: exact without ties when either side has at most
8 runs, else the normal approximation with tie and continuity corrections). A p-value is "n/a" where its test is not
defined: fewer than 2 runs on a side, for Welch both samples constant, for the rank test every value the same.

Runs made with different Q-networks (``fast`` on the CPU, ``paper`` on a GPU) are never pooled: a (team, layout)
gets one row per network that made any of its runs, and the cutoff, the cells and the tests of a row use only that
network's runs.

The curves (``curves_<team>_<layout>_<network>.png``) show every run of every method of a row as a thin line and each
method's mean as a thick one, with the cutoff and the fixed tick as vertical lines.
"""

from __future__ import annotations

import argparse
import json
import math
import warnings
from collections import defaultdict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from scipy import stats

from benchmarks.paper_layout import refuse_old_layout
from benchmarks.paper_values import TABLES
from marl_agents.config import ConfigError, TrainConfig, from_dict, method_differences
from marl_agents.evaluate import TICK_GRID, mean_curve
from sim_env.cli import CommandParser, refuse

if TYPE_CHECKING:  # matplotlib is imported only when plotting
    from matplotlib.figure import Figure

DEFAULT_RESULTS = Path("benchmarks/results/paper")
MISSING = "-"
NOT_APPLICABLE = "n/a"
# The fixed tick per table: foraging (Tables I and III) at the 20000 ticks the reproduction notes have used; rescue
# (Table II) at 1000 ticks, about where the first full-budget rescue_4-small_empty runs had finished (900 to 1000).
FIXED_TICKS = {"I": 20000, "II": 1000, "III": 20000}


def split_name(experiment: str) -> tuple[str, str, str]:
    team, layout, variant = experiment.split("-")
    return team, layout, variant


def load_results(root: Path) -> dict[str, list[dict]]:
    """``<root>/<experiment>/<network>/seed_<s>.json`` files, grouped by experiment name.

    A file whose record names another experiment or network than its folders, or one in the layout before results
    were kept per network (``<experiment>/seed_<s>.json``), is refused by name rather than read into the wrong cell.
    """
    root = Path(root)
    refuse_old_layout(root)
    results: dict[str, list[dict]] = defaultdict(list)
    for path in sorted(root.glob("*/*/seed_*.json")):
        run = json.loads(path.read_text())
        experiment, network = path.parent.parent.name, path.parent.name
        if run.get("experiment") != experiment or network_of(run) != network:
            raise ValueError(f"{path} holds a run of {run.get('experiment')} with the {network_of(run)} network, "
                             f"not of {experiment} with {network}")  # fmt: skip
        results[experiment].append(run)
        _refuse_mixed_methods(path, run, results[experiment])
    return dict(results)


def _refuse_mixed_methods(path: Path, run: Mapping, runs: Sequence[Mapping]) -> None:
    """Raise ValueError if ``run`` (read from ``path``) and an earlier run of its cell (its experiment and network)
    were made by different methods: pooled, their mean would describe neither (a noisy-radio run among
    perfect-channel ones, a changed recipe). The seed and how a run executed (``EXECUTION_KEYS``) may differ."""
    made_by = _config_of(path, run)
    for other in runs[:-1]:
        if network_of(other) != network_of(run):
            continue
        diff = method_differences(_config_of(path, other), made_by)
        if diff:
            raise ValueError(f"{path} (seed {run['seed']}) and seed {other['seed']} of {run['experiment']} with "
                             f"{network_of(run)} were made by different methods (they differ in {', '.join(diff)}): "
                             "keep each method's results under a results root of its own")  # fmt: skip


def _config_of(path: Path, run: Mapping) -> TrainConfig:
    try:
        return from_dict({"experiment": run.get("experiment"), **run["config"]})
    except (ConfigError, TypeError, KeyError) as exc:
        raise ValueError(f"{path} holds a run whose config this code cannot read: {exc}") from exc


def network_of(run: Mapping) -> str:
    """The Q-network that made a run (its config's ``network``)."""
    try:
        return str(run["config"]["network"])
    except (KeyError, TypeError):
        raise ValueError(
            f"the result of {run.get('experiment')} seed {run.get('seed')} records no config.network: the tables "
            "never pool runs of different networks, so every result must name the network that made it"
        ) from None


def by_network(results: Mapping[str, Sequence[Mapping]]) -> dict[str, dict[str, list[Mapping]]]:
    """``results`` split per network (sorted by name): network -> experiment -> that network's runs."""
    out: dict[str, dict[str, list[Mapping]]] = defaultdict(lambda: defaultdict(list))
    for experiment, runs in results.items():
        for run in runs:
            out[network_of(run)][experiment].append(run)
    return {network: dict(out[network]) for network in sorted(out)}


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


def fixed_tick(name: str, override: int | None = None) -> int:
    """The fixed tick of table ``name``: ``override`` when given, else the table's default (``FIXED_TICKS``)."""
    return FIXED_TICKS[name] if override is None else override


def row_fixed_ticks(override: int | None = None) -> dict[tuple[str, str], tuple[int, ...]]:
    """Per (team, layout) of any table: the distinct fixed ticks of the tables it is a row of."""
    out: dict[tuple[str, str], set[int]] = defaultdict(set)
    for name, spec in TABLES.items():
        for row in spec["cells"]:
            out[row].add(fixed_tick(name, override))
    return {row: tuple(sorted(ticks)) for row, ticks in out.items()}


@dataclass(frozen=True)
class CellValue:
    mean: float
    std: float
    runs: int

    def text(self) -> str:
        return f"{self.mean:.2f} +- {self.std:.2f} ({self.runs})"


def values_at(runs: Sequence[Mapping], index: int) -> np.ndarray:
    """Each run's curve at grid index ``index`` (a run that ended earlier holds its final value: edge-padded)."""
    return _pad([run_curve(r) for r in runs], index + 1)[:, index]


def cell_at(runs: Sequence[Mapping], index: int) -> CellValue:
    """Mean +- population std over runs of each run's curve at grid index ``index`` (runs edge-padded)."""
    values = values_at(runs, index)
    return CellValue(float(values.mean()), float(values.std()), len(values))


@dataclass(frozen=True)
class Significance:
    """Two-sided tests of ours against base; a p-value is None where its test is not defined for the samples."""

    n_ours: int
    n_base: int
    welch_p: float | None
    rank_p: float | None


def _finite(p: float) -> float | None:
    return float(p) if math.isfinite(p) else None


# The rank test's null distribution: every split of the pooled runs into the two sides (exact up to this many
# splits: 9 runs a side; a seeded Monte Carlo sample of this size beyond). scipy's default takes the normal
# approximation as soon as two values tie, which with a table's 2 to 5 runs a side gives p-values below the smallest
# the exact test can reach (0.077 for 3 runs against 3, where no split is more extreme than 2 of the 20).
RANK_TEST_SPLITS = 99_999


def significance(ours: Sequence[float], base: Sequence[float]) -> Significance:
    """Welch's t-test and the Mann-Whitney U test (both two-sided) of the per-run values ``ours`` against ``base``.

    The rank test is the permutation test of U (exact for up to 9 runs a side), ties included. Not defined (None):
    both tests with fewer than 2 values on a side; Welch's when both samples are constant (its standard error is 0);
    the rank test's when every value of both samples is the same (no ranks to compare).
    """
    a, b = np.asarray(ours, dtype=float), np.asarray(base, dtype=float)
    if len(a) < 2 or len(b) < 2:
        return Significance(len(a), len(b), None, None)
    welch = rank = None
    with warnings.catch_warnings():
        # scipy warns of "catastrophic cancellation" whenever one sample is constant, even where the p-value is
        # well defined (the other sample has spread); the undefined cases are excluded by the checks below.
        warnings.simplefilter("ignore", RuntimeWarning)
        if np.ptp(a) > 0 or np.ptp(b) > 0:
            welch = _finite(stats.ttest_ind(a, b, equal_var=False).pvalue)
        if np.ptp(np.concatenate([a, b])) > 0:
            splits = stats.PermutationMethod(n_resamples=RANK_TEST_SPLITS, rng=np.random.default_rng(0))
            rank = _finite(stats.mannwhitneyu(a, b, alternative="two-sided", method=splits).pvalue)
    return Significance(len(a), len(b), welch, rank)


def p_text(p: float | None) -> str:
    """A p-value for the table: three decimals, scientific below 0.001, ``NOT_APPLICABLE`` for None."""
    if p is None:
        return NOT_APPLICABLE
    return f"{p:.3f}" if p >= 1e-3 else f"{p:.1e}"


def build_table(name: str, results: Mapping[str, Sequence[Mapping]], fixed_cutoff: int | None = None) -> dict:
    """One paper table: rows of (team, layout), per variant our cell at the cutoff and at the fixed tick, the paper's,
    the cutoff used, and the test of ours against base. ``fixed_cutoff`` (ticks) defaults to ``FIXED_TICKS[name]``.
    """
    spec = TABLES[name]
    fixed = fixed_tick(name, fixed_cutoff)
    networks = by_network(results)
    cut = {network: cutoffs(runs) for network, runs in networks.items()}
    rows = []
    for (team, layout), published in spec["cells"].items():
        present = [n for n, runs in networks.items() if any(f"{team}-{layout}-{v}" in runs for v in spec["variants"])]
        for network in present or [None]:  # a row without results says so under no network
            row_results = networks.get(network, {})
            index = cut.get(network, {}).get((team, layout))
            cutoff_ticks = None if index is None else index * TICK_GRID
            row = {"team": team, "layout": layout, "network": network, "cutoff_ticks": cutoff_ticks, "cells": {},
                   "significance": None}  # fmt: skip
            for variant in spec["variants"]:
                runs = row_results.get(f"{team}-{layout}-{variant}", [])
                ours = cell_at(runs, index) if runs and index is not None else None
                at_fixed = cell_at(runs, fixed // TICK_GRID) if runs else None
                row["cells"][variant] = {"ours": ours, "fixed": at_fixed, "paper": published[variant]}
            ours_runs, base_runs = (row_results.get(f"{team}-{layout}-{v}", []) for v in ("ours", "base"))
            if "base" in spec["variants"] and ours_runs and base_runs and index is not None:
                row["significance"] = significance(values_at(ours_runs, index), values_at(base_runs, index))
            rows.append(row)
    return {"name": name, "title": spec["title"], "variants": spec["variants"], "rows": rows, "fixed_cutoff": fixed}


def _significance_cells(test: Significance | None) -> list[str]:
    if test is None:
        return [MISSING] * 3
    return [f"{test.n_ours}, {test.n_base}", p_text(test.welch_p), p_text(test.rank_p)]


def to_markdown(table: dict) -> str:
    """The table as markdown: cells at the cutoff beside the paper's, the tests, then the cells at the fixed tick."""
    variants, fixed = table["variants"], table["fixed_cutoff"]
    head = ["team", "layout", "network", "cutoff (ticks)", *[f"{v}: ours \\| paper" for v in variants],
            "runs (ours, base)", "Welch p", "rank p", *[f"{v}: at {fixed} ticks" for v in variants]]  # fmt: skip
    lines = [f"## {table['title']}", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for row in table["rows"]:
        cells = []
        for v in variants:
            c = row["cells"][v]
            ours = c["ours"].text() if c["ours"] is not None else MISSING
            cells.append(f"{ours} \\| {c['paper'][0]:.2f} +- {c['paper'][1]:.2f}")
        at_fixed = [row["cells"][v]["fixed"].text() if row["cells"][v]["fixed"] else MISSING for v in variants]
        cutoff = MISSING if row["cutoff_ticks"] is None else str(row["cutoff_ticks"])
        network = MISSING if row["network"] is None else row["network"]
        tests = _significance_cells(row["significance"])
        line = [row["team"], row["layout"], network, cutoff, *cells, *tests, *at_fixed]
        lines.append("| " + " | ".join(line) + " |")
    lines += ["", "Cells: objects gathered, mean +- population std over training runs (runs in brackets), at the "
              f"cutoff (the paper's rule) and at the fixed tick of {fixed} ticks; '{MISSING}': no results. "
              "Network: the Q-network that made the row's runs (`paper`: the paper's; every other one is this "
              "package's, for the CPU: docs/learner.md); runs of different networks are never pooled, a layout gets "
              "a row per network. "
              "Welch p and rank p: two-sided Welch's t-test and Mann-Whitney U test of ours against base on the "
              f"per-run values at the cutoff; '{NOT_APPLICABLE}': the test is not defined (fewer than 2 runs on a "
              "side; Welch: both samples constant; rank: all values equal)."]  # fmt: skip
    return "\n".join(lines) + "\n"


# Variants in a fixed order, so that a method has the same colour in every plot.
_VARIANT_ORDER = tuple(dict.fromkeys(v for spec in TABLES.values() for v in spec["variants"]))


def _variant_key(variant: str) -> tuple[int, str]:
    return (_VARIANT_ORDER.index(variant) if variant in _VARIANT_ORDER else len(_VARIANT_ORDER), variant)


def curve_figure(team: str, layout: str, runs_by_variant: Mapping[str, Sequence[Mapping]], cutoff_ticks: int,
                 fixed_ticks: Sequence[int] = (), network: str | None = None) -> Figure:  # fmt: skip
    """Objects versus ticks of one (team, layout): every run as a thin line (gid "run"), each method's mean as a thick
    one (gid "mean"), the cutoff (gid "cutoff") and each fixed tick (gid "fixed") as vertical lines.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D

    fig = Figure(figsize=(7, 4.5))
    FigureCanvasAgg(fig)  # a figure of its own on the Agg canvas: no pyplot state, nothing to close
    ax = fig.subplots()
    curves = {v: [run_curve(r) for r in runs] for v, runs in runs_by_variant.items() if runs}
    # Every curve edge-padded (a finished run holds its count) to the longest and past both marked ticks, so that
    # each line can be read at the cutoff and at the fixed tick.
    marked = [t // TICK_GRID + 1 for t in (cutoff_ticks, *fixed_ticks)]
    length = max([len(c) for runs in curves.values() for c in runs] + marked)
    x = np.arange(length) * TICK_GRID
    for variant in sorted(curves, key=_variant_key):
        colour = f"C{_variant_key(variant)[0] % 10}"
        stacked = _pad(curves[variant], length)
        for curve in stacked:
            ax.plot(x, curve, color=colour, lw=0.8, alpha=0.45, gid="run")
        ax.plot(x, stacked.mean(axis=0), color=colour, lw=2.4, gid="mean",
                label=f"{variant}: mean of {len(stacked)} run{'s' * (len(stacked) != 1)}")  # fmt: skip
    ax.axvline(cutoff_ticks, color="red", ls="--", lw=1.2, gid="cutoff", label=f"cutoff: {cutoff_ticks} ticks")
    for tick in fixed_ticks:
        ax.axvline(tick, color="black", ls=":", lw=1.2, gid="fixed", label=f"fixed tick: {tick} ticks")
    handles, labels = ax.get_legend_handles_labels()
    handles.append(Line2D([], [], color="gray", lw=0.8, alpha=0.6))  # a key for the thin lines, drawn nowhere
    labels.append("thin lines: one run (seed) each")
    ax.legend(handles, labels, fontsize=8)
    ax.set_xlabel("simulated ticks (1/240 s)")
    ax.set_ylabel("objects gathered (mean over test episodes)")
    ax.set_title(f"{team} in {layout}" + (f" ({network} network)" if network else ""))
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def plot_curves(results: Mapping[str, Sequence[Mapping]], output: Path,
                fixed_ticks: Mapping[tuple[str, str], Sequence[int]] | None = None) -> list[Path]:  # fmt: skip
    """``curves_<team>_<layout>_<network>.png`` per (team, layout, network) with results (see ``curve_figure``);
    ``fixed_ticks`` per (team, layout) defaults to the fixed ticks of the tables it is a row of. Returns the files
    written.
    """
    fixed_ticks = row_fixed_ticks() if fixed_ticks is None else fixed_ticks
    paths = []
    for network, network_results in by_network(results).items():
        cut = cutoffs(network_results)
        groups: dict[tuple[str, str], dict[str, Sequence[Mapping]]] = defaultdict(dict)
        for experiment in sorted(network_results):
            team, layout, variant = split_name(experiment)
            groups[(team, layout)][variant] = network_results[experiment]
        paths += [_save_curves(team, layout, network, runs_by_variant, cut[(team, layout)] * TICK_GRID,
                               fixed_ticks.get((team, layout), ()), output)
                  for (team, layout), runs_by_variant in groups.items()]  # fmt: skip
    return paths


def _save_curves(team: str, layout: str, network: str, runs_by_variant: Mapping[str, Sequence[Mapping]],
                 cutoff_ticks: int, fixed_ticks: Sequence[int], output: Path) -> Path:  # fmt: skip
    fig = curve_figure(team, layout, runs_by_variant, cutoff_ticks, fixed_ticks, network)
    path = Path(output) / f"curves_{team}_{layout}_{network}.png"
    fig.savefig(path, dpi=110)
    return path


def grid_tick(text: str) -> int:
    """An argparse ``type``: a non-negative tick on the 100-tick grid (a cell is read off the grid, not between)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 0 or value % TICK_GRID:
        raise argparse.ArgumentTypeError(f"{value} is not a non-negative multiple of {TICK_GRID} ticks")
    return value


grid_tick.__name__ = "tick"  # argparse names the type in its message


def main(argv: Sequence[str] | None = None) -> int:
    parser = CommandParser(prog="python -m benchmarks.tables", description=__doc__.split("\n\n")[0])
    parser.add_argument("--results", type=Path, default=DEFAULT_RESULTS,
                        help="folder of <experiment>/<network>/seed_*.json")  # fmt: skip
    defaults = ", ".join(f"{ticks} for Table {name}" for name, ticks in FIXED_TICKS.items())
    parser.add_argument("--fixed-cutoff", type=grid_tick, metavar="TICKS",
                        help=f"the tick of the fixed-tick columns of every table (default: {defaults})")  # fmt: skip
    parser.add_argument("--output", type=Path, help="where tables.md and the curves go (default: --results)")
    parser.add_argument("--tables", nargs="+", default=list(TABLES), choices=list(TABLES))
    args = parser.parse_args(argv)
    try:
        results = load_results(args.results)
    except ValueError as exc:
        return refuse(parser.prog, exc)
    output = args.output or args.results
    output.mkdir(parents=True, exist_ok=True)
    text = [f"# Paper tables from {sum(len(r) for r in results.values())} runs of {len(results)} experiments", ""]
    for name in args.tables:
        text.append(to_markdown(build_table(name, results, args.fixed_cutoff)))
    (output / "tables.md").write_text("\n".join(text))
    plots = plot_curves(results, output, row_fixed_ticks(args.fixed_cutoff)) if results else []
    print("\n".join(text))
    print(f"wrote {output / 'tables.md'} and {len(plots)} curve plot(s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
