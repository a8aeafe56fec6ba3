"""Nox sessions: lint, tests, slow tests and the simulator benchmark.

    nox                                   # the default sessions: lint, tests
    nox -s tests -- -k planning           # arguments after -- go to pytest
    nox -s slow
    nox -s bench_env -- --seconds 3       # arguments after -- go to python -m benchmarks.bench_env

Environments are reused when they exist (``reuse_existing_virtualenvs`` below); ``nox -r`` (``--reuse-existing``)
asks for it explicitly and ``nox --no-reuse-existing-virtualenvs`` rebuilds them. Torch is needed by none of
these sessions: sim_env never imports it.
"""

from __future__ import annotations

import nox

nox.options.default_venv_backend = "venv"
nox.options.reuse_existing_virtualenvs = True
nox.options.sessions = ["lint", "tests"]

PYTHON = "3.11"


@nox.session(python=PYTHON)
def tests(session: nox.Session) -> None:
    """The fast test suite (slow tests are deselected by the pytest config)."""
    session.install("-e", ".[test]")
    session.run("pytest", *session.posargs)


@nox.session(python=PYTHON)
def slow(session: nox.Session) -> None:
    """Only the tests marked slow."""
    session.install("-e", ".[test]")
    session.run("pytest", "-m", "slow", *session.posargs, success_codes=[0, 5])  # 5: no test is marked slow yet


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
