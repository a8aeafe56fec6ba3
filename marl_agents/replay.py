"""Per-robot-type replay: TorchRL's ``TensorDictReplayBuffer`` over a compressed storage.

States are kept as float16 and zstd-compressed by TorchRL's ``CompressedListStorage``: the egocentric maps are
mostly flat regions, so a 5 x 96 x 96 state takes a few KB instead of 184 KB of float32 (the reference's FIFO of
float32 arrays holds about 1.5 GB at C = 4). A transition keeps its next state as well (the reference shares one
array between a transition's next state and the following one's state); compressed, that costs less than the
bookkeeping it would take to share. The storage compresses only top-level tensors, so transitions are stored with
flattened keys (``"next.observation"``) and unflattened when sampled.

Checkpoints use ``export_buffer`` / ``import_buffer``: plain tensors and numbers, loadable with
``torch.load(weights_only=True)`` (TorchRL's own ``dumps`` writes a pickle and one folder per item).
"""

from __future__ import annotations

import threading
from collections.abc import Iterator, Sequence

import numpy as np
import torch
import zstandard
from tensordict import TensorDict, TensorDictBase
from torchrl.data import CompressedListStorage, TensorDictReplayBuffer

from marl_agents.transitions import MacroTransition

STATE_DTYPE = torch.float16
# A transition's duration in ticks. Deliberately not TorchRL's "steps_to_next_obs": its value estimators raise gamma
# to the power of that key whenever a batch holds it, so a duration stored under it silently replaced the discount.
DURATION_KEY = "duration_ticks"
# Every key a stored transition holds (flattened). sample_batch refuses any other, so a key that a TorchRL part reads
# by default cannot slip into a batch unnoticed (tests/marl_agents/test_learner_targets.py lists what each part reads).
TRANSITION_KEYS = frozenset({"observation", "action", DURATION_KEY, "next.observation", "next.reward",
                             "next.terminated", "next.truncated", "next.done"})  # fmt: skip
_EXPORT_CHUNK = 256
_SEPARATOR = "."
_ZSTD_LEVEL = 3


# Each stored tensor is one tag byte and its bytes: zstd-compressed maps, and small tensors (actions, rewards, flags)
# as they are, where a zstd frame would cost more than it saves (a sampled batch decompresses 8 tensors a row).
_RAW, _ZSTD = 0, 1
_SMALL_BYTES = 64
_codecs = threading.local()  # zstandard's (de)compressor objects are not shared between threads


def _codec() -> tuple[zstandard.ZstdCompressor, zstandard.ZstdDecompressor]:
    if not hasattr(_codecs, "pair"):
        _codecs.pair = (zstandard.ZstdCompressor(level=_ZSTD_LEVEL), zstandard.ZstdDecompressor())
    return _codecs.pair


def _zstd_compress(tensor: torch.Tensor) -> torch.Tensor:
    data = tensor.contiguous().numpy().tobytes()
    small = len(data) <= _SMALL_BYTES
    packed = bytes((_RAW,)) + data if small else bytes((_ZSTD,)) + _codec()[0].compress(data)
    return torch.frombuffer(bytearray(packed), dtype=torch.uint8)


def _zstd_decompress(compressed: torch.Tensor, metadata: dict) -> torch.Tensor:
    packed = compressed.numpy()
    body = packed[1:]
    raw = bytearray(body) if packed[0] == _RAW else bytearray(_codec()[1].decompress(body))
    return torch.frombuffer(raw, dtype=metadata["dtype"]).reshape(metadata["shape"])


def make_replay_buffer(capacity: int, batch_size: int) -> TensorDictReplayBuffer:
    """A FIFO of ``capacity`` transitions sampled uniformly, ``batch_size`` at a time."""
    storage = CompressedListStorage(capacity, compression_fn=_zstd_compress, decompression_fn=_zstd_decompress)
    return TensorDictReplayBuffer(storage=storage, batch_size=batch_size)


def add_transitions(buffer: TensorDictReplayBuffer, transitions: Sequence[MacroTransition]) -> None:
    """Append macro-transitions (flattened, so that every tensor, the next state included, is compressed)."""
    buffer.extend(transitions_to_tensordict(transitions).flatten_keys(_SEPARATOR))


def transitions_to_tensordict(transitions: Sequence[MacroTransition]) -> TensorDict:
    """Stack macro-transitions in the layout TorchRL's ``DQNLoss`` reads (``("next", ...)`` for the outcome)."""

    def states(arrays):
        return torch.from_numpy(np.stack(arrays)).to(STATE_DTYPE)

    n = len(transitions)
    terminated = torch.tensor([[t.terminated] for t in transitions])
    done = torch.tensor([[t.terminated or t.truncated] for t in transitions])
    return TensorDict(
        {
            "observation": states([t.state for t in transitions]),
            "action": torch.tensor([t.action for t in transitions], dtype=torch.int64),
            DURATION_KEY: torch.tensor([[t.duration] for t in transitions], dtype=torch.float32),
            "next": {
                "observation": states([t.next_state for t in transitions]),
                "reward": torch.tensor([[t.reward] for t in transitions], dtype=torch.float32),
                "terminated": terminated,
                "truncated": torch.tensor([[t.truncated] for t in transitions]),
                "done": done,
            },
        },
        batch_size=[n],
    )


def sample_batch(buffer: TensorDictReplayBuffer, device: torch.device) -> TensorDictBase:
    """One batch as a contiguous tensordict on ``device``, in the nested layout of ``DQNLoss``."""
    batch = buffer.sample()
    stray = set(batch.keys()) - TRANSITION_KEYS - {"index"}  # "index": the slots, written by the buffer itself
    if stray:
        raise KeyError(f"the replay batch holds keys the learner does not define: {sorted(stray)}")
    return batch.contiguous().unflatten_keys(_SEPARATOR).to(device)


def export_buffer(buffer: TensorDictReplayBuffer) -> dict:
    """The buffer's contents and write cursor as plain tensors (zstd-compressed chunks), for a safe checkpoint."""
    compressor = zstandard.ZstdCompressor(level=3)
    chunks, meta = [], {}
    n = len(buffer)
    for start in range(0, n, _EXPORT_CHUNK):
        items = buffer.storage.get(list(range(start, min(n, start + _EXPORT_CHUNK))))
        td = torch.stack(list(items))
        chunk = {}
        for key, value in td.items():
            array = value.numpy()
            meta[key] = (str(value.dtype).removeprefix("torch."), list(value.shape[1:]))
            chunk[key] = torch.frombuffer(bytearray(compressor.compress(array.tobytes())), dtype=torch.uint8)
        chunk["_rows"] = torch.tensor(td.batch_size[0])
        chunks.append(chunk)
    return {"chunks": chunks, "meta": meta, "writer": dict(buffer.writer.state_dict())}


def import_buffer(buffer: TensorDictReplayBuffer, exported: dict) -> None:
    """Refill an empty buffer from ``export_buffer``'s output, slots and write cursor included."""
    if len(buffer):
        raise ValueError("import_buffer needs an empty buffer")
    for chunk in exported_chunks(exported):
        buffer.extend(chunk)
    buffer.writer.load_state_dict(exported["writer"])


def exported_chunks(exported: dict) -> Iterator[TensorDict]:
    """``export_buffer``'s output back as tensordicts of consecutive slots (flattened keys), one chunk at a time."""
    decompressor = zstandard.ZstdDecompressor()
    for chunk in exported["chunks"]:
        rows = int(chunk["_rows"])
        values = {}
        for key, (dtype, shape) in exported["meta"].items():
            torch_dtype = getattr(torch, dtype)
            raw = decompressor.decompress(chunk[key].numpy().tobytes())
            values[key] = torch.frombuffer(bytearray(raw), dtype=torch_dtype).reshape(rows, *shape)
        yield TensorDict(values, batch_size=[rows])
