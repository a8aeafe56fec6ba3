"""``marl-inspect``: an interactive inspector for an experiment or a trained run, in the browser (docs/inspector.md).

>>> from marl_agents.inspector import start
>>> inspector = start("rescue_1-small_empty-base")   # doctest: +SKIP
>>> inspector.url, inspector.stop()                  # doctest: +SKIP

It lives at the package's edge: nothing else in marl_agents imports it, and it needs the ``[inspect]`` extra
(Starlette and uvicorn). ``InspectorSession`` (one episode, no web) is usable on its own.
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "InspectorSession": "marl_agents.inspector.session",
    "Source": "marl_agents.inspector.sources",
    "resolve_source": "marl_agents.inspector.sources",
    "create_app": "marl_agents.inspector.app",
    "RunningInspector": "marl_agents.inspector.server",
    "start": "marl_agents.inspector.server",
    "main": "marl_agents.inspector.server",
}


def __getattr__(name: str):
    if name not in _EXPORTS:
        raise AttributeError(f"module 'marl_agents.inspector' has no attribute {name!r}")
    return getattr(importlib.import_module(_EXPORTS[name]), name)


def __dir__() -> list[str]:
    return sorted(_EXPORTS)


__all__ = sorted(_EXPORTS)
