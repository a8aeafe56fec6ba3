"""Where the paper suite keeps a run and its result, per experiment, network and seed (no heavy imports).

``<runs-root>/<experiment>/<network>/seed_<s>`` holds a run, ``<results>/<experiment>/<network>/seed_<s>.json`` its
result: a run of one network never resumes, or stands in for, a run of another.
"""

from __future__ import annotations

from pathlib import Path


def run_folder(runs_root: Path, experiment: str, network: str, seed: int) -> Path:
    return Path(runs_root) / experiment / network / f"seed_{seed}"


def result_path(results_root: Path, experiment: str, network: str, seed: int) -> Path:
    return Path(results_root) / experiment / network / f"seed_{seed}.json"


def refuse_old_layout(results_root: Path) -> None:
    """Raise ValueError if ``results_root`` holds results in the layout before they were kept per network
    (``<experiment>/seed_<s>.json``): read as missing, their runs would be trained again, hours each."""
    old = sorted(Path(results_root).glob("*/seed_*.json"))
    if old:
        raise ValueError(f"{old[0]} (and {len(old) - 1} more) are in the old layout: move each "
                         "<experiment>/seed_<s>.json to <experiment>/<network>/seed_<s>.json")  # fmt: skip
