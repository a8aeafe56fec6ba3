"""Every Python snippet of docs/ecosystem.md runs as printed (they are meant to be copied)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

pytest.importorskip("torchrl")
pytest.importorskip("supersuit")
pytest.importorskip("ray.rllib")

PAGE = Path(__file__).resolve().parents[2] / "docs" / "ecosystem.md"
SNIPPETS = re.findall(r"```python\n(.*?)```", PAGE.read_text(), flags=re.S)
pytestmark = [pytest.mark.filterwarnings("ignore::sim_env.IgnoredOptionsWarning"),
              pytest.mark.filterwarnings("ignore:PettingZoo in TorchRL is tested:UserWarning")]  # fmt: skip


def test_the_page_has_snippets():
    assert len(SNIPPETS) >= 4


@pytest.mark.parametrize("snippet", SNIPPETS, ids=[f"snippet{i}" for i in range(len(SNIPPETS))])
def test_snippet_runs(snippet):
    if "benchmarl" in snippet:  # its own venv, where tests/integrations/test_benchmarl.py runs it
        pytest.skip("BenchMARL has its own venv: nox -s benchmarl runs this snippet")
    exec(compile(snippet, str(PAGE), "exec"), {"__name__": "__snippet__"})
