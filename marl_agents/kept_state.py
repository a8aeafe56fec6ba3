"""Kept state: a training run resumable from a few MB, on a fresh machine and a fresh clone.

A full checkpoint (``checkpoint.pt``) holds the replay buffers, about 150 MB at 10k transitions: the fast path while
the run folder survives, too large to keep anywhere else. The kept state (``kept_state.pt``) holds the rest: the
learners (networks, target networks, optimiser state; a tensor that several hold, such as the online and the target
network right after a copy, is stored once), the RNG states, the schedule position, the logs so far, the run's
lineage, and the decision log (``marl_agents.decision_log``). On resume the replay buffers, the open
transitions and the envs' current episodes are rebuilt by re-simulating the logged decisions from their episode seeds;
each rebuilt transition is checked against the digest it was stored with.

On the numerics platform the run was recorded on, the rebuild is exact and the resumed run ends with the same policy,
bit for bit, as an uninterrupted one. On another platform the env may round differently; the rebuild then counts
the transitions whose digests differ, records it in the run's lineage, and refuses only if the replay's episodes no
longer match the log (an episode ending at another decision).

Refused, with a one-line reason and before any training: a damaged file (the digest of ``marl_agents.checkpoint``),
one written by another commit or for another config, one older than what its folder's claim says the run reached,
and one claimed by another machine (``claim.json``: a run advances on one machine at a time; ``take_over`` when that
machine is gone).
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
import zstandard

from marl_agents.checkpoint import CheckpointError, load_checked, save_atomic
from marl_agents.config import TrainConfig, from_dict
from marl_agents.decision_log import DecisionLog
from marl_agents.env_runner import EnvRunner
from marl_agents.provenance import cpu_model, git_commit, machine_id, numerics_platform
from marl_agents.replay import add_transitions
from marl_agents.transitions import MacroTransition, MacroTransitionStitcher

KEPT_NAME = "kept_state.pt"
CLAIM_NAME = "claim.json"
_REF = "__tensor__"
_ZSTD_LEVEL = 10  # about 0.2 s for a 5 MB state on one core; higher levels save little on float weights


# -- transition digests -----------------------------------------------------------------------------------------
def transition_digest(t: MacroTransition) -> int:
    """A 63-bit digest of everything a stored transition holds (states, action, reward, flags, duration)."""
    h = hashlib.blake2b(digest_size=8)
    h.update(np.ascontiguousarray(t.state, dtype=np.float32).tobytes())
    h.update(np.ascontiguousarray(t.next_state, dtype=np.float32).tobytes())
    h.update(f"{t.action};{float(t.reward)!r};{bool(t.terminated)};{bool(t.truncated)};{int(t.duration)}".encode())
    return int.from_bytes(h.digest(), "little") >> 1  # fits an int64 tensor


class DigestRing:
    """The digest of each replay slot, written where the FIFO writes (slot = index % capacity)."""

    def __init__(self, capacity: int):
        self.capacity = capacity
        self.values = np.zeros(capacity, dtype=np.int64)

    def write(self, first_index: int, transitions: list[MacroTransition]) -> None:
        for i, t in enumerate(transitions):
            self.values[(first_index + i) % self.capacity] = transition_digest(t)


# -- tensors: stored once each, byte-planes compressed ----------------------------------------------------------
def _compress(tensor: torch.Tensor) -> dict:
    flat = tensor.detach().cpu().contiguous().reshape(-1)
    raw = flat.view(torch.uint8).numpy().reshape(flat.numel(), flat.element_size())
    # Byte planes: float weights' sign and exponent bytes repeat, so zstd finds them once they sit together.
    planes = np.ascontiguousarray(raw.T).tobytes()
    data = zstandard.ZstdCompressor(level=_ZSTD_LEVEL).compress(planes)
    return {"dtype": str(tensor.dtype).removeprefix("torch."), "shape": list(tensor.shape),
            "data": torch.frombuffer(bytearray(data), dtype=torch.uint8)}  # fmt: skip


def _decompress(entry: Mapping) -> torch.Tensor:
    dtype = getattr(torch, entry["dtype"])
    size = torch.empty((), dtype=dtype).element_size()
    count = int(np.prod(entry["shape"], dtype=np.int64))
    planes = zstandard.ZstdDecompressor().decompress(entry["data"].numpy().tobytes(), max_output_size=count * size)
    raw = np.frombuffer(planes, dtype=np.uint8).reshape(size, count).T.copy()
    return torch.from_numpy(raw.reshape(-1)).view(dtype).reshape(entry["shape"]).clone()


def pack_tensors(tree: Any) -> tuple[Any, list[dict]]:
    """``tree`` with each tensor replaced by a reference into a pool that holds each distinct tensor once."""
    pool: list[dict] = []
    seen: dict[tuple, int] = {}

    def walk(value: Any) -> Any:
        if isinstance(value, torch.Tensor):
            flat = value.detach().cpu().contiguous()
            content = hashlib.sha256(flat.reshape(-1).view(torch.uint8).numpy()).digest()
            key = (str(flat.dtype), tuple(flat.shape), content)
            if key not in seen:
                seen[key] = len(pool)
                pool.append(_compress(flat))
            return {_REF: seen[key]}
        if isinstance(value, dict):
            return {k: walk(v) for k, v in value.items()}
        if isinstance(value, list | tuple):
            return [walk(v) for v in value]
        return value

    return walk(tree), pool


def unpack_tensors(tree: Any, pool: list[dict]) -> Any:
    tensors: dict[int, torch.Tensor] = {}

    def walk(value: Any) -> Any:
        if isinstance(value, dict):
            if set(value) == {_REF}:
                index = int(value[_REF])
                if index not in tensors:
                    tensors[index] = _decompress(pool[index])
                return tensors[index].clone()  # each holder gets its own tensor, as in the original state
            return {k: walk(v) for k, v in value.items()}
        if isinstance(value, list):
            return [walk(v) for v in value]
        return value

    return walk(tree)


def _compress_bytes(data: bytes) -> torch.Tensor:
    return torch.frombuffer(bytearray(zstandard.ZstdCompressor(level=_ZSTD_LEVEL).compress(data)), dtype=torch.uint8)


def _decompress_bytes(data: torch.Tensor) -> bytes:
    return zstandard.ZstdDecompressor().decompress(data.numpy().tobytes())


# -- writing ----------------------------------------------------------------------------------------------------
def learners_of(trainer: Any) -> list:
    return list(trainer.policy.learners.items())


def build_kept_state(trainer: Any) -> dict:
    """The kept state of a trainer that has just checkpointed (updates joined, steps in flight collected)."""
    learners, pool = pack_tensors({kind: learner.state_dict() for kind, learner in trainer.policy.learners.items()})
    rows = trainer.logger.path.read_bytes() if trainer.logger.path.is_file() else b""
    return {
        "kind": "kept",
        "experiment": trainer.config.experiment,
        "step": trainer.step,
        "config": trainer.config.to_dict(),
        "code": git_commit(),
        "run": trainer.run_info,
        "episodes": trainer.episodes,
        "learners": learners,
        "tensors": pool,
        "rng": trainer.rng_state(),
        "returns": list(trainer.returns),
        "update_stats": {key: list(values) for key, values in trainer.update_stats.items()},
        "decisions": trainer.decisions.state_dict(),
        "stored": dict(trainer.stored),
        "writers": {kind: dict(learner.buffer.writer.state_dict()) for kind, learner in learners_of(trainer)},
        "digests": {
            kind: torch.from_numpy(ring.values[: min(trainer.stored[kind], ring.capacity)].copy())
            for kind, ring in trainer.digests.items()
        },
        "episodes_csv": _compress_bytes(rows),
    }


def write_kept_state(trainer: Any, *folders: Path) -> list[Path]:
    """Write ``<folder>/kept_state.pt`` atomically into each folder (the state is built and compressed once) and
    claim the run there for this machine."""
    payload = build_kept_state(trainer)
    paths = []
    for folder in map(Path, folders):
        save_atomic(payload, folder / KEPT_NAME)
        write_claim(folder, trainer.run_info["run_id"], trainer.step)
        paths.append(folder / KEPT_NAME)
    return paths


# -- claims: one machine advances a run at a time -------------------------------------------------------------
def read_claim(folder: Path) -> dict | None:
    path = Path(folder) / CLAIM_NAME
    if not path.is_file():
        return None
    try:
        claim = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        reason = f"{path} is not a readable claim ({exc}); remove it only if no machine runs this run"
        raise CheckpointError(reason) from exc
    if not isinstance(claim, dict) or not {"run_id", "machine", "step", "released"} <= set(claim):
        raise CheckpointError(f"{path} is not a claim (run_id, machine, step, released expected)")
    return claim


def write_claim(folder: Path, run_id: str, step: int, released: bool = False) -> None:
    path = Path(folder) / CLAIM_NAME
    claim = {"run_id": run_id, "machine": machine_id(), "step": int(step), "released": released,
             "time": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}  # fmt: skip
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(claim, indent=1) + "\n")
    tmp.replace(path)


def release_claim(folder: Path) -> None:
    """Mark the run in ``folder`` free for another machine to take (its last kept state is complete)."""
    claim = read_claim(folder)
    if claim is not None:
        write_claim(folder, claim["run_id"], claim["step"], released=True)


# -- loading ----------------------------------------------------------------------------------------------------
def load_kept_state(folder: Path, config: TrainConfig | None = None, *, take_over: bool = False) -> dict:
    """The kept state in ``folder``, checked: intact, this commit's, ``config``'s, current, and not claimed by another
    machine (unless ``take_over``). Raises ``CheckpointError`` with the reason."""
    folder = Path(folder)
    path = folder / KEPT_NAME
    kept = load_checked(path, kind="kept", experiment=None if config is None else config.experiment)
    try:
        saved = from_dict(kept["config"])
    except Exception as exc:  # any malformed config is the same refusal
        raise CheckpointError(f"{path} holds no valid config: {exc}") from exc
    if config is not None and saved != config:
        diff = sorted(k for k, v in config.to_dict().items() if saved.to_dict().get(k) != v)
        raise CheckpointError(f"{path} was kept for another config (differs in {', '.join(diff)})")
    here = git_commit()["commit"]
    if kept["code"]["commit"] != here:
        raise CheckpointError(f"{path} was written by commit {kept['code']['commit']}, this checkout is {here}: "
                              "resume it from a checkout of that commit (git worktree add DIR COMMIT)")  # fmt: skip
    claim = read_claim(folder)
    if claim is not None:
        if claim["run_id"] != kept["run"]["run_id"]:
            raise CheckpointError(f"{folder / CLAIM_NAME} claims run {claim['run_id']}, but {path} is run "
                                  f"{kept['run']['run_id']}: the folder mixes two runs")  # fmt: skip
        if int(claim["step"]) > int(kept["step"]):
            raise CheckpointError(f"{path} is at decision {kept['step']}, but the run moved on to {claim['step']} "
                                  f"on {claim['machine']}: this kept state is stale")  # fmt: skip
        if not claim["released"] and claim["machine"] != machine_id() and not take_over:
            raise CheckpointError(f"run {claim['run_id']} is claimed by machine {claim['machine']} (decision "
                                  f"{claim['step']}, {claim.get('time', '?')}) and may still advance there: release "
                                  "it there, or take it over if that machine is gone")  # fmt: skip
    return kept


def check_claim_for_resume(folder: Path, run_id: str, step: int, *, take_over: bool = False) -> None:
    """Before resuming run ``run_id`` from a local checkpoint at ``step``: refuse if ``folder``'s claim is another
    run's, says the run reached a later decision (elsewhere), or is another machine's."""
    claim = read_claim(folder)
    if claim is None:
        return
    if claim["run_id"] != run_id:
        raise CheckpointError(f"{folder / CLAIM_NAME} claims run {claim['run_id']}, the run folder holds run {run_id}")
    if int(claim["step"]) > step:
        raise CheckpointError(f"the run folder's checkpoint is at decision {step}, but the run moved on to "
                              f"{claim['step']} on {claim['machine']}: move the folder aside to rebuild from "
                              f"{folder / KEPT_NAME}")  # fmt: skip
    if not claim["released"] and claim["machine"] != machine_id() and not take_over:
        raise CheckpointError(
            f"run {run_id} is claimed by machine {claim['machine']} (decision {claim['step']}) and "
            "may still advance there: release it there, or take it over if that machine is gone"
        )


def restore_learners(trainer: Any, kept: Mapping) -> None:
    states = unpack_tensors(kept["learners"], kept["tensors"])
    for kind, learner in trainer.policy.learners.items():
        learner.load_state_dict(states[kind])


def episode_rows(kept: Mapping) -> list[dict]:
    text = _decompress_bytes(kept["episodes_csv"]).decode()
    return list(csv.DictReader(io.StringIO(text))) if text else []


# -- the rebuild ------------------------------------------------------------------------------------------------
@dataclass
class RebuildReport:
    """What a rebuild re-simulated and how it compares with the run as recorded."""

    decisions_replayed: int
    transitions: dict[str, int]
    differing: dict[str, int]
    seconds: float
    same_platform: bool


@dataclass
class _Worker:
    runner: EnvRunner
    stitcher: MacroTransitionStitcher
    result: Any
    returns: float
    first: bool
    start_step: int


def rebuild(trainer: Any, kept: Mapping, state_of: Callable[[Any, str], np.ndarray]) -> RebuildReport:
    """Re-simulate the decision log into ``trainer``: its replay buffers, stitchers, returns and env workers.

    ``state_of(result, agent)`` is the stored state of ``agent`` in a step result (the policy's ``stored_state``).
    """
    start_time = time.perf_counter()
    cfg: TrainConfig = trainer.config
    log: DecisionLog = trainer.decisions
    end, workers = int(kept["step"]), cfg.num_workers
    stored = {kind: int(n) for kind, n in kept["stored"].items()}
    plan = log.plan(stored, cfg.buffer_size, workers)
    same_platform = kept["run"]["segments"][-1]["platform"] == numerics_platform()
    env_kwargs = {"experiment": cfg.experiment, **cfg.env}
    replays: list[_Worker] = []
    for start in plan.starts:
        runner = EnvRunner(env_kwargs, cfg.seed, start.worker)
        runner.episode = start.episode
        replays.append(_Worker(runner, MacroTransitionStitcher(cfg.bootstrap_truncation), runner.reset(), 0.0, True,
                               start.step))  # fmt: skip
    next_index = dict(plan.first_index)
    first_needed = {kind: max(0, n - cfg.buffer_size) for kind, n in stored.items()}
    slots: dict[str, dict[int, MacroTransition]] = {kind: {} for kind in stored}
    starts_by_step = {(s.worker, s.step): s for s in log.starts}
    replayed = 0
    try:
        for t in range(min(w.start_step for w in replays), end):
            w = replays[t % workers]
            if t < w.start_step:
                continue
            replayed += 1
            result = w.result
            if not (w.first and w.runner.episode > 0):  # an episode's reset after another's end was not absorbed
                closed = w.stitcher.step(result.rewards, result.terminations, result.truncations, result.infos,
                                         lambda a, r=result: state_of(r, a))  # fmt: skip
                for transition in closed:
                    kind = trainer.policy.agent_types[transition.agent]
                    if t > plan.threshold:
                        index = next_index[kind]
                        next_index[kind] += 1
                        if index >= first_needed[kind]:
                            slots[kind][index % cfg.buffer_size] = transition
                w.returns += sum(result.rewards.values())
                if result.done:
                    w.stitcher.reset()
                    w.returns = 0.0
                    result = result.next_episode
                    if (t % workers, t) not in starts_by_step:
                        raise CheckpointError(f"the replay diverged from the run's log: env worker {t % workers}'s "
                                              f"episode {result.episode} starts at decision {t} here, not as logged "
                                              f"(recorded on {kept['run']['segments'][-1]['platform']}, replayed on "
                                              f"{numerics_platform()})")  # fmt: skip
            w.first = False
            agent = result.ready_agent
            if agent is None:
                raise CheckpointError(f"the replay diverged from the run's log at decision {t}: no agent is ready")
            action = int(log.actions[t])
            w.stitcher.opened(agent, state_of(result, agent), action)
            w.result = w.runner.step({agent: action})
    except BaseException:
        for w in replays:
            w.runner.close()
        raise
    for kind, count in stored.items():
        if next_index[kind] != count:
            for w in replays:
                w.runner.close()
            raise CheckpointError(f"the replay diverged from the run's log: it stored {next_index[kind]} {kind} "
                                  f"transitions, the run {count}")  # fmt: skip
    differing = {}
    for kind, learner in trainer.policy.learners.items():
        rows = [slots[kind][s] for s in range(len(slots[kind]))]
        for chunk in range(0, len(rows), 256):
            add_transitions(learner.buffer, rows[chunk : chunk + 256])
        learner.buffer.writer.load_state_dict(dict(kept["writers"][kind]))
        ring = trainer.digests[kind]
        ring.values[:] = 0
        ring.write(0, rows)
        recorded = kept["digests"][kind].numpy()
        differing[kind] = int(np.count_nonzero(ring.values[: len(recorded)] != recorded))
    trainer.stitchers = [w.stitcher for w in replays]
    trainer.returns = [w.returns for w in replays]
    snapshots = [w.runner.snapshot() for w in replays]
    for w in replays:
        w.runner.close()
    trainer.held = list(trainer.pool.restore(snapshots))
    trainer.in_flight = [False] * workers
    if same_platform and any(differing.values()):
        raise CheckpointError(f"the rebuilt replay buffers differ from the recorded ones ({differing} transitions) "
                              f"on the platform they were recorded on ({numerics_platform()})")  # fmt: skip
    recorded_returns = [float(r) for r in kept["returns"]]
    if same_platform and recorded_returns != trainer.returns:
        raise CheckpointError(f"the rebuilt episodes' returns {trainer.returns} differ from the recorded "
                              f"{recorded_returns}")  # fmt: skip
    return RebuildReport(replayed, {k: len(v) for k, v in slots.items()}, differing,
                         time.perf_counter() - start_time, same_platform)  # fmt: skip


def new_segment(step: int) -> dict:
    """A lineage entry: this machine, its CPU and numerics platform, the commit, from ``step`` on."""
    return {"machine": machine_id(), "cpu": cpu_model(), "platform": numerics_platform(),
            "commit": git_commit()["commit"] or "", "from_step": int(step), "to_step": int(step)}  # fmt: skip
