"""The package structure holds: no import circle in sim_env (type-only imports included), and marl_agents
reaches the env through its public modules only."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
# What a learner may import of the env: the package itself and its documented public modules.
PUBLIC_ENV_MODULES = (
    "sim_env",
    "sim_env.cli",
    "sim_env.errors",
    "sim_env.infos",
    "sim_env.integrations",
    "sim_env.registry",
    "sim_env.rendering",  # the pictures (scene, labelled observation channels) of the API page, shown by marl-inspect
)


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports_of(package: str) -> dict[str, set[str]]:
    """Every module of ``package`` -> the modules of ``package`` it imports (anywhere in the file)."""
    graph: dict[str, set[str]] = {}
    for path in sorted((ROOT / package).rglob("*.py")):
        name = module_name(path)
        targets = graph.setdefault(name, set())
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                targets.add(node.module)
            elif isinstance(node, ast.Import):
                targets.update(alias.name for alias in node.names)
    return graph


def cycles(graph: dict[str, set[str]], package: str) -> list[list[str]]:
    """Strongly connected components of more than one module (a package importing its own submodules excepted)."""
    edges = {a: {b for b in bs if b in graph and b != a and b != package} for a, bs in graph.items()}
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    found = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in edges[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return found


def test_sim_env_has_no_import_circle():
    assert cycles(imports_of("sim_env"), "sim_env") == []


def test_the_circle_check_finds_a_circle():
    graph = {"p.a": {"p.b"}, "p.b": {"p.c"}, "p.c": {"p.a"}, "p.d": {"p.a"}}
    assert cycles(graph, "p") == [["p.a", "p.b", "p.c"]]


@pytest.mark.parametrize("package", ["marl_agents", "recipes"])
def test_the_learner_uses_the_env_through_its_public_modules(package):
    reached = {target for targets in imports_of(package).values() for target in targets
               if target == "sim_env" or target.startswith("sim_env.")}  # fmt: skip
    private = sorted(t for t in reached if not any(t == m or t.startswith(m + ".") for m in PUBLIC_ENV_MODULES))
    assert private == []


def test_nothing_but_the_inspector_imports_the_inspector_or_its_web_stack():
    # marl_agents.inspector sits at the package's edge: training, evaluation and marl-enjoy run without its extra.
    edge = ("marl_agents.inspector", "starlette", "uvicorn", "selenium")
    graph = {**imports_of("sim_env"), **imports_of("marl_agents"), **imports_of("recipes")}
    found = sorted(f"{module} imports {target}" for module, targets in graph.items() for target in targets
                   if not module.startswith("marl_agents.inspector")
                   and any(target == e or target.startswith(e + ".") for e in edge))  # fmt: skip
    assert found == []
    assert "marl_agents.inspector.app" in graph and "starlette" in " ".join(graph["marl_agents.inspector.app"])


def test_the_env_core_never_imports_the_real_robot_edge():
    """``sim_real`` (markers, drivers, the mirror) sits at the edge: no module of sim_env or marl_agents imports it."""
    for package in ("sim_env", "marl_agents"):
        reached = sorted({f"{module} -> {target}" for module, targets in imports_of(package).items()
                          for target in targets if target == "sim_real" or target.startswith("sim_real.")})  # fmt: skip
        assert reached == [], reached
