"""Behaviour fingerprints of the env: SHA-256 hashes of seeded episodes, to prove a refactoring changed nothing.

Each scenario runs seeded uniformly random actions of the ready agent for a fixed number of env steps (resetting
with the next seed when an episode ends) and hashes, step by step, every observation's bytes, every reward, every
info (keys, numbers, arrays) and the env's tick and decision counters. The scenarios cover every layout, both cameras,
ground-truth observations, every robot type and both tasks, and the paper's observation variants.

    python -m benchmarks.behaviour_hashes                 # compare with the committed hashes (exit 1 on a mismatch)
    python -m benchmarks.behaviour_hashes --write         # record the current behaviour as the expected one
    python -m benchmarks.behaviour_hashes --scenarios NAME ... --steps N

A change that alters behaviour on purpose must say so in its commit and record the new hashes with ``--write``;
``tests/benchmarks/test_behaviour_hashes.py`` checks a subset on every test run.

The hashes are bit-exact, and the env's floating-point results depend on the CPU as well as the libraries' versions:
numba compiles for the host CPU and numpy and OpenCV pick SIMD paths by its features (an AMD EPYC with AVX2 and a
Xeon with AVX-512 give different hashes for the same code). So hashes are recorded per platform (the machine and
the CPU model numba compiles for, ``x86_64-znver3`` say); ``--write`` records or replaces the current platform's and
keeps the others.
"""

from __future__ import annotations

import hashlib
import json
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

import sim_env
from marl_agents.provenance import numerics_platform
from sim_env.cli import CommandParser, bounded_int

EXPECTED = Path(__file__).parent / "results" / "behaviour_hashes.json"
DEFAULT_STEPS = 300
# Bit-identical behaviour holds for the same numerical libraries: the hashes are recorded with their versions.
LIBRARIES = ("numpy", "scipy", "numba", "opencv-python-headless", "pybullet")


def library_versions() -> dict[str, str]:
    """The installed versions of the libraries the env's numbers depend on."""
    from importlib.metadata import PackageNotFoundError, version

    out = {}
    for name in LIBRARIES:
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = "not installed"
    return out


def recorded_for_platform(recorded: Mapping[str, Any], platform: str | None = None) -> Mapping[str, Any] | None:
    """The recording (``versions`` and ``hashes``) of ``platform`` (default: this one), or None if there is none."""
    return recorded.get("platforms", {}).get(platform or numerics_platform())


def version_differences(recorded: Mapping[str, Any]) -> list[str]:
    """``name recorded -> installed`` for each library whose version differs from a platform's recording."""
    now = library_versions()
    return [f"{n} {v} -> {now.get(n)}" for n, v in recorded.get("versions", {}).items() if now.get(n) != v]


@dataclass(frozen=True)
class Scenario:
    """One seeded env configuration (``parallel_env`` keywords) to fingerprint."""

    name: str
    kwargs: Mapping[str, Any] = field(default_factory=dict)
    seed: int = 0


def _scenario(name: str, team: str, layout: str, **extra: Any) -> Scenario:
    return Scenario(name, {"team": team, "layout": layout, **extra})


def _scenarios() -> dict[str, Scenario]:
    out = [_scenario(f"lifting_2_pushing_2-{layout}-ramp", "lifting_2_pushing_2", layout, intention="ramp")
           for layout in sim_env.LAYOUTS.names()]  # fmt: skip
    out += [
        _scenario("lifting_2_throwing_2-large_empty-ramp", "lifting_2_throwing_2", "large_empty", intention="ramp"),
        _scenario("rescue_4-large_empty-ramp", "rescue_4", "large_empty", task="rescue", intention="ramp"),
        _scenario("lifting_4-small_divider-render", "lifting_4", "small_divider", intention="ramp", camera="render"),
        _scenario("pushing_4-small_empty-ground_truth", "pushing_4", "small_empty", partial_observations=False),
        _scenario("lifting_1-small_empty-base", "lifting_1", "small_empty"),
    ]
    out += [Scenario(f"lifting_4-large_doors-{variant}", {"experiment": f"lifting_4-large_doors-{variant}"})
            for variant in ("spatial", "nonspatial", "history", "predicted", "binary", "line", "circle")]  # fmt: skip
    return {s.name: s for s in out}


SCENARIOS = _scenarios()


def _feed(h: Any, value: Any) -> None:
    """Hash a value canonically (dict keys sorted; arrays by dtype, shape and bytes; NaNs as bits, so equal)."""
    if isinstance(value, np.ndarray):
        array = np.ascontiguousarray(value)
        h.update(f"A{array.dtype.str}{array.shape};".encode())
        h.update(array.tobytes())
    elif isinstance(value, Mapping):
        h.update(f"D{len(value)};".encode())
        for key in sorted(value, key=str):
            _feed(h, str(key))
            _feed(h, value[key])
    elif isinstance(value, list | tuple):
        h.update(f"L{len(value)};".encode())
        for item in value:
            _feed(h, item)
    elif isinstance(value, bool | np.bool_):
        h.update(b"T" if value else b"F")
    elif isinstance(value, int | np.integer):
        h.update(f"i{int(value)};".encode())
    elif isinstance(value, float | np.floating):
        h.update(b"f" + np.float64(value).tobytes())
    elif isinstance(value, str):
        h.update(f"s{len(value)};{value}".encode())
    elif value is None:
        h.update(b"N")
    else:
        raise TypeError(f"cannot fingerprint a {type(value)!r}")


def fingerprint(scenario: Scenario, steps: int = DEFAULT_STEPS) -> str:
    """``sha256:<hex>`` of ``steps`` env steps of ``scenario`` under seeded random actions."""
    kwargs = dict(scenario.kwargs)
    experiment = kwargs.pop("experiment", None)
    env = sim_env.parallel_env(experiment, **kwargs)
    rng = np.random.default_rng(scenario.seed)
    h = hashlib.sha256()
    episode = 0
    try:
        observations, infos = env.reset(seed=scenario.seed)
        _feed(h, [observations, infos])
        for _ in range(steps):
            ready = [a for a in env.agents if infos[a]["ready"]]
            actions = {a: int(rng.integers(env.action_space(a).n)) for a in ready}
            observations, rewards, terminations, truncations, infos = env.step(actions)
            _feed(h, [observations, rewards, terminations, truncations, infos])
            if not env.agents:
                episode += 1
                observations, infos = env.reset(seed=scenario.seed + episode)
                _feed(h, [observations, infos])
    finally:
        env.close()
    return f"sha256:{h.hexdigest()}"


def main(argv: Sequence[str] | None = None) -> int:
    parser = CommandParser(prog="python -m benchmarks.behaviour_hashes", description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenarios", nargs="+", choices=sorted(SCENARIOS), default=sorted(SCENARIOS))
    parser.add_argument("--steps", type=bounded_int(1), default=DEFAULT_STEPS, help="env steps per scenario")
    parser.add_argument("--write", action="store_true", help="record the current hashes as the expected ones")
    parser.add_argument("--expected", type=Path, default=EXPECTED)
    args = parser.parse_args(argv)
    recorded = json.loads(args.expected.read_text()) if args.expected.is_file() else {"steps": args.steps}
    platform = numerics_platform()
    mine = recorded_for_platform(recorded, platform)
    if not args.write:
        if mine is None:
            known = ", ".join(sorted(recorded.get("platforms", {}))) or "none"
            print(
                f"{args.expected} holds no hashes for this platform ({platform}; recorded: {known}): the env's "
                "numbers are bit-exact only on one CPU model; record them with --write on a commit whose behaviour "
                "is known",
                file=sys.stderr,
            )
            return 2
        if recorded["steps"] != args.steps:
            steps = recorded["steps"]
            parser.error(f"{args.expected} holds hashes of {steps} steps; run with --steps {steps}")
    elif recorded.get("platforms") and recorded["steps"] != args.steps:
        parser.error(
            f"{args.expected} holds other platforms' hashes of {recorded['steps']} steps; "
            f"record with --steps {recorded['steps']}"
        )
    hashes = dict(mine["hashes"]) if mine else {}
    mismatches = []
    for name in args.scenarios:
        start = time.perf_counter()
        digest = fingerprint(SCENARIOS[name], args.steps)
        verdict = "recorded" if args.write else ("same" if digest == hashes.get(name) else "DIFFERENT")
        if not args.write and digest != hashes.get(name):
            mismatches.append(name)
        print(f"{name}: {digest[:23]}... {verdict} ({time.perf_counter() - start:.1f} s)", flush=True)
        hashes[name] = digest
    if args.write:
        recorded["steps"] = args.steps
        platforms = dict(recorded.get("platforms", {}))
        platforms[platform] = {"versions": library_versions(), "hashes": dict(sorted(hashes.items()))}
        recorded["platforms"] = dict(sorted(platforms.items()))
        args.expected.write_text(json.dumps(recorded, indent=2) + "\n")
        print(f"wrote {platform}'s hashes to {args.expected}")
        return 0
    if mismatches:
        print(f"behaviour changed in {len(mismatches)} scenario(s): {', '.join(mismatches)}", file=sys.stderr)
        differences = version_differences(mine)
        if differences:
            print(f"(the hashes were recorded with other library versions: {'; '.join(differences)})", file=sys.stderr)
        return 1
    print(f"all {len(args.scenarios)} scenarios behave as recorded for {platform}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
