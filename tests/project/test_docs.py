"""The documentation builds with warnings as errors, and every command it prints is a real, valid command."""

from __future__ import annotations

import ast
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

import sim_env
from marl_agents.config import parse_overrides

ROOT = Path(__file__).resolve().parents[2]
PAGES = [*sorted((ROOT / "docs").rglob("*.md")), ROOT / "README.md"]
ENTRY_POINTS = {"marl-train": "marl_agents.train", "marl-eval": "marl_agents.evaluate",
                "marl-enjoy": "marl_agents.enjoy", "marl-demo": "marl_agents.demo",
                "marl-inspect": "marl_agents.inspector.server"}  # fmt: skip
SKIPPED = ("pip", "pytest", "ruff", "cd", "git", "bash")  # bash: the scripts have tests of their own


def _commands() -> list[tuple[str, str]]:
    out = []
    for page in PAGES:
        for block in re.findall(r"```bash\n(.*?)```", page.read_text(), flags=re.S):
            text = block.replace("\\\n", " ")
            for line in text.splitlines():
                line = line.split(" #")[0].strip()
                if line and not line.startswith("#"):
                    for part in line.split("&&"):
                        out.append((page.name, part.strip()))
    return out


def _nox_sessions() -> set[str]:
    tree = ast.parse((ROOT / "noxfile.py").read_text())
    return {node.name for node in tree.body if isinstance(node, ast.FunctionDef) and node.decorator_list}


def _help(target: list[str]) -> str:
    env = dict(os.environ)
    result = subprocess.run([sys.executable, *target, "--help"], cwd=ROOT, capture_output=True, text=True,
                            timeout=120, env=env, check=False)  # fmt: skip
    assert result.returncode == 0, result.stderr
    return result.stdout


COMMANDS = _commands()


def test_docs_print_commands():
    assert len(COMMANDS) > 15


@pytest.mark.parametrize(("page", "command"), COMMANDS, ids=[f"{p}:{c[:40]}" for p, c in COMMANDS])
def test_documented_command_is_valid(page, command):
    words = shlex.split(command.replace("<run>", "RUN"))
    if words[:3] == ["python", "-m", "marl_agents.numerics"] and len(words) > 3:
        words = words[3:]  # a command run under portable numerics: check the command itself
    program = words[0]
    if program in SKIPPED or words[:3] == ["python", "-m", "pytest"]:
        return
    if program == "nox":
        sessions = [words[i + 1] for i, w in enumerate(words) if w == "-s"]
        assert set(sessions) <= _nox_sessions(), f"{page}: unknown nox session in {command!r}"
        return
    if program in ENTRY_POINTS:
        target, args = ["-m", ENTRY_POINTS[program]], words[1:]
    elif words[:2] == ["python", "-m"]:
        target, args = ["-m", words[2]], words[3:]
    elif program == "python" and words[1].endswith(".py"):
        target, args = [words[1]], words[2:]
    else:
        pytest.fail(f"{page}: no check knows the command {command!r}")
    help_text = _help(target)
    for flag in (w.split("=")[0] for w in args if w.startswith("--")):
        assert flag in help_text, f"{page}: {command!r} uses {flag}, which {target} does not accept"
    overrides = [w for w in args if "=" in w and not w.startswith("-")]
    parse_overrides(overrides)  # every documented key=value is a real config key
    names = [w for w in args if w.count("-") == 2 and "_" in w and not w.startswith("-") and "/" not in w]  # no paths
    assert set(names) <= set(sim_env.experiments()), f"{page}: unknown experiment in {command!r}"


def test_site_builds_strictly_with_the_package_s_own_pictures(tmp_path):
    env = dict(os.environ, NO_MKDOCS_2_WARNING="1", MPLBACKEND="Agg")
    images = subprocess.run([sys.executable, "docs/gen_images.py"], cwd=ROOT, capture_output=True, text=True,
                            timeout=600, env=env, check=False)  # fmt: skip
    assert images.returncode == 0, images.stderr
    build = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path / "site")],
                           cwd=ROOT, capture_output=True, text=True, timeout=600, env=env, check=False)  # fmt: skip
    assert build.returncode == 0, build.stdout + build.stderr
    assert "Action Space" in (tmp_path / "site" / "envs" / "foraging" / "index.html").read_text()
    assert (tmp_path / "site" / "images" / "layout_large_rooms.png").is_file()


BEHAVIOUR = ROOT / "docs" / "behaviour.md"
POINTER = re.compile(r"behaviour\.md#([\w-]+)")
SCANNED_DIRS = ("sim_env", "marl_agents", "benchmarks", "tests", "docs", "recipes")
SCANNED_FILES = ("README.md", "mkdocs.yml", "noxfile.py", "pyproject.toml")
TEXT_SUFFIXES = {".py", ".md", ".yml", ".yaml", ".toml", ".txt", ".cfg", ".sh", ".json"}
# A private document that the repository must not cite; the strings are built in pieces so this file does not match.
PRIVATE_MENTIONS = ("reference" + "-implementation", "reference " + "\N{SECTION SIGN}", "ref. " + "\N{SECTION SIGN}")


def _repository_texts() -> list[tuple[Path, str]]:
    paths = [p for d in SCANNED_DIRS for p in sorted((ROOT / d).rglob("*"))] + [ROOT / f for f in SCANNED_FILES]
    return [(p, p.read_text(errors="replace")) for p in paths
            if p.is_file() and p.suffix in TEXT_SUFFIXES and "__pycache__" not in p.parts]  # fmt: skip


def _behaviour_anchors() -> set[str]:
    """The anchors mkdocs gives the page's headings (Python-Markdown's toc slugify, as mkdocs.yml leaves it)."""
    from markdown.extensions.toc import slugify

    text = re.sub(r"```.*?```", "", BEHAVIOUR.read_text(), flags=re.S)
    return {slugify(h.strip(), "-") for h in re.findall(r"^#{1,6}\s+(.+?)\s*#*\s*$", text, flags=re.M)}


def test_every_pointer_to_the_behaviour_page_names_one_of_its_headings():
    anchors = _behaviour_anchors()
    pointers = [(path.relative_to(ROOT), anchor) for path, text in _repository_texts()
                for anchor in POINTER.findall(text)]  # fmt: skip
    pointers += [(BEHAVIOUR.relative_to(ROOT), a) for a in re.findall(r"\]\(#([\w-]+)\)", BEHAVIOUR.read_text())]
    assert len(pointers) >= 40, "the code and docs point at the behaviour page's sections"
    broken = [f"{path}: #{anchor}" for path, anchor in pointers if anchor not in anchors]
    assert not broken, f"no such heading in docs/behaviour.md: {broken}; headings: {sorted(anchors)}"
    assert "behaviour.md" in (ROOT / "mkdocs.yml").read_text(), "the page is in the site's navigation"


def test_no_file_cites_the_private_reference_document():
    found = [f"{path.relative_to(ROOT)}: {mention!r}" for path, text in _repository_texts()
             for mention in PRIVATE_MENTIONS if mention in text]  # fmt: skip
    assert not found, found


def test_docstrings_use_markdown_not_sphinx_roles():
    # The API pages render docstrings as Markdown (mkdocstrings), where :class:`X` shows as literal text.
    role = re.compile(r":(?:class|func|meth|mod|data|attr|exc):`")
    sources = [p for d in ("sim_env", "marl_agents") for p in sorted((ROOT / d).rglob("*.py"))]
    found = [f"{p.relative_to(ROOT)}:{i + 1}" for p in sources
             for i, line in enumerate(p.read_text().splitlines()) if role.search(line)]  # fmt: skip
    assert not found, f"Sphinx roles do not render on the API pages; use backticks: {found}"
