"""Intentions over a real radio: trained policies evaluated under a grid of drop rates and ranges.

    python -m benchmarks.communication RUN [RUN ...] [--drops 0 0.25 0.5 0.75 1] [--ranges inf 2 1 0.5]
        [--radio '{latency: 24}'] [--episodes 20] [--cutoff TICKS] [--output benchmarks/results/communication]
    python -m benchmarks.communication --redraw STUDY/communication.json   # the table and figure again, no episodes

Every run folder (``marl-train``'s) is evaluated with the paper's protocol (``marl_agents.evaluate``: seeded test
episodes, epsilon 0.01) once per point of the grid drops x ranges (a drop rate of 1 delivers nothing at any range:
its points share one evaluation). The radio of a point (docs/communication.md) is the run's own (a run trained under
a noisy channel keeps its latency, rebroadcasts, ...) with the point's ``drop`` and ``range``, and the ``--radio``
fields on top; ``inf`` is no range limit.

Runs of the same experiment trained under the same radio are one method (their seeds pooled, mean +- population
std over runs). The cutoff of a team and layout follows the paper's rule with every method's grid points as the
methods: the earliest tick at which the fastest of them has essentially finished (its mean curve first exceeds its
final value minus 0.5); ``--cutoff TICKS`` fixes it. A predicted-intention run acts on its own predicted map, so the
radio reaches it only through its history map, if it has one. A run whose observations hold no intention input at
all (the paper's ``base`` variant) cannot hear the radio: it is evaluated once, and is the figure's flat reference
line (one table row, "any" radio).

Writes ``communication.json`` (every point of every run: the radio, the summary, the objects at the cutoff, the
messages received and lost, the episodes), ``communication.md`` (the table) and ``communication.png`` (objects at the
cutoff against the drop rate, one line per range, and against the range, one line per drop rate).
"""

from __future__ import annotations

import json
import math
import sys
from collections import defaultdict
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from benchmarks.tables import experiment_curve, finish_index, values_at
from marl_agents.checkpoint import CheckpointError
from marl_agents.config import ConfigError, TrainConfig
from marl_agents.evaluate import TICK_GRID, load_policy, run_episodes, summarize
from sim_env import env_config
from sim_env.cli import CommandParser, bounded_int, refuse
from sim_env.errors import SimEnvError
from sim_env.intention.communication import make_communication
from sim_env.observation.observer import intention_inputs

DEFAULT_OUTPUT = Path("benchmarks/results/communication")
DEFAULT_DROPS = (0.0, 0.25, 0.5, 0.75, 1.0)
DEFAULT_RANGES = (math.inf, 2.0, 1.0, 0.5)


def point_radio(config: TrainConfig, drop: float, range_m: float, extra: Mapping[str, Any]) -> dict[str, Any]:
    """The radio of one grid point for a run: its training radio's fields, then drop and range, then ``extra``."""
    trained = make_communication(config.env.get("communication"))
    fields = trained.to_dict() if trained is not None else {}
    fields.update(drop=float(drop), range=None if math.isinf(range_m) else float(range_m))
    fields.update(extra)
    return make_communication(fields).to_dict()  # validated: a bad --radio field is named here


def delivery_key(radio: Mapping[str, Any]) -> dict[str, Any]:
    """``radio`` with what cannot change a delivery left out: a radio that loses every message (bernoulli drop 1)
    delivers nothing at any range or line of sight, so those points are one evaluation (the same episodes, since the
    radio's random stream feeds nothing else)."""
    if radio.get("drop_model") == "bernoulli" and radio.get("drop") == 1.0:
        return {**radio, "range": None, "line_of_sight": False}
    return dict(radio)


def hears_the_radio(config: TrainConfig) -> bool:
    """Whether a run's observations hold any intention input (an intention map, its baseline channels, a history
    map), the only way a broadcast reaches a policy."""
    return bool(intention_inputs(env_config(config.experiment, **config.env)).names())


def team_layout(experiment: str) -> str:
    """``lifting_4-small_empty`` of ``lifting_4-small_empty-ours``: what the paper's cutoff is shared over."""
    return experiment.rsplit("-", 1)[0]


def method_label(config: TrainConfig) -> str:
    """The experiment, and the radio it was trained under when that was not the paper's perfect channel."""
    trained = make_communication(config.env.get("communication"))
    if trained is None:
        return config.experiment
    changed = {k: v for k, v in trained.to_dict().items() if v != getattr(type(trained)(), k)}
    fields = ", ".join(f"{k}={v}" for k, v in changed.items()) or "perfect radio"
    return f"{config.experiment} (trained: {fields})"


def evaluate_grid(run_dirs: Sequence[Path], drops: Sequence[float], ranges: Sequence[float],
                  extra: Mapping[str, Any], episodes: int | None, seed: int = 0,
                  progress: bool = True) -> list[dict[str, Any]]:  # fmt: skip
    """Every run under every (drop, range): one record per run and point, with its test episodes. A run that cannot
    hear the radio (``hears_the_radio``) is evaluated once, under its own config: one record, drop and range None."""
    points = []
    for run_dir in run_dirs:
        config, policy, path = load_policy(Path(run_dir))
        label = method_label(config)
        n = episodes if episodes is not None else config.eval_episodes
        if not hears_the_radio(config):
            records = run_episodes(config, policy, n, seed, progress=progress)
            points.append({"run": str(run_dir), "policy": str(path), "experiment": config.experiment,
                           "method": label, "hears_radio": False, "drop": None, "range": None, "radio": None,
                           "messages_received": 0, "messages_lost": 0, "summary": summarize(records),
                           "episodes": records})  # fmt: skip
            continue
        evaluated: dict[str, list] = {}  # one evaluation per radio that delivers differently
        for drop in drops:
            for range_m in ranges:
                radio = point_radio(config, drop, range_m, extra)
                key = json.dumps(delivery_key(radio), sort_keys=True)
                if key not in evaluated:
                    point_config = config.replace(env={**config.env, "communication": radio})
                    evaluated[key] = run_episodes(point_config, policy, n, seed, progress=progress)
                records = evaluated[key]
                received = sum(r.get("messages_received", 0) for r in records)
                lost = sum(r.get("messages_lost", 0) for r in records)
                points.append({"run": str(run_dir), "policy": str(path), "experiment": config.experiment,
                               "method": label, "hears_radio": True, "drop": float(drop), "range": float(range_m),
                               "radio": radio,
                               "messages_received": received, "messages_lost": lost,
                               "summary": summarize(records), "episodes": records})  # fmt: skip
    return points


def _as_runs(points: Sequence[Mapping]) -> list[dict]:
    """Points in the shape ``benchmarks.tables`` reads runs in."""
    return [{"evaluation": {"episodes": p["episodes"]}} for p in points]


def grid_cells(points: Sequence[Mapping]) -> dict[tuple[str, float | None, float | None], list[Mapping]]:
    """(method, drop, range) -> that cell's points (one per run; drop and range None for a run deaf to the radio)."""
    cells: dict[tuple[str, float | None, float | None], list[Mapping]] = defaultdict(list)
    for p in points:
        cells[(p["method"], p["drop"], p["range"])].append(p)
    return dict(cells)


def cutoffs(points: Sequence[Mapping], fixed: int | None = None) -> dict[str, int]:
    """Per team and layout (``team_layout``): the cutoff in ticks (the paper's rule over the cells of every method
    there, or ``fixed``)."""
    out: dict[str, int] = {}
    for cell in grid_cells(points).values():
        key = team_layout(cell[0]["experiment"])
        ticks = fixed if fixed is not None else finish_index(experiment_curve(_as_runs(cell))) * TICK_GRID
        out[key] = min(ticks, out.get(key, ticks))
    return out


def add_cutoff_values(points: list[dict], cut: Mapping[str, int]) -> None:
    """In place: each point's objects at its team and layout's cutoff (its episodes' mean curve there,
    edge-padded)."""
    for p in points:
        ticks = cut[team_layout(p["experiment"])]
        p["cutoff_ticks"] = ticks
        p["objects_at_cutoff"] = float(values_at(_as_runs([p]), ticks // TICK_GRID)[0])


def table_rows(points: Sequence[Mapping]) -> list[dict[str, Any]]:
    """One row per (method, drop, range): objects at the cutoff over runs, and the share of messages delivered."""
    rows = []

    def order(item: tuple) -> tuple:  # by method, drop, then the longest range first; a deaf method's one row
        method, drop, range_m = item[0]
        return (method, -1.0 if drop is None else drop, 0.0 if range_m is None else -range_m)

    for (method, drop, range_m), cell in sorted(grid_cells(points).items(), key=order):
        values = np.array([p["objects_at_cutoff"] for p in cell])
        received = sum(p["messages_received"] for p in cell)
        sent = received + sum(p["messages_lost"] for p in cell)
        rows.append({"method": method, "drop": drop, "range": range_m, "cutoff_ticks": cell[0]["cutoff_ticks"],
                     "objects_mean": float(values.mean()), "objects_std": float(values.std()), "runs": len(cell),
                     "delivered": received / sent if sent else None})  # fmt: skip
    return rows


def _range_text(range_m: float | None) -> str:
    if range_m is None:
        return "any"
    return "unlimited" if math.isinf(range_m) else f"{range_m:g} m"


def _drop_text(drop: float | None) -> str:
    return "any" if drop is None else f"{drop:g}"


def markdown(rows: Sequence[Mapping]) -> str:
    lines = ["| method | drop | range | cutoff (ticks) | objects at the cutoff | runs | messages delivered |",
             "|---|---|---|---|---|---|---|"]  # fmt: skip
    for r in rows:
        delivered = "-" if r["delivered"] is None else f"{100 * r['delivered']:.1f} %"
        lines.append(f"| {r['method']} | {_drop_text(r['drop'])} | {_range_text(r['range'])} | {r['cutoff_ticks']} | "
                     f"{r['objects_mean']:.2f} +- {r['objects_std']:.2f} | {r['runs']} | {delivered} |")  # fmt: skip
    return "\n".join(lines) + "\n"


def plot(rows: Sequence[Mapping], path: Path) -> None:
    """Objects at the cutoff against the drop rate (a line per method and range) and against the range (a line per
    method and drop rate; the unlimited range on the right). A method deaf to the radio is a flat dashed line with
    its std as a band."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    deaf = [r for r in rows if r["drop"] is None]
    rows = [r for r in rows if r["drop"] is not None]
    ranges = sorted({r["range"] for r in rows}, reverse=True)
    position = {value: k for k, value in enumerate(sorted(ranges))}  # the ranges evenly spaced, unlimited last
    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4.2), sharey=True)
    drops = sorted({r["drop"] for r in rows}) or [0.0, 1.0]
    spans = ((left, (min(drops), max(drops))), (right, (-0.25, len(position) - 0.75)))  # across every range
    for k, r in enumerate(deaf):
        colour = f"C{(k + 5) % 10}"
        for ax, (lo, hi) in spans:
            mean, std = r["objects_mean"], r["objects_std"]
            ax.plot(
                [lo, hi], [mean, mean], ls="--", color=colour, label=f"{r['method']} (no intention input: any radio)"
            )
            ax.fill_between([lo, hi], mean - std, mean + std, color=colour, alpha=0.15, lw=0)
    lines: dict[tuple[str, str, float], list[Mapping]] = defaultdict(list)
    for r in rows:
        lines[(r["method"], "range", r["range"])].append(r)
        lines[(r["method"], "drop", r["drop"])].append(r)
    for (method, kind, value), line in sorted(lines.items(), key=lambda kv: (kv[0][0], kv[0][1], -kv[0][2])):
        if kind == "range":
            line = sorted(line, key=lambda r: r["drop"])
            x, ax, label = [r["drop"] for r in line], left, f"{method}, range {_range_text(value)}"
        else:
            line = sorted(line, key=lambda r: position[r["range"]])
            x, ax, label = [position[r["range"]] for r in line], right, f"{method}, drop {value:g}"
        ax.errorbar(x, [r["objects_mean"] for r in line], yerr=[r["objects_std"] for r in line], marker="o",
                    capsize=3, label=label)  # fmt: skip
    left.set_xlabel("message drop probability")
    left.set_ylabel("objects at the cutoff (mean +- std over runs)")
    right.set_xlabel("radio range")
    right.set_xticks(range(len(position)), [_range_text(v) for v in sorted(ranges)])
    for ax in (left, right):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle("Intentions over a lossy, short-range radio")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def run_study(run_dirs: Sequence[Path], drops: Sequence[float], ranges: Sequence[float], output: Path,
              extra: Mapping[str, Any] | None = None, episodes: int | None = None, cutoff: int | None = None,
              seed: int = 0, progress: bool = True) -> dict[str, Any]:  # fmt: skip
    """Evaluate, then write ``communication.json``, ``communication.md`` and ``communication.png`` in ``output``."""
    points = evaluate_grid(run_dirs, drops, ranges, dict(extra or {}), episodes, seed, progress)
    cut = cutoffs(points, cutoff)
    add_cutoff_values(points, cut)
    rows = table_rows(points)
    output.mkdir(parents=True, exist_ok=True)
    result = {"drops": list(map(float, drops)), "ranges": list(map(float, ranges)), "radio": dict(extra or {}),
              "cutoffs": cut, "rows": rows, "points": points}  # fmt: skip
    (output / "communication.json").write_text(json.dumps(json_safe(result)))
    (output / "communication.md").write_text(markdown(rows))
    plot(rows, output / "communication.png")
    return result


def rows_from_json(result: Mapping[str, Any]) -> list[dict[str, Any]]:
    """A written study's table rows, with the unlimited range (None in JSON) back as infinity; a row without a drop
    is a method deaf to the radio, whose range stays None."""
    return [{**r, "range": math.inf if r["range"] is None and r["drop"] is not None else r["range"]}
            for r in result["rows"]]  # fmt: skip


def redraw(path: Path) -> list[dict[str, Any]]:
    """Write ``communication.md`` and ``communication.png`` again beside a study's ``communication.json``."""
    try:
        rows = rows_from_json(json.loads(Path(path).read_text()))
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ConfigError(f"--redraw {path}: not a communication.json this tool wrote ({exc})") from exc
    (Path(path).parent / "communication.md").write_text(markdown(rows))
    plot(rows, Path(path).parent / "communication.png")
    return rows


def json_safe(value: Any) -> Any:
    """``value`` with every infinite float (an unlimited range) as None: JSON has no infinity."""
    if isinstance(value, float) and math.isinf(value):
        return None
    if isinstance(value, Mapping):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_safe(v) for v in value]
    return value


def _probability(text: str) -> float:
    value = float(text)
    if not 0.0 <= value <= 1.0:
        raise ValueError(text)
    return value


def _range(text: str) -> float:
    value = float(text)
    if not value >= 0:
        raise ValueError(text)
    return value


def parse_radio(text: str | None) -> dict[str, Any]:
    """``"{latency: 24, line_of_sight: true}"`` (a YAML mapping) to communication fields, checked by name."""
    if not text:
        return {}
    try:
        fields = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(f"--radio {text!r} is not valid YAML") from exc
    if not isinstance(fields, dict):
        raise ConfigError(f"--radio {text!r} is not a mapping of communication fields, e.g. '{{latency: 24}}'")
    for key in ("drop", "range"):
        if key in fields:
            raise ConfigError(f"--radio {key}: ... is the grid's; use --{key}s")
    make_communication(fields)  # an unknown field or bad value is named here, before anything is evaluated
    return fields


def main(argv: Sequence[str] | None = None) -> int:
    parser = CommandParser(prog="python -m benchmarks.communication", description=__doc__.split("\n\n")[0])
    parser.add_argument("runs", nargs="*", type=Path, help="run folders written by marl-train")
    parser.add_argument("--redraw", type=Path, metavar="JSON", help="a study's communication.json: write its table "
                        "and figure again beside it (this commit's plotting code), evaluating nothing")  # fmt: skip
    parser.add_argument("--drops", nargs="+", type=_probability, default=list(DEFAULT_DROPS),
                        help="message drop probabilities (default: %(default)s)")  # fmt: skip
    parser.add_argument("--ranges", nargs="+", type=_range, default=list(DEFAULT_RANGES),
                        help="radio ranges in metres, inf for unlimited (default: %(default)s)")  # fmt: skip
    parser.add_argument("--radio", metavar="YAML", help="other communication fields for every point, a YAML mapping "
                        "(docs/communication.md), e.g. '{latency: 24, line_of_sight: true}'")  # fmt: skip
    parser.add_argument("--episodes", type=bounded_int(1), help="test episodes per point (default: the run's, 20)")
    parser.add_argument("--cutoff", type=bounded_int(0), help="the cutoff in ticks (default: the paper's rule)")
    parser.add_argument("--seed", type=bounded_int(0), default=0, help="first test seed offset (default 0)")
    parser.add_argument("--output", type=Path, default=DEFAULT_OUTPUT, help="where to write (default: %(default)s)")
    parser.add_argument("--no-progress", action="store_true")
    args = parser.parse_args(argv)
    if args.redraw is not None:
        if args.runs:
            parser.error("--redraw draws a written study; give no run folders with it")
        try:
            rows = redraw(args.redraw)
        except ConfigError as exc:
            return refuse(parser.prog, exc)
        print(markdown(rows), end="")
        print(f"wrote {args.redraw.parent / 'communication.md'} and communication.png")
        return 0
    if not args.runs:
        parser.error("give run folders to evaluate, or --redraw JSON")
    try:
        extra = parse_radio(args.radio)
        result = run_study(args.runs, args.drops, args.ranges, args.output, extra, args.episodes, args.cutoff,
                           args.seed, progress=not args.no_progress)  # fmt: skip
    except (ConfigError, CheckpointError, SimEnvError) as exc:
        return refuse(parser.prog, exc)
    print(markdown(result["rows"]), end="")
    print(f"wrote {args.output / 'communication.json'}, communication.md and communication.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
