"""What a foraging team's Q-network has learnt, read off its Q-maps on one shared set of states.

A cheap probe of a lifting run (docs/reproduction.md): it needs no training, only the run's kept state (or a policy
snapshot of a run folder) and a few hundred seeded random-policy decisions of its experiment, the same states for
every source (collected by a random policy that lifts at a visible object half the time, so that carrying
states are common). For each state of a ready robot it asks two questions the reward answers:

- **carrying**: a carried object earns 2 per metre it comes nearer the receptacle (the partial reward), so a
  network that has learnt the carry values its move channel (0) higher the nearer a target is to the receptacle:
  the rank correlation of channel 0 with minus the receptacle distance over the floor pixels is near 1;
- **not carrying**: the lift channel (1) pays only where an object lies, so a network that has learnt to lift
  peaks channel 1 at the objects: the contrast (the maximum over each object and 3 pixels around it, minus the
  floor's median, in standard deviations of the floor; a maximum of noise is above 0 too, so compare it with an
  untrained network's, ``--untrained``) is well above the untrained network's.

A pushing team (one move channel, no lift) has no carrying state; it is asked the second question on its move
channel instead (**push contrast**: a pusher earns its partial reward by driving into objects, so a network that has
learnt to push peaks channel 0 at and just around the objects), and its states are collected by a random policy that
drives at a visible object half the time.

It also reports where the greedy action goes (its channel and its distance from the robot). An untrained network's
rank correlation is about 0; a collapsed team's dithering (short greedy moves, many lifts) shows in the greedy
columns.

    python -m benchmarks.qmap_probe SOURCE ... [--decisions 600] [--seed 1234] [--pictures P.png] [--json F]

A source is a kept-state folder (``kept_state.pt``: its online networks) or a run folder's policy snapshot
(``policies/policy_<step>.pt``). Every source must be of one experiment; each is read with the networks of this
checkout (a kept state's own commit is not required: nothing is resumed).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from benchmarks.probe_states import CENTRE
from benchmarks.probe_states import carrying as carries
from sim_env.cli import bounded_int

FLOOR, OBJECT = 1 / 8, 4 / 8  # overhead channel values (sim_env.observation.observer)
LIFT_REACH_PX = 3  # a lift's trigger zone starts about 2.2 cm (2 px at 96 px per metre) before an object's face


@dataclass(frozen=True)
class ProbeState:
    """One ready robot's state, as the learner stores it, and what the probe needs to know about it."""

    agent: str
    state: np.ndarray  # (C, 96, 96)
    carrying: bool


@dataclass(frozen=True)
class SourceSummary:
    """One network's answers over the shared states (medians over states)."""

    source: str
    step: int
    carrying_states: int
    empty_states: int
    carry_rank_correlation: float  # channel 0 against minus the receptacle distance, carrying states
    empty_rank_correlation: float  # the same on states without a carried object (no partial reward there)
    lift_object_contrast: float  # channel 1's peak at each object against the floor (lift_contrast); lifting teams
    push_object_contrast: float  # the same on channel 0, for teams without a lift channel (pushers); else nan
    greedy_lift_fraction: float  # greedy actions on channel 1
    greedy_distance_px: float  # median distance of the greedy target from the robot, pixels (96 per metre)


def collect_states(config, decisions: int, seed: int) -> list[ProbeState]:
    """``decisions`` ready-robot states of ``config``'s experiment under a seeded random policy that lifts (or, in
    a team without a lift, drives) at a visible object half the time."""
    from marl_agents.trainer import make_env

    env = make_env(config)
    names = list(env.channel_names())
    overhead, agents_channel = names.index("overhead"), names.index("agents")
    rng = np.random.default_rng(seed)
    states: list[ProbeState] = []
    observations, infos = env.reset(seed=seed)
    episode = 0
    while len(states) < decisions:
        actions = {}
        for agent in env.agents:
            if infos[agent]["ready"]:
                obs = np.asarray(observations[agent], dtype=np.float32)
                n = env.action_space(agent).n
                carrying = bool(carries(obs[None], agents_channel, env.agent_type(agent))[0])
                if (obs[overhead] == FLOOR).any():
                    states.append(ProbeState(agent, obs.copy(), carrying))
                actions[agent] = _collecting_action(obs, overhead, carrying, n, rng)
        observations, _, terminations, truncations, infos = env.step(actions)
        if not env.agents or all(terminations.values()) or all(truncations.values()):
            episode += 1
            observations, infos = env.reset(seed=seed + episode)
    env.close()
    return states[:decisions]


def _collecting_action(obs: np.ndarray, overhead: int, carrying: bool, n: int, rng: np.random.Generator) -> int:
    """Uniform over the action map, except that a robot that carries nothing lifts at a visible object half the time:
    a uniform policy alone seldom carries (about 4 objects per 1000 decisions), and carrying states are half of
    what the probe asks about. A robot without a lift channel drives at a visible object half the time instead (the
    states where a pusher pushes)."""
    size = obs.shape[-1]
    objects = np.flatnonzero(obs[overhead] == OBJECT)
    if not carrying and objects.size and rng.random() < 0.5:
        target = int(rng.choice(objects))
        return size * size + target if n > size * size else target  # channel 1 (lift) or 0 (move) at that pixel
    return int(rng.integers(n))


def load_source(path: Path):
    """(config, policy on the CPU, step) of a kept-state folder or a policy snapshot."""
    import torch

    from marl_agents.checkpoint import CheckpointError, load_checked
    from marl_agents.config import from_dict
    from marl_agents.kept_state import KEPT_NAME, unpack_tensors
    from marl_agents.policy import TeamPolicy
    from marl_agents.trainer import make_env

    path = Path(path)
    if path.is_dir() and (path / KEPT_NAME).is_file():
        kept = load_checked(path / KEPT_NAME, kind="kept")
        config = from_dict(kept["config"]).replace(device="cpu")
        policy = TeamPolicy(make_env(config), config, torch.device("cpu"))
        states = unpack_tensors(kept["learners"], kept["tensors"])
        for kind, learner in policy.learners.items():
            learner.load_state_dict(states[kind])
            learner.sync_acting()  # the online network is what has been learnt so far
        return config, policy, int(kept["step"])
    if path.is_file():
        payload = load_checked(path, kind="policy")
        config = from_dict(payload["config"]).replace(device="cpu")
        policy = TeamPolicy(make_env(config), config, torch.device("cpu"))
        policy.load_policy_state_dict(payload["policy"])
        return config, policy, int(payload.get("step", -1))
    raise CheckpointError(f"{path} is neither a kept-state folder ({KEPT_NAME}) nor a policy snapshot file")


def _rank_correlation(a: np.ndarray, b: np.ndarray) -> float:
    from scipy.stats import spearmanr

    if a.size < 3 or np.ptp(a) == 0 or np.ptp(b) == 0:
        return float("nan")
    return float(spearmanr(a, b).statistic)


def lift_contrast(q_lift: np.ndarray, floor: np.ndarray, objects: np.ndarray, reach_px: int = LIFT_REACH_PX) -> float:
    """How far the lift channel peaks at each visible object above the floor: per object, the maximum of ``q_lift``
    over the object and ``reach_px`` pixels around it, minus the floor's median, in the floor's standard deviations,
    averaged over the objects. A lift triggers only for targets between about 2 cm before an object's near face and
    its centre (the near face depends on the approach), hence the maximum over the neighbourhood, not the mean."""
    import cv2

    spread = float(q_lift[floor].std())
    if not spread:
        return float("nan")
    count, labels = cv2.connectedComponents(objects.astype(np.uint8))
    kernel = np.ones((2 * reach_px + 1, 2 * reach_px + 1), np.uint8)
    base = float(np.median(q_lift[floor]))
    peaks = []
    for label in range(1, count):
        zone = cv2.dilate((labels == label).astype(np.uint8), kernel).astype(bool) & (floor | objects)
        peaks.append((float(q_lift[zone].max()) - base) / spread)
    return float(np.mean(peaks))


def state_answers(q: np.ndarray, state: np.ndarray, names: Sequence[str]) -> dict[str, float]:
    """The probe's measures for one state's Q-maps ``q`` (channels, 96, 96)."""
    overhead = state[list(names).index("overhead")]
    distance = state[list(names).index("receptacle_distance")]
    floor, objects = overhead == FLOOR, overhead == OBJECT
    answers = {"rank_correlation": _rank_correlation(q[0][floor], -distance[floor])}
    if objects.any():  # the channel that acts on objects: the lift, or a pusher's only (move) channel
        key = "lift_contrast" if q.shape[0] > 1 else "push_contrast"
        answers[key] = lift_contrast(q[1 if q.shape[0] > 1 else 0], floor, objects)
    channel, row, col = np.unravel_index(int(q.argmax()), q.shape)
    answers["greedy_lift"] = float(channel == 1)
    answers["greedy_distance_px"] = float(np.hypot(row - CENTRE, col - CENTRE))
    return answers


def untrained_source(config, network: str, seed: int):
    """(config, policy, 0): a freshly initialised network of ``network`` for ``config``'s team, the probe's zero."""
    import torch

    from marl_agents.policy import TeamPolicy
    from marl_agents.trainer import make_env

    torch.manual_seed(seed)
    config = config.replace(network=network, device="cpu")
    return config, TeamPolicy(make_env(config), config, torch.device("cpu")), 0


def probe(source: str, loaded: tuple, states: Sequence[ProbeState]) -> tuple[SourceSummary, np.ndarray]:
    config, policy, step = loaded
    from marl_agents.trainer import make_env

    env = make_env(config)
    names = list(env.channel_names())
    env.close()
    qs = np.concatenate([policy.learner(s.agent).q_values(np.stack([s.state])).numpy() for s in states])
    per_state = [state_answers(q, s.state, names) for q, s in zip(qs, states, strict=True)]

    def median(key: str, carrying: bool | None) -> float:
        values = [a[key] for a, s in zip(per_state, states, strict=True)
                  if key in a and (carrying is None or s.carrying == carrying) and np.isfinite(a[key])]  # fmt: skip
        return float(np.median(values)) if values else float("nan")

    summary = SourceSummary(
        source=str(source), step=step, carrying_states=sum(s.carrying for s in states),
        empty_states=sum(not s.carrying for s in states),
        carry_rank_correlation=median("rank_correlation", True),
        empty_rank_correlation=median("rank_correlation", False),
        lift_object_contrast=median("lift_contrast", False),
        push_object_contrast=median("push_contrast", False),
        greedy_lift_fraction=float(np.mean([a["greedy_lift"] for a in per_state])),
        greedy_distance_px=median("greedy_distance_px", None),
    )  # fmt: skip
    return summary, qs


def pictures(states: Sequence[ProbeState], qs_by_source: dict[str, np.ndarray], names: Sequence[str], path: Path,
             per_kind: int = 2) -> None:  # fmt: skip
    """A grid: for ``per_kind`` carrying and empty states, the overhead map, then each source's channels 0 and 1 (a
    pusher's only channel, 0, once)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    chosen = [i for i, s in enumerate(states) if s.carrying][:per_kind]
    chosen += [i for i, s in enumerate(states) if not s.carrying][: 2 * per_kind - len(chosen)]  # pushers: all empty
    channels = min(2, next(iter(qs_by_source.values())).shape[1])  # every source is of one experiment
    columns = 1 + channels * len(qs_by_source)
    fig, axes = plt.subplots(len(chosen), columns, figsize=(1.8 * columns, 1.9 * len(chosen)), squeeze=False)
    overhead = list(names).index("overhead")
    for r, i in enumerate(chosen):
        axes[r][0].imshow(states[i].state[overhead], cmap="gray", vmin=0, vmax=1)
        axes[r][0].set_title("carrying" if states[i].carrying else "not carrying", fontsize=7)
        for k, (name, qs) in enumerate(qs_by_source.items()):
            for c in range(channels):
                ax = axes[r][1 + channels * k + c]
                ax.imshow(qs[i][c], cmap="viridis")
                if r == 0:
                    ax.set_title(f"{Path(name).name}\nchannel {c}", fontsize=6)
    for ax in axes.flat:
        ax.set_xticks([])
        ax.set_yticks([])
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.qmap_probe", description=__doc__.splitlines()[0])
    parser.add_argument("sources", nargs="+", type=Path, help="kept-state folders or policy snapshot files")
    parser.add_argument("--decisions", type=bounded_int(1, 100_000), default=600, help="states to probe")
    parser.add_argument("--seed", type=int, default=1234, help="the random policy's and the episodes' seed")
    parser.add_argument("--pictures", type=Path, help="write a PNG of some states' Q-maps")
    parser.add_argument("--json", type=Path, help="write the summaries as JSON")
    parser.add_argument(
        "--untrained",
        nargs="*",
        default=[],
        metavar="NETWORK",
        help="also probe a freshly initialised network of each name (the measures' zero)",
    )
    args = parser.parse_args(argv)
    import torch

    from marl_agents.checkpoint import CheckpointError

    torch.set_num_threads(1)  # a probe beside trainings: one thread, deliberately
    try:
        loaded = {str(s): load_source(s) for s in args.sources}
    except CheckpointError as exc:
        print(f"qmap_probe: {exc}", file=sys.stderr)
        return 2
    experiments = {config.experiment for config, _, _ in loaded.values()}
    if len(experiments) != 1:
        print(f"qmap_probe: the sources are of several experiments ({', '.join(sorted(experiments))}); "
              "probe one experiment at a time", file=sys.stderr)  # fmt: skip
        return 2
    config = next(iter(loaded.values()))[0]
    from marl_agents.networks import NETWORKS
    from marl_agents.trainer import make_env

    for network in args.untrained:
        if network not in NETWORKS:
            print(f"qmap_probe: unknown network {network!r} (known: {', '.join(sorted(NETWORKS))})", file=sys.stderr)
            return 2
        loaded[f"untrained {network}"] = untrained_source(config, network, args.seed)

    names = list(make_env(config).channel_names())
    if "receptacle_distance" not in names:
        print(f"qmap_probe: {config.experiment} has no receptacle (a foraging experiment is needed)", file=sys.stderr)
        return 2
    states = collect_states(config, args.decisions, args.seed)
    summaries, qs_by_source = [], {}
    print("| source | step | carrying / empty states | carry rank corr. | empty rank corr. | lift contrast "
          "| push contrast | greedy lifts | greedy distance (px) |\n|---|---|---|---|---|---|---|---|---|")  # fmt: skip
    for source, source_loaded in loaded.items():
        summary, qs = probe(source, source_loaded, states)
        summaries.append(summary)
        qs_by_source[source] = qs
        print(f"| {source} | {summary.step} | {summary.carrying_states} / {summary.empty_states} "
              f"| {summary.carry_rank_correlation:.2f} | {summary.empty_rank_correlation:.2f} "
              f"| {summary.lift_object_contrast:.2f} | {summary.push_object_contrast:.2f} "
              f"| {summary.greedy_lift_fraction:.0%} "
              f"| {summary.greedy_distance_px:.1f} |", flush=True)  # fmt: skip
    if args.pictures:
        pictures(states, qs_by_source, names, args.pictures)
    if args.json:
        args.json.write_text(json.dumps({"experiment": config.experiment, "decisions": args.decisions,
                                         "seed": args.seed, "sources": [asdict(s) for s in summaries]},
                                        indent=1) + "\n")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
