"""Atomic, safe, verified checkpoints.

Files are written to a temporary name and renamed into place, so a crash never leaves a half-written checkpoint
(a killed write leaves only a ``.<name>.*.tmp`` file, which the next start removes). They hold only tensors, numbers,
strings and containers, and are read with ``torch.load(weights_only=True)``: a checkpoint cannot run code. Each
carries a format tag, its kind and experiment, and a SHA-256 digest of its whole content; loading checks all of them
and the keys its kind needs, so a damaged file is refused with a clear error instead of resuming from flipped bytes
(``torch.load`` does not check the zip archive's CRCs).
"""

from __future__ import annotations

import hashlib
import os
import pickle
import tempfile
import zipfile
from pathlib import Path
from typing import Any

from marl_agents.errors import CheckpointError

FORMAT = "marl_agents.checkpoint/2"  # /1 had no digest
DIGEST_KEY = "digest"
# What each kind needs on top of format, kind, experiment and digest (a file missing any is refused, not a KeyError).
REQUIRED_KEYS = {
    "train": ("step", "config", "episodes", "learners", "buffers", "stitchers", "returns", "envs", "rng"),
    "policy": ("step", "config", "channel_names", "policy"),
    "kept": (
        "step",
        "config",
        "code",
        "run",
        "episodes",
        "learners",
        "tensors",
        "rng",
        "returns",
        "decisions",
        "stored",
        "writers",
        "digests",
        "episodes_csv",
    ),
}


def save_atomic(payload: dict[str, Any], path: Path) -> None:
    import torch  # here, not at import: the commands' --help stays instant

    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        body = {"format": FORMAT, **payload}
        torch.save({**body, DIGEST_KEY: content_digest(body)}, tmp)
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
    if not isinstance(payload, dict) or not str(payload.get("format", "")).startswith(FORMAT.split("/")[0] + "/"):
        raise CheckpointError(f"{path} is not a marl_agents checkpoint (format {FORMAT!r} expected)")
    if payload["format"] != FORMAT:
        raise CheckpointError(f"{path} was written in format {payload['format']!r}, which this version does not read "
                              f"({FORMAT!r}: every file carries an integrity digest); train it again")  # fmt: skip
    stored = payload.pop(DIGEST_KEY, None)
    if stored != content_digest(payload):
        raise CheckpointError(f"{path} is damaged: its content does not match the digest it was written with "
                              "(a flipped or truncated byte); use an earlier checkpoint or train again")  # fmt: skip
    if payload.get("kind") != kind:
        raise CheckpointError(f"{path} is a {payload.get('kind')!r} checkpoint, not a {kind!r} one")
    if experiment is not None and payload.get("experiment") != experiment:
        raise CheckpointError(f"{path} belongs to experiment {payload.get('experiment')!r}, not {experiment!r}")
    missing = [key for key in ("experiment", *REQUIRED_KEYS.get(kind, ())) if key not in payload]
    if missing:
        raise CheckpointError(f"{path} is an incomplete {kind} checkpoint: it lacks {', '.join(missing)}")
    return payload


def content_digest(payload: Any) -> str:
    """``sha256:<hex>`` of a checkpoint's content: every key, number, string and tensor (dtype, shape and bytes),
    walked in a canonical order, so the same content always gives the same digest however it was pickled."""
    h = hashlib.sha256()
    _feed(h, payload)
    return f"sha256:{h.hexdigest()}"


def _feed(h: Any, value: Any) -> None:
    import torch

    if isinstance(value, torch.Tensor):
        flat = value.detach().cpu().contiguous().reshape(-1)
        h.update(f"T{flat.dtype}{tuple(value.shape)};".encode())
        h.update(memoryview(flat.view(torch.uint8).numpy()))
    elif isinstance(value, dict):
        h.update(f"D{len(value)};".encode())
        for key in sorted(value, key=lambda k: (type(k).__name__, repr(k))):
            _feed(h, key)
            _feed(h, value[key])
    elif isinstance(value, list | tuple):  # one tag: a tuple may come back from a pickle as either
        h.update(f"L{len(value)};".encode())
        for item in value:
            _feed(h, item)
    elif isinstance(value, str):
        data = value.encode()
        h.update(f"S{len(data)};".encode() + data)
    elif isinstance(value, bytes | bytearray):
        h.update(f"B{len(value)};".encode() + bytes(value))
    elif value is None or isinstance(value, bool | int | float):
        h.update(f"{type(value).__name__}:{value!r};".encode())
    else:
        raise TypeError(f"a checkpoint holds only tensors, numbers, strings and containers, not {type(value)!r}")
