"""One inspected episode: an env, the policy it acts with, the agents you steer, and the pictures of its state.

``InspectorSession`` knows nothing of the web: the server calls it from worker threads (one session per browser
page, each behind its own lock), and tests call it directly. One ``step()`` is one decision of the env: the ready agent
acts by the session's policy; an agent you took over acts only by ``click()`` on its map.
"""

from __future__ import annotations

import io
import numbers
import threading
from collections import deque
from collections.abc import Callable
from types import EllipsisType
from typing import Any

import numpy as np

from marl_agents.errors import InspectorError
from marl_agents.inspector.pictures import action_map_image, frame_image, from_png, png
from marl_agents.inspector.sources import RANDOM, Source
from marl_agents.qmaps import colour_bar, q_map_image
from sim_env.infos import agent_stats, intention_path, reward_terms, team_stats
from sim_env.rendering import observation_image

MAX_FRAMES = 1000  # the GIF holds the latest decisions of the episode, one frame (about 20 kB as PNG) each
Q_TILE_PX = 288
# What channel 1 does, by robot type (channel 0 is always "move"); a type not listed reads "move, then act".
ACT_LABELS = {"lifting": "move, then lift / drop", "throwing": "move, then throw", "rescue": "move, then rescue"}


def _check_int(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise InspectorError(f"{name} must be an integer, got {value!r}")
    return int(value)


class InspectorSession:
    """An env stepped one decision at a time, with the state the page shows. Not thread-safe: hold ``lock``."""

    def __init__(self, source: Source, seed: int = 0):
        self.source = source
        self.lock = threading.Lock()
        self.env = source.make_env()
        self.agents = tuple(self.env.possible_agents)
        self.channels = tuple(self.env.channel_names())
        size = int(self.env.observation_space(self.agents[0]).shape[-1])
        self.map_size = size
        self.action_channels = {a: int(self.env.action_space(a).n) // (size * size) for a in self.agents}
        self.policy = source.policies[0]
        self.epsilon = source.epsilon
        self.manual: set[str] = set()
        self.follow: str | None = None  # None: follow whichever agent is ready
        self.version = 0
        self.closed = False
        self.reset(seed)

    # -- episode ---------------------------------------------------------------------------------------------------
    def reset(self, seed: int) -> None:
        """A new episode from ``seed`` (the env's reset seed; the policy's random draws restart from it too)."""
        seed = _check_int("seed", seed)
        if seed < 0:
            raise InspectorError(f"seed must be a non-negative integer, got {seed}")
        self.seed = seed
        self.rng = np.random.default_rng(seed)
        self.observations, self.infos = self.env.reset(seed=seed)
        self.decisions = 0
        self.outcome: str | None = None
        self.last_action: dict[str, dict[str, Any]] = {}
        self.last_rewards: dict[str, dict[str, float]] = {}
        self.frames: deque[bytes] = deque(maxlen=MAX_FRAMES)
        self._changed()

    @property
    def ready(self) -> str | None:
        return next((a for a, info in self.infos.items() if info["ready"]), None) if self.outcome is None else None

    @property
    def selected(self) -> str:
        """The followed agent: the chosen one, else the ready one, else the last to have decided."""
        if self.follow is not None:
            return self.follow
        if self.ready is not None:
            return self.ready
        latest = max(self.last_action.items(), key=lambda item: item[1]["decision"], default=None)
        return latest[0] if latest else self.agents[0]

    def step(self) -> None:
        """One decision: the ready agent acts by the session's policy (refused when it is yours to steer)."""
        agent = self._require_turn()
        if agent in self.manual:
            raise InspectorError(f"{agent} is under your control: click a pixel of its map to choose its action, or "
                                 "hand it back to the policy")  # fmt: skip
        self._apply(agent, self._policy_action(agent), by=self.policy)

    def click(self, agent: str, channel: int, row: int, col: int) -> None:
        """The ready ``agent`` takes the action of pixel (row, col) on ``channel`` (0: move, 1: move, then act);
        from now on it is under your control until handed back."""
        self._check_agent(agent)
        channel, row, col = (_check_int(n, v) for n, v in (("channel", channel), ("row", row), ("col", col)))
        size = self.map_size
        if not (0 <= row < size and 0 <= col < size):
            raise InspectorError(f"the click at row {row}, col {col} is outside {agent}'s {size} x {size} action map")
        labels = self.channel_labels(agent)
        if not 0 <= channel < len(labels):
            valid = ", ".join(f"{i}: {label}" for i, label in enumerate(labels))
            raise InspectorError(f"{agent} has no action channel {channel}; its channels are {valid}")
        ready = self._require_turn()
        if agent != ready:
            raise InspectorError(f"{agent} is busy with its macro-action; only the ready agent ({ready}) can be given "
                                 "an action now")  # fmt: skip
        self.manual.add(agent)
        self._apply(agent, (channel * size + row) * size + col, by="you")

    def _require_turn(self) -> str:
        if self.outcome is not None:
            raise InspectorError(f"the episode is over ({self.outcome}); reset to start another")
        ready = self.ready
        if ready is None:  # the env flags one agent ready at every step of a running episode
            raise InspectorError("no agent is ready to decide")
        return ready

    def _policy_action(self, agent: str) -> int:
        if self.policy == RANDOM:
            return int(self.rng.integers(self.env.action_space(agent).n))
        with self.source.policy_lock:
            return self.source.policy.act(agent, self.observations[agent], self.infos[agent], self.epsilon, self.rng,
                                          ground_truth_intention=False)  # fmt: skip

    def _apply(self, agent: str, action: int, by: str) -> None:
        self.observations, _, terminations, truncations, self.infos = self.env.step({agent: action})
        self.decisions += 1
        channel, rest = divmod(action, self.map_size * self.map_size)
        row, col = divmod(rest, self.map_size)
        self.last_action[agent] = {"channel": channel, "row": row, "col": col, "by": by, "decision": self.decisions}
        if any(terminations.values()):
            self.outcome = "terminated: every object is gathered or rescued"
        elif any(truncations.values()):
            self.outcome = "truncated: the inactivity cutoff or max_cycles"
        for name, info in self.infos.items():
            # What an agent earned for a decision is delivered when it is ready again, or at the episode's end.
            if name in self.last_action and (info["ready"] or self.outcome is not None):
                self.last_rewards[name] = reward_terms(info)
        self._changed()

    # -- settings --------------------------------------------------------------------------------------------------
    def configure(self, follow: str | EllipsisType | None = ..., policy: str | None = None,
                  epsilon: float | None = None, manual: dict[str, bool] | None = None) -> None:  # fmt: skip
        """Change what is followed (``None``: the ready agent; ``...``: unchanged), the policy, epsilon, or hand agents
        to you (``manual={agent: True}``) and back. Everything is checked before anything changes."""
        if follow not in (None, ...):
            self._check_agent(follow)
        if policy is not None and policy not in self.source.policies:
            raise InspectorError(f"unknown policy {policy!r}; valid here: {', '.join(self.source.policies)}")
        if epsilon is not None and (isinstance(epsilon, bool) or not isinstance(epsilon, numbers.Real)
                                    or not 0.0 <= epsilon <= 1.0):  # fmt: skip
            raise InspectorError(f"epsilon must be a number in [0, 1], got {epsilon!r}")
        for agent in manual or {}:
            self._check_agent(agent)
        if follow is not ...:
            self.follow = follow
        self.policy = policy or self.policy
        self.epsilon = self.epsilon if epsilon is None else float(epsilon)
        for agent, yours in (manual or {}).items():
            (self.manual.add if yours else self.manual.discard)(agent)
        self._changed(record=False)

    def _check_agent(self, agent: Any) -> None:
        if agent not in self.agents:
            raise InspectorError(f"unknown agent {agent!r}; agents are: {', '.join(self.agents)}")

    def channel_labels(self, agent: str) -> list[str]:
        labels = ["move", ACT_LABELS.get(self.env.agent_type(agent), "move, then act")]
        return labels[: self.action_channels[agent]]

    # -- views -----------------------------------------------------------------------------------------------------
    def _changed(self, record: bool = True) -> None:
        self.version += 1
        self._pictures: dict[str, bytes] = {}
        self._q: dict[str, np.ndarray] = {}
        if record:
            self.frames.append(self.picture("frame"))

    def q_values(self, agent: str) -> np.ndarray | None:
        """The trained policy's Q-map (C, 96, 96) for the agent's current observation; None without a policy."""
        if self.source.policy is None:
            return None
        if agent not in self._q:
            policy = self.source.policy
            with self.source.policy_lock:
                state = policy.acting_state(agent, self.observations[agent], self.infos[agent], ground_truth=False)
                self._q[agent] = policy.learner(agent).q_values(state[None])[0].cpu().numpy()
        return self._q[agent]

    def greedy(self, agent: str) -> dict[str, Any] | None:
        q = self.q_values(agent)
        if q is None:
            return None
        channel, row, col = (int(i) for i in np.unravel_index(int(q.argmax()), q.shape))
        return {"channel": channel, "row": row, "col": col, "q": float(q[channel, row, col]),
                "range": [float(q.min()), float(q.max())]}  # fmt: skip

    def _last_on_this_map(self, agent: str) -> dict[str, Any] | None:
        # A busy agent's observation is the one it decided on, so its last action belongs on this map.
        return self.last_action.get(agent) if not self.infos[agent]["ready"] or self.outcome else None

    def picture(self, name: str) -> bytes:
        """PNG bytes of one panel of the followed agent (cached until the state changes); ``picture_names()``."""
        if name not in self._pictures:
            drawers = self._drawers()
            if name not in drawers:
                hint = "" if self.source.policy is not None else " (the Q-maps need a trained run)"
                raise InspectorError(f"no picture {name!r}{hint}; pictures here are: {', '.join(drawers)}")
            self._pictures[name] = png(drawers[name](self.selected))
        return self._pictures[name]

    def picture_names(self) -> tuple[str, ...]:
        return tuple(self._drawers())

    def _drawers(self) -> dict[str, Callable[[str], np.ndarray]]:
        drawers = {"scene": lambda agent: self.env.render(), "observation": self._observation_picture,
                   "action_map": self._action_map, "frame": self._frame}  # fmt: skip
        if self.source.policy is not None:
            drawers["q_scale"] = lambda agent: colour_bar(*self._q_range(agent), Q_TILE_PX)
            for c in range(max(self.action_channels.values())):
                drawers[f"q{c}"] = lambda agent, c=c: self._q_picture(agent, c)
        return drawers

    def _observation_picture(self, agent: str) -> np.ndarray:
        return observation_image(self.observations[agent], self.channels)

    def _action_map(self, agent: str) -> np.ndarray:
        last, greedy = self._last_on_this_map(agent), self.greedy(agent)
        return action_map_image(self.observations[agent], self.channels, (last["row"], last["col"]) if last else None,
                                (greedy["row"], greedy["col"]) if greedy else None)  # fmt: skip

    def _frame(self, agent: str) -> np.ndarray:
        q = self.q_values(agent)
        if q is None:
            return frame_image(self.env.render(), agent, None, None, self._action_map(agent))
        return frame_image(self.env.render(), agent, q, int(q.argmax()), None)  # the greedy pixel marked

    def _q_range(self, agent: str) -> tuple[float, float]:
        q = self.q_values(agent)
        return float(q.min()), float(q.max())

    def _q_picture(self, agent: str, channel: int) -> np.ndarray:
        q = self.q_values(agent)
        if channel >= q.shape[0]:
            raise InspectorError(f"{agent} has {q.shape[0]} action channel(s); there is no Q-map q{channel}")
        return q_map_image(q, int(q.argmax()), Q_TILE_PX, channel=channel, value_range=self._q_range(agent))

    def episode_gif(self) -> bytes:
        """The episode so far (its latest ``MAX_FRAMES`` states), 8 frames a second."""
        import imageio.v2 as imageio

        buffer = io.BytesIO()
        imageio.mimsave(buffer, [from_png(f) for f in self.frames], format="GIF", duration=1000 / 8, loop=0)
        return buffer.getvalue()

    def state(self) -> dict[str, Any]:
        """Everything the page shows as text, JSON-ready."""
        selected = self.selected
        info = self.infos[selected]
        agents = []
        for a in self.agents:
            path = intention_path(self.infos[a])
            agents.append({
                "name": a, "type": self.env.agent_type(a), "ready": a == self.ready, "yours": a in self.manual,
                "channels": self.channel_labels(a), "last_action": self.last_action.get(a),
                # The broadcast path starts at the robot's position at its decision and ends at the selected point.
                "start": path[0].tolist() if len(path) else None, "target": path[-1].tolist() if len(path) else None,
                "stats": agent_stats(self.infos[a]),
            })  # fmt: skip
        team = team_stats(info)
        return {
            "label": self.source.label, "policies": list(self.source.policies), "policy": self.policy,
            "epsilon": self.epsilon, "seed": self.seed, "version": self.version, "decisions": self.decisions,
            "ticks": team["simulated_ticks"], "team": team, "outcome": self.outcome, "ready": self.ready,
            "selected": selected, "follow": self.follow, "agents": agents, "channel_names": list(self.channels),
            "map_size": self.map_size, "reward_terms": self.last_rewards.get(selected),
            "waiting_for_you": self.ready in self.manual, "greedy": self.greedy(selected),
            "has_q": self.source.policy is not None, "frames": len(self.frames)
        }  # fmt: skip

    def close(self) -> None:
        self.closed = True
        self.env.close()
