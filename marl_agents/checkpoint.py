"""Atomic, safe checkpoints.

Files are written to a temporary name and renamed into place, so a crash never leaves a half-written checkpoint.
They hold only tensors, numbers, strings and containers, and are read with ``torch.load(weights_only=True)``: a
checkpoint cannot run code. Each carries a format tag and its experiment, and loading checks both.
"""

from __future__ import annotations

import os
import pickle
import tempfile
import zipfile
from pathlib import Path
from typing import Any

FORMAT = "marl_agents.checkpoint/1"


class CheckpointError(ValueError):
    """A checkpoint that is missing, corrupt, unsafe, or of another experiment."""


def save_atomic(payload: dict[str, Any], path: Path) -> None:
    import torch  # here, not at import: the commands' --help stays instant

    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        torch.save({"format": FORMAT, **payload}, tmp)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; a checkpoint is an ordinary file
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def load_checked(path: Path, *, kind: str, experiment: str | None = None) -> dict[str, Any]:
    """Load ``path`` safely and check it is a ``kind`` checkpoint (of ``experiment`` when given)."""
    import torch

    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"no checkpoint at {path}")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as exc:
        raise CheckpointError(f"{path} holds objects other than tensors and plain data; refusing to load it "
                              f"(weights_only): {str(exc).splitlines()[0]}") from exc  # fmt: skip
    except (RuntimeError, EOFError, OSError, zipfile.BadZipFile, ValueError) as exc:
        raise CheckpointError(f"{path} is not a readable checkpoint (corrupt or truncated): {exc}") from exc
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise CheckpointError(f"{path} is not a marl_agents checkpoint (format {FORMAT!r} expected)")
    if payload.get("kind") != kind:
        raise CheckpointError(f"{path} is a {payload.get('kind')!r} checkpoint, not a {kind!r} one")
    if experiment is not None and payload.get("experiment") != experiment:
        raise CheckpointError(f"{path} belongs to experiment {payload.get('experiment')!r}, not {experiment!r}")
    return payload
