"""Nox sessions: lint, tests, slow tests and the simulator benchmark.

    nox                                   # the default sessions: lint, tests
    nox -s tests -- -k planning           # arguments after -- go to pytest
    nox -s slow
    nox -s bench_env -- --seconds 3       # arguments after -- go to python -m benchmarks.bench_env
    nox -s bench_learner                  # learner updates/s, replay memory, training decisions/s
    nox -s bench_numerics                 # what numerics=portable costs against native
    nox -s behaviour                      # the env's seeded behaviour against the recorded hashes (-- --write)
    nox -s lower_bounds                   # the fast tests on the oldest admitted dependency versions
    nox -s inspector                      # marl-inspect's tests, in headless Chromium too (installed when missing)

Environments are reused when they exist (``reuse_existing_virtualenvs`` below); ``nox -r`` (``--reuse-existing``)
asks for it explicitly and ``nox --no-reuse-existing-virtualenvs`` rebuilds them. Sessions that need torch install
``TORCH`` first: the CPU build this project's machines keep on disk (a plain resolve would fetch a multi-GB CUDA
build); the package's own range admits it, so nothing more is downloaded.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import nox

nox.options.default_venv_backend = "venv"
nox.options.reuse_existing_virtualenvs = True
nox.options.sessions = ["lint", "tests"]

PYTHON = "3.11"
TORCH = "torch==2.13.0"


def _install_with_torch(session: nox.Session, target: str) -> None:
    session.install(TORCH)
    session.install("-e", target)


@nox.session(python=PYTHON)
def tests(session: nox.Session) -> None:
    """The fast test suite (slow tests are deselected by the pytest config)."""
    _install_with_torch(session, ".[test]")
    session.run("pytest", *session.posargs)


@nox.session(python=PYTHON)
def slow(session: nox.Session) -> None:
    """Only the tests marked slow; most of their time is the two learning tests on two CPU cores: rescue about 11
    minutes, the bootstrapping test on lifting_1 about 35 (two 9000-decision trainings)."""
    _install_with_torch(session, ".[test]")
    session.run("pytest", "-m", "slow", *session.posargs)


# The oldest versions pyproject.toml admits with the torchrl extra (torch aside: only the CPU build on disk installs
# here). Without that extra the env admits Gymnasium 1.0 and the learner TorchRL 0.10: the same tests passed on
# those too (docs/installation.md says which).
LOWEST = ("numpy==1.24.4", "scipy==1.11.4", "numba==0.60.0", "opencv-python-headless==4.8.1.78", "pybullet==3.2.6",
          "gymnasium==1.1.1", "pettingzoo==1.24.3", "torchrl==0.11.1", "tensordict==0.11.0", "matplotlib==3.7.5",
          "contourpy<1.3", "scikit-image==0.22.0", "supersuit==3.11.0")  # fmt: skip


@nox.session(python=PYTHON)
def inspector(session: nox.Session) -> None:
    """marl-inspect's handler and browser tests. The browser test drives Debian's chromium and chromium-driver,
    installed here with apt when missing (as .ci/run does); ``MARL_INSPECT_SCREENSHOT=docs/screenshots/inspector.png``
    refreshes the documentation's screenshot."""
    if not (shutil.which("chromium") and shutil.which("chromedriver")):
        session.run("apt-get", "update", "-qq", external=True)
        session.run("apt-get", "install", "-y", "-qq", "chromium", "chromium-driver", external=True,
                    env={"DEBIAN_FRONTEND": "noninteractive"})  # fmt: skip
    _install_with_torch(session, ".[test]")
    session.run("pytest", "tests/marl_agents/test_inspector.py", "tests/marl_agents/test_inspector_browser.py",
                *session.posargs)  # fmt: skip


@nox.session(python=PYTHON)
def lower_bounds(session: nox.Session) -> None:
    """The fast tests on the oldest admitted versions of the env's and learner's dependencies (not RLlib: its pin
    of Gymnasium 1.2.2 excludes 1.0). Behaviour hashes are skipped: they hold for the library versions they were
    recorded with."""
    session.install(TORCH)
    constraints = Path(session.create_tmp()) / "lowest.txt"
    constraints.write_text("\n".join(LOWEST) + "\n")
    session.install("-c", str(constraints), *LOWEST, "pytest>=8", "pytest-xdist>=3.5")
    session.install("-c", str(constraints), "-e", ".[agents,viz,docs,torchrl,supersuit]")
    session.run("pytest", "-k", "not behaviour_is_as_recorded", *session.posargs)


# BenchMARL 1.5.2 pins torchrl<0.12 and needs torchvision: its own venv, with the torch / torchvision pair that lies on
# this machine's disk (a CUDA build that runs on CPUs; about 5.5 GB).
BENCHMARL_TORCH = ("torch==2.14.1", "torchvision==0.29.1")


@nox.session(python=PYTHON)
def benchmarl(session: nox.Session) -> None:
    """The BenchMARL task and the action-mask wrapper's tests, and a short BenchMARL IQL run that must learn, in a venv
    of their own (torchrl 0.11, BenchMARL 1.5)."""
    session.install(*BENCHMARL_TORCH)
    session.install("-e", ".[benchmarl]", "pytest>=8", "pytest-xdist>=3.5")
    session.run(
        "pytest",
        "tests/integrations/test_benchmarl.py",
        "tests/integrations/test_action_mask.py",
        *session.posargs,
        env={"OMP_NUM_THREADS": "1"},
    )


@nox.session(python=PYTHON)
def lint(session: nox.Session) -> None:
    """Ruff lint and format check (config in pyproject.toml)."""
    session.install("ruff")
    session.run("ruff", "check", ".")
    session.run("ruff", "format", "--check", ".")


@nox.session(python=PYTHON)
def bench_env(session: nox.Session) -> None:
    """Simulator throughput against the reference (benchmarks/results/bench_env.json)."""
    session.install("-e", ".")
    session.run("python", "-m", "benchmarks.bench_env", *(session.posargs or ["--seconds", "20"]))


@nox.session(python=PYTHON)
def behaviour(session: nox.Session) -> None:
    """Seeded episodes of every layout, camera and robot type against benchmarks/results/behaviour_hashes.json."""
    session.install("-e", ".")
    session.run("python", "-m", "benchmarks.behaviour_hashes", *session.posargs)


@nox.session(python=PYTHON)
def bench_paths(session: nox.Session) -> None:
    """Shortest-path distance images: the planner's grid search against scipy and scikit-image."""
    session.install("-e", ".", "scikit-image>=0.22,<0.27")
    session.run("python", "-m", "benchmarks.bench_paths", *session.posargs)


@nox.session(python=PYTHON)
def bench_learner(session: nox.Session) -> None:
    """Learner throughput and replay memory (benchmarks/results/bench_learner.json); ``-- --ray-workers`` also
    times env workers as Ray actors."""
    _install_with_torch(session, ".[agents,cluster]")
    session.run("python", "-m", "benchmarks.bench_learner", *session.posargs)


@nox.session(python=PYTHON)
def bench_numerics(session: nox.Session) -> None:
    """What numerics=portable costs: env decisions and updates per second against native
    (benchmarks/results/bench_numerics.json)."""
    _install_with_torch(session, ".[agents]")
    session.run("python", "-m", "benchmarks.bench_numerics", *session.posargs)


@nox.session(python=PYTHON)
def bench_campaign(session: nox.Session) -> None:
    """What one campaign run costs (smooth_ego, one thread, portable): decisions/s and core-hours a full-budget run,
    ``-- --baseline-commit REV`` beside an older commit (benchmarks/results/bench_campaign.json)."""
    _install_with_torch(session, ".[agents]")
    session.run("python", "-m", "benchmarks.bench_campaign", *session.posargs)


@nox.session(python=PYTHON)
def paper(session: nox.Session) -> None:
    """Train and evaluate paper experiments (not run by default): nox -s paper -- --preset rescue --seeds 3
    (add ``--backend ray [--address auto]`` to run each (experiment, seed) as a Ray task)."""
    _install_with_torch(session, ".[agents,cluster]")
    session.run("python", "-m", "benchmarks.paper", *session.posargs)


@nox.session(python=PYTHON)
def tables(session: nox.Session) -> None:
    """The paper's tables and curves from benchmarks/results/paper (nox -s tables -- --fixed-cutoff TICKS to override
    each table's fixed tick)."""
    _install_with_torch(session, ".[agents]")
    session.run("python", "-m", "benchmarks.tables", *session.posargs)


@nox.session(python=PYTHON)
def docs(session: nox.Session) -> None:
    """The documentation site, warnings as errors, with the package's own pictures (written to site/)."""
    session.install("-e", ".[docs]")
    session.run("python", "docs/gen_images.py")
    session.run("mkdocs", "build", "--strict", env={"NO_MKDOCS_2_WARNING": "1"})


@nox.session(python=PYTHON)
def bench(session: nox.Session) -> None:
    """Every throughput benchmark, one summary (benchmarks/results/summary.json and summary.md)."""
    _install_with_torch(session, ".[agents]")
    session.run("python", "-m", "benchmarks.summary", *session.posargs)
