"""Kept state: a training run resumable from a few MB, on a fresh machine and a fresh clone.

A full checkpoint (``checkpoint.pt``) holds the replay buffers, about 150 MB at 10k transitions: the fast path while
the run folder survives, too large to keep anywhere else. The kept state (``kept_state.pt``) holds the rest: the
learners (networks, target networks, optimiser state; a tensor that several hold, such as the online and the target
network right after a copy, is stored once), the RNG states, the schedule position, the logs so far, the run's
lineage, and the decision log (``marl_agents.decision_log``). On resume the replay buffers, the open
transitions and the envs' current episodes are rebuilt by re-simulating the logged decisions from their episode seeds;
each rebuilt transition is checked against the digest it was stored with.

On the numerics platform the run was recorded on, the rebuild is exact and the resumed run ends with the same policy,
bit for bit, as an uninterrupted one; any mismatch there is refused. On another platform the env may round
differently (NumPy picks its SIMD kernels by CPU, AVX-512 ones where the CPU has them), so a replayed episode can
end at another decision than logged: the rebuild then follows the log's actions and episode starts, realigning each
such episode to the log, fills the buffers with the newest transitions it made, and records in the run's lineage
how many transitions differ and how many episodes it realigned. The run then goes on exactly on the new platform:
a later rebuild there replays the same way.

Refused, with a one-line reason and before any training: a damaged file (the digest of ``marl_agents.checkpoint``),
one written by another commit (unless ``other_commit``: the lineage records each segment's commit) or for another
config, one older than what its folder's claim says the run reached,
and one claimed by another machine (``claim.json``: a run advances on one machine at a time; ``take_over`` when that
machine is gone).
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import time
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
import zstandard

from marl_agents.checkpoint import CheckpointError, load_checked, save_atomic
from marl_agents.config import TrainConfig, config_differences, from_dict
from marl_agents.decision_log import DecisionLog, ReplayPlan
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
def load_kept_state(folder: Path, config: TrainConfig | None = None, *, take_over: bool = False,
                    other_commit: bool = False) -> dict:  # fmt: skip
    """The kept state in ``folder``, checked: intact, this commit's (unless ``other_commit``), ``config``'s, current,
    and not claimed by another machine (unless ``take_over``). Raises ``CheckpointError`` with the reason."""
    folder = Path(folder)
    path = folder / KEPT_NAME
    kept = load_checked(path, kind="kept", experiment=None if config is None else config.experiment)
    try:
        saved = from_dict(kept["config"])
    except Exception as exc:  # any malformed config is the same refusal
        raise CheckpointError(f"{path} holds no valid config: {exc}") from exc
    diff = [] if config is None else config_differences(saved, config)
    if diff:
        raise CheckpointError(f"{path} was kept for another config (differs in {', '.join(diff)})")
    here = git_commit()["commit"]
    if kept["code"]["commit"] != here and not other_commit:
        raise CheckpointError(f"{path} was written by commit {kept['code']['commit']}, this checkout is {here}: "
                              "resume it from a checkout of that commit (git worktree add DIR COMMIT), or here with "
                              "--other-commit if this commit's code is meant to carry the run on")  # fmt: skip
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
    """What a rebuild re-simulated and how it compares with the run as recorded.

    ``same_platform``: every decision replayed was first simulated on this numerics platform, so the rebuild was
    checked to be exact. Otherwise ``realigned`` counts the episodes whose replay ended at another decision than the
    log's (each one cut at the log's next episode start, or left finished until it)."""

    decisions_replayed: int
    transitions: dict[str, int]
    differing: dict[str, int]
    seconds: float
    same_platform: bool
    realigned: int = 0
    # By env worker, the episode of its latest action: the trainer logs an episode's start when it first acts in
    # another one (a worker whose replayed episode ended early waits at the next one's start, not yet logged).
    acted_episodes: tuple[int, ...] = ()


@dataclass
class _Worker:
    runner: EnvRunner
    stitcher: MacroTransitionStitcher
    result: Any
    returns: float
    first: bool
    start_step: int
    # The log's episode starts of this worker after the one replayed from, in order (realigning replays only).
    upcoming: list = field(default_factory=list)
    idle: bool = False  # the replay's episode ended before the log's: the logged actions until its next start lapse
    acted: int = -1  # the episode of this worker's latest replayed action (-1 before its first)


def replay_platforms(kept: Mapping, first_step: int, end: int) -> set[str]:
    """The numerics platforms that first simulated the decisions ``first_step`` to ``end`` (the run's lineage)."""
    return {s["platform"] for s in kept["run"]["segments"] if s["from_step"] < end and s["to_step"] > first_step}


def rebuild(trainer: Any, kept: Mapping, state_of: Callable[[Any, str], np.ndarray]) -> RebuildReport:
    """Re-simulate the decision log into ``trainer``: its replay buffers, stitchers, returns and env workers.

    ``state_of(result, agent)`` is the stored state of ``agent`` in a step result (the policy's ``stored_state``).
    Where every replayed decision was simulated on this platform the replay must match the log exactly (episode
    ends, transition counts, digests, returns), or the kept state is refused. Where some were simulated on another
    platform, the env may round differently there and an episode may end at another decision than logged: the
    replay then follows the log's actions and episode starts and realigns to them (``RebuildReport.realigned``),
    and the buffers hold the newest transitions the replay made, counted back from the run's recorded totals."""
    start_time = time.perf_counter()
    cfg: TrainConfig = trainer.config
    log: DecisionLog = trainer.decisions
    end, workers = int(kept["step"]), cfg.num_workers
    stored = {kind: int(n) for kind, n in kept["stored"].items()}
    plan = log.plan(stored, cfg.buffer_size, workers)
    same_platform = replay_platforms(kept, min(s.step for s in plan.starts), end) == {numerics_platform()}
    if same_platform:
        return _exact_rebuild(trainer, kept, state_of, plan, start_time)
    # A replay on another platform may make fewer transitions than the run did: start it earlier, with a margin.
    for margin in (cfg.buffer_size // 4, max(stored.values(), default=0)):
        wider = log.plan(stored, cfg.buffer_size + margin, workers)
        report = _realigned_rebuild(trainer, kept, state_of, wider, start_time)
        if report is not None:
            return report
    raise CheckpointError("the replay on this platform made fewer transitions than the replay buffers hold, even "
                          "from the run's first decision")  # fmt: skip


def _start_workers(cfg: TrainConfig, plan: ReplayPlan, log: DecisionLog | None = None) -> list[_Worker]:
    env_kwargs = {"experiment": cfg.experiment, **cfg.env}
    replays = []
    for start in plan.starts:
        runner = EnvRunner(env_kwargs, cfg.seed, start.worker)
        runner.episode = start.episode
        upcoming = [] if log is None else sorted((s for s in log.starts if s.worker == start.worker
                                                  and s.step > start.step), key=lambda s: s.step)  # fmt: skip
        replays.append(_Worker(runner, MacroTransitionStitcher(cfg.bootstrap_truncation), runner.reset(), 0.0, True,
                               start.step, upcoming))  # fmt: skip
    return replays


def _close_transitions(w: _Worker, result: Any, state_of: Callable) -> list[MacroTransition]:
    return w.stitcher.step(result.rewards, result.terminations, result.truncations, result.infos,
                           lambda a, r=result: state_of(r, a))  # fmt: skip


def _take_logged_action(w: _Worker, result: Any, log: DecisionLog, t: int, state_of: Callable) -> None:
    """The ready agent of ``result`` takes the log's action of decision ``t``."""
    agent = result.ready_agent
    if agent is None:
        raise CheckpointError(f"the replay diverged from the run's log at decision {t}: no agent is ready")
    action = int(log.actions[t])
    w.stitcher.opened(agent, state_of(result, agent), action)
    w.acted = result.episode
    w.result = w.runner.step({agent: action})


def _exact_rebuild(trainer: Any, kept: Mapping, state_of: Callable, plan: ReplayPlan,
                   start_time: float) -> RebuildReport:  # fmt: skip
    cfg: TrainConfig = trainer.config
    log: DecisionLog = trainer.decisions
    end, workers = int(kept["step"]), cfg.num_workers
    stored = {kind: int(n) for kind, n in kept["stored"].items()}
    replays = _start_workers(cfg, plan)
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
                for transition in _close_transitions(w, result, state_of):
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
                                              f"(simulated on {numerics_platform()} as the log was)")  # fmt: skip
            w.first = False
            _take_logged_action(w, result, log, t, state_of)
        for kind, count in stored.items():
            if next_index[kind] != count:
                raise CheckpointError(f"the replay diverged from the run's log: it stored {next_index[kind]} {kind} "
                                      f"transitions, the run {count}")  # fmt: skip
    except BaseException:
        for w in replays:
            w.runner.close()
        raise
    rows = {kind: [slots[kind][s] for s in range(len(slots[kind]))] for kind in stored}
    differing = _install(trainer, kept, replays, rows)
    if any(differing.values()):
        raise CheckpointError(f"the rebuilt replay buffers differ from the recorded ones ({differing} transitions) "
                              f"on the platform they were recorded on ({numerics_platform()})")  # fmt: skip
    recorded_returns = [float(r) for r in kept["returns"]]
    if recorded_returns != trainer.returns:
        raise CheckpointError(f"the rebuilt episodes' returns {trainer.returns} differ from the recorded "
                              f"{recorded_returns}")  # fmt: skip
    return RebuildReport(replayed, {k: len(v) for k, v in rows.items()}, differing,
                         time.perf_counter() - start_time, True, 0, tuple(w.acted for w in replays))  # fmt: skip


def _realigned_rebuild(trainer: Any, kept: Mapping, state_of: Callable, plan: ReplayPlan,
                       start_time: float) -> RebuildReport | None:  # fmt: skip
    """The replay of a log (partly) simulated on another platform; None if it made too few transitions."""
    cfg: TrainConfig = trainer.config
    log: DecisionLog = trainer.decisions
    end, workers = int(kept["step"]), cfg.num_workers
    stored = {kind: int(n) for kind, n in kept["stored"].items()}
    needed = {kind: min(n, cfg.buffer_size) for kind, n in stored.items()}
    replays = _start_workers(cfg, plan, log)
    newest: dict[str, deque] = {kind: deque(maxlen=n) for kind, n in needed.items()}
    replayed = realigned = 0
    try:
        for t in range(min(w.start_step for w in replays), end):
            w = replays[t % workers]
            if t < w.start_step:
                continue
            logged_start = w.upcoming[0] if w.upcoming and w.upcoming[0].step == t else None
            if w.idle and logged_start is None:
                continue  # the replay's episode is over; this logged action was taken in the log's longer one
            replayed += 1
            result = w.result
            if not w.idle and not (w.first and w.runner.episode > 0):
                for transition in _close_transitions(w, result, state_of):
                    if t > plan.threshold:
                        newest[trainer.policy.agent_types[transition.agent]].append(transition)
                w.returns += sum(result.rewards.values())
                if result.done:
                    w.stitcher.reset()
                    w.returns = 0.0
                    result = result.next_episode
                    if logged_start is None:  # ended before the log's episode did: wait for the log's next start
                        w.idle, w.result = True, result
                        w.runner.finished = None  # a snapshot is the new episode's start, not the ended one
                        realigned += 1
                        continue
            if logged_start is not None:
                w.upcoming.pop(0)
                if result.episode != logged_start.episode:  # the log's episode ended here, the replay's had not:
                    w.stitcher.reset()  # cut it, its open macro-actions unstored
                    w.returns = 0.0
                    realigned += 1
                    w.runner.episode = logged_start.episode
                    result = w.runner.reset()
                w.idle = False
            w.first = False
            _take_logged_action(w, result, log, t, state_of)
    except BaseException:
        for w in replays:
            w.runner.close()
        raise
    if any(len(newest[kind]) < n for kind, n in needed.items()):
        for w in replays:
            w.runner.close()
        return None
    # The newest transitions take the run's last indices, so the FIFO's write position (kept) is where it was.
    rows = {}
    for kind, transitions in newest.items():
        first = stored[kind] - len(transitions)
        by_slot = {(first + i) % cfg.buffer_size: tr for i, tr in enumerate(transitions)}
        rows[kind] = [by_slot[s] for s in range(len(by_slot))]
    differing = _install(trainer, kept, replays, rows)
    return RebuildReport(replayed, {k: len(v) for k, v in rows.items()}, differing,
                         time.perf_counter() - start_time, False, realigned,
                         tuple(w.acted for w in replays))  # fmt: skip


def _install(trainer: Any, kept: Mapping, replays: list[_Worker], rows: dict[str, list[MacroTransition]]) -> dict:
    """Fill the buffers with ``rows`` (slot order) and hand the replayed episodes to the trainer's env pool;
    returns, by type, how many slots' digests differ from the recorded ones."""
    differing = {}
    for kind, learner in trainer.policy.learners.items():
        kind_rows = rows.get(kind, [])
        for chunk in range(0, len(kind_rows), 256):
            add_transitions(learner.buffer, kind_rows[chunk : chunk + 256])
        learner.buffer.writer.load_state_dict(dict(kept["writers"][kind]))
        ring = trainer.digests[kind]
        ring.values[:] = 0
        ring.write(0, kind_rows)
        recorded = kept["digests"][kind].numpy()
        differing[kind] = int(np.count_nonzero(ring.values[: len(recorded)] != recorded))
    trainer.stitchers = [w.stitcher for w in replays]
    trainer.returns = [w.returns for w in replays]
    snapshots = [w.runner.snapshot() for w in replays]
    for w in replays:
        w.runner.close()
    trainer.held = list(trainer.pool.restore(snapshots))
    trainer.in_flight = [False] * len(replays)
    return differing


def new_segment(step: int) -> dict:
    """A lineage entry: this machine, its CPU and numerics platform, the commit, from ``step`` on."""
    return {"machine": machine_id(), "cpu": cpu_model(), "platform": numerics_platform(),
            "commit": git_commit()["commit"] or "", "from_step": int(step), "to_step": int(step)}  # fmt: skip
