"""The PettingZoo ParallelEnv adapter over ``Simulation``.

## Description
A team of mobile manipulators (lifting, pushing, throwing or rescue robots) in one of six rooms either forages
(brings 4.4 cm objects into the receptacle in the top-right corner) or searches and rescues (finds objects and
rescues them). Robots act asynchronously with macro-actions: each selects a pixel of its egocentric 1 m x 1 m
spatial action map and drives there along a shortest path, optionally ending with its end-effector action.

## Action Space
``Discrete(C * 96 * 96)`` per agent, index order (channel, row, col); C = 1 for pushing robots (move) and 2 for the
others (channel 1: move, then lift / drop, throw or rescue). Row 0 is ahead of the robot; it sits at the centre.

## Observation Space
``Box(low, high, (C_obs, 96, 96), float32)``, channel-first, egocentric (the agent at the centre facing up); the
channel order is ``env.channel_names(agent)``: overhead map, agent map, shortest-path distance to the receptacle
(foraging only), shortest-path distance from the agent, then the intention inputs the config asks for: a history
map, the spatial intention map (``intention="ramp"``, the paper's method, or ``binary`` / ``line`` / ``circle``), and
the baselines' per-agent channels (``intention_channels="spatial"`` or ``"nonspatial"``). Values lie in [0, 1]
(the non-spatial channels in [-1, 1]). With ``predicted_intention=True`` the intention map is left out and returned as
``infos[agent]["intention_target"]`` (96 x 96), the target of a predicting network.

## Rewards
Named terms (``infos[agent]["reward_<term>"]``, grouped by ``sim_env.infos.reward_terms``): success +1 per object
gathered or rescued, partial 2.0 x the decrease of an object's shortest-path distance to the receptacle, obstacle
collision -0.25, robot collision -1, pointless drop -0.25. What an agent earns between two of its decisions is
delivered when it is ready again (or at episode end).

## Infos
Flat keys of fixed types and shapes on every step, so that batching tools (TorchRL's ``PettingZooWrapper``,
PettingZoo's seed tests, vector envs) take them as they are: ``ready`` (bool), ``duration`` (ticks since the agent's
previous decision), ``intention`` (float32 (64, 2) broadcast path, world frame, zero-padded) with
``intention_length``, ``reward_<term>`` for each named term, ``agent_<stat>`` (objects, obstacle_collisions,
robot_collisions, reward) and ``team_<stat>`` (objects_gathered, obstacle_collisions, robot_collisions,
simulated_ticks, decisions); with a ``communication`` config, what the agent received (``received_intention`` with
its length and age per sender, ``messages_received``, ``messages_lost``). ``sim_env.infos`` lists them and gives the
grouped views (``team_stats(info)``, ``reward_terms(info)``, ``agent_stats(info)``, ``intention_path(info)``,
``received_paths(info)``).

## Starting State
Random layout offsets, objects and robots per the layout's spawn rules (objects and robots on opposite sides of
dividers and door walls), random headings, settled physics. The first agent is ready; the others follow in
zero-tick steps.

## Episode End
Terminated when every object is removed. Truncated after 100 decisions per robot in a row without any object
removed (the inactivity cutoff), or after ``max_cycles`` steps if given. The last step's observations are every
agent's view of the final state.

## Arguments
``team``, ``layout``, ``task``, ``intention``, ``intention_channels``, ``history``, ``predicted_intention``,
``communication`` (the radio between broadcasts and receivers; None is the paper's perfect one),
``partial_observations``, ``inactivity_cutoff_per_robot``, ``max_cycles``, ``rewards``, ``render_mode``; or a
paper experiment name as the first argument.

## Version History
- v2: infos are flat with fixed keys, types and shapes (v1 nested ``reward_terms``, ``agent_stats`` and ``team``
  dicts and NaN-padded the intention, which batching tools and PettingZoo's seed tests cannot take).
- v1: a move that touches an obstacle and another robot in the same tick is penalised for both and counts both
  (v0 gave only the robot collision).
- v0: initial release (ground-truth observations, intention inputs).
"""

from __future__ import annotations

import numbers
import pickle
import warnings
from collections.abc import Mapping
from typing import Any, ClassVar

import gymnasium
import numpy as np
from pettingzoo import ParallelEnv

from sim_env.config import EnvConfig
from sim_env.errors import (
    ActionTypeError,
    EpisodeOverError,
    IgnoredOptionsWarning,
    InvalidActionError,
    InvalidArgumentError,
    ResetNeededError,
)
from sim_env.geometry.grid import MapGrid
from sim_env.infos import AGENT_STATS, INTENTION_TARGET, MAX_INTENTION_WAYPOINTS, TEAM_STATS, pack_intention
from sim_env.intention.channel import simplify_path
from sim_env.layouts import LAYOUTS
from sim_env.observation.observer import Observer
from sim_env.profiling import Profiler
from sim_env.rendering import Renderer
from sim_env.robots.robot import RobotState
from sim_env.simulation.loop import Simulation
from sim_env.tasks.rewards import REWARD_TERMS
from sim_env.tasks.task import TASKS

RENDER_MODES = ("rgb_array", "human")


class SpatialIntentionParallelEnv(ParallelEnv):
    """Multi-robot foraging / rescue with asynchronous macro-actions; one step = one decision event."""

    metadata: ClassVar[dict] = {
        "name": "sim_env_v2",
        "render_modes": list(RENDER_MODES),
        "render_fps": 8,
        "is_parallelizable": True,
    }

    def __init__(self, config: EnvConfig, render_mode: str | None = None):
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise InvalidArgumentError(f"unknown render_mode {render_mode!r}; valid: None, {', '.join(RENDER_MODES)}")
        self.config = config
        self.render_mode = render_mode
        self.max_cycles = config.max_cycles
        self.sim = Simulation(config)
        try:
            self.observer = Observer(self.sim)
        except BaseException:
            self.sim.world.close()  # a refused construction leaves no PyBullet client behind
            raise
        self.possible_agents = list(self.sim.names)
        self.agents: list[str] = []
        self._index = {name: i for i, name in enumerate(self.possible_agents)}
        self._agent_types = [kind for kind, count in config.team for _ in range(count)]  # in agent order
        self._channels = self.observer.names
        size = config.action_map_size
        shape = (len(self._channels), size, size)
        low = np.zeros(shape, np.float32)
        low[[i for i, n in enumerate(self._channels) if n.endswith(("_right", "_forward"))]] = -1.0
        self._obs_space = gymnasium.spaces.Box(low, np.ones(shape, np.float32), shape, np.float32)
        self._predicted = config.predicted_intention
        self._action_spaces = {
            name: gymnasium.spaces.Discrete(self.sim.types[group].spec.action_channels * size * size)
            for name, group in zip(self.possible_agents, self._groups(), strict=True)
        }
        rows, cols = _room_grid(config).shape
        self.state_space = gymnasium.spaces.Box(0.0, 1.0, (2, rows, cols), np.float32)
        self._renderer: Renderer | None = None
        self._done = True
        self._steps = 0

    def _groups(self) -> list[int]:
        return [g for g, (_, count) in enumerate(self.config.team) for _ in range(count)]

    # -- spaces ----------------------------------------------------------------------------------------------
    @property
    def profiler(self) -> Profiler:
        """This env's stage timer (``sim_env.profiling``): ``with env.profiler.recording(): ...`` times the stages."""
        return self.sim.profiler

    def observation_space(self, agent: str) -> gymnasium.spaces.Box:
        """The same Box object on every call (spaces are created once)."""
        self._check_agent(agent)
        return self._obs_space

    def action_space(self, agent: str) -> gymnasium.spaces.Discrete:
        self._check_agent(agent)
        return self._action_spaces[agent]

    def channel_names(self, agent: str | None = None) -> tuple[str, ...]:
        """Names of the observation channels, in order (the same for every agent)."""
        if agent is not None:
            self._check_agent(agent)
        return self._channels

    def agent_type(self, agent: str) -> str:
        """The robot type of ``agent`` (``"lifting"``, ``"pushing"``, ``"throwing"`` or ``"rescue"``): what learners
        that keep one policy per robot type group agents by."""
        self._check_agent(agent)
        return self._agent_types[self._index[agent]]

    def _check_agent(self, agent: str) -> None:
        if agent not in self._index:
            raise InvalidActionError(f"unknown agent {agent!r}; agents are: {', '.join(self.possible_agents)}")

    # -- episode ---------------------------------------------------------------------------------------------
    def reset(self, seed: int | None = None, options: dict | None = None):
        """Start an episode. ``seed``: a non-negative integer (or None to continue the current seed's stream).
        ``options``: this env takes none; a non-empty mapping is ignored with an ``IgnoredOptionsWarning``."""
        if seed is not None and (isinstance(seed, bool | np.bool_) or not isinstance(seed, numbers.Integral)
                                 or seed < 0):  # fmt: skip
            raise InvalidArgumentError(f"reset seed must be a non-negative integer or None, got {seed!r}")
        if options is not None and not isinstance(options, Mapping):
            raise InvalidArgumentError(f"reset options must be a mapping or None, got {options!r}")
        if options:
            # Not an error: PettingZoo's API tests pass options={"options": 1} and expect a reset. Not silent either.
            warnings.warn(f"reset ignores the options {sorted(map(str, options))}: this env takes none",
                          IgnoredOptionsWarning, stacklevel=2)  # fmt: skip
        self.sim.reset(None if seed is None else int(seed))
        self.observer.reset()
        self.agents = list(self.possible_agents)
        self._done = False
        self._steps = 0
        # Every agent starts with its real first observation (the reference maps all robots at reset), so the
        # first decisions of the others are not made on blanks.
        self._observations, self._targets = {}, {}
        for r in self.sim.robots:
            self._observations[r.name], self._targets[r.name] = self.observer.observe(r)
        return self._copy_observations(), self._infos(dict.fromkeys(self.agents, self._zero_terms()))

    def step(self, actions: dict[str, Any]):
        """Apply the ready agent's action and run the simulation to the next decision event (or the episode's end).

        ``actions``: agent name to an integer index of its ``Discrete`` space; the ready agent's is required, busy
        agents' are ignored and may be omitted. Returns ``(observations, rewards, terminations, truncations, infos)``
        with every live agent in each; a reward is what the agent earned since its previous decision, delivered when
        it is ready again. ``infos``: see ``sim_env.infos``.
        """
        if self._done:
            raise EpisodeOverError("step() called after the episode ended; call reset() first")
        ready = self.sim.ready
        parsed = self._validate(actions)
        if ready is not None:
            if ready.name not in parsed:
                raise InvalidActionError(f"agent {ready.name!r} is ready and needs an action; got actions for "
                                         f"{sorted(parsed) or 'no agent'}")  # fmt: skip
            self.sim.apply(ready, parsed[ready.name])
        outcome = self.sim.advance()
        self._steps += 1
        truncated = outcome.truncated
        # max_cycles lives here (not in the simulator): it counts env steps, and PettingZoo's tests set it.
        if self.max_cycles is not None and self._steps >= self.max_cycles and not outcome.terminated:
            truncated = True
            for r in self.sim.robots:
                r.stop()
        done = outcome.terminated or truncated
        rewards, terms = {}, {}
        for r in self.sim.robots:
            # A robot's reward is delivered when it decides next (or at the episode's end), never in between.
            t = r.collect_rewards() if done or r is self.sim.ready else self._zero_terms()
            terms[r.name] = t
            rewards[r.name] = float(sum(t.values()))
        if not done:
            self._refresh_ready_observation()
        else:
            # Every agent's final observation is of the end state (a learner may bootstrap a truncated episode).
            for r in self.sim.robots:
                self._observations[r.name], self._targets[r.name] = self.observer.observe(r)
        observations = self._copy_observations()
        infos = self._infos(terms)
        terminations = dict.fromkeys(self.agents, bool(outcome.terminated))
        truncations = dict.fromkeys(self.agents, bool(truncated))
        if done:
            self._done = True
            self.agents = []
        return observations, rewards, terminations, truncations, infos

    def _validate(self, actions: dict[str, Any]) -> dict[str, int]:
        if not isinstance(actions, dict):
            raise ActionTypeError(f"actions must be a dict of agent name -> int, not {type(actions).__name__}")
        parsed = {}
        for agent, action in actions.items():
            if agent not in self._index:
                raise InvalidActionError(f"action for unknown agent {agent!r}; agents are: "
                                         f"{', '.join(self.possible_agents)}")  # fmt: skip
            if isinstance(action, np.ndarray) and action.shape == () and np.issubdtype(action.dtype, np.integer):
                action = action.item()
            if isinstance(action, bool) or not isinstance(action, int | np.integer):
                raise ActionTypeError(f"action for {agent!r} must be an integer index, got {action!r} "
                                      f"({type(action).__name__})")  # fmt: skip
            n = self._action_spaces[agent].n
            if not 0 <= int(action) < n:
                raise InvalidActionError(f"action {int(action)} for {agent!r} is out of range; valid actions are "
                                         f"0..{n - 1} (channel, row, col over {n // 9216} x 96 x 96)")  # fmt: skip
            parsed[agent] = int(action)
        return parsed

    def _refresh_ready_observation(self) -> None:
        ready = self.sim.ready
        if ready is not None:
            self._observations[ready.name], self._targets[ready.name] = self.observer.observe(ready)

    def _copy_observations(self) -> dict[str, np.ndarray]:
        # Copies: observations never share memory between steps or agents.
        return {a: self._observations[a].copy() for a in self.agents}

    @staticmethod
    def _zero_terms() -> dict[str, float]:
        return dict.fromkeys(REWARD_TERMS, 0.0)

    def _infos(self, terms: dict[str, dict[str, float]]) -> dict[str, dict]:
        # Flat keys of fixed types and shapes (sim_env.infos): batching tools take them as they are.
        sim = self.sim
        counts = dict(sim.team_stats, simulated_ticks=sim.ticks, decisions=sim.decisions)
        team = {f"team_{k}": int(counts[k]) for k in TEAM_STATS}
        infos = {}
        for r in sim.robots:
            path = r.intention if r.state is not RobotState.IDLE else r.intention[:0]
            if len(path) > MAX_INTENTION_WAYPOINTS:  # never seen in these rooms; say so rather than hide it
                gymnasium.logger.warn(f"{r.name}'s path has {len(path)} waypoints; infos carry the first "
                                      f"{MAX_INTENTION_WAYPOINTS - 1} and the selected point")  # fmt: skip
                path = np.vstack([path[: MAX_INTENTION_WAYPOINTS - 1], path[-1:]])
            intention, length = pack_intention(path)
            info = {"ready": r is sim.ready, "duration": r.ticks_since_decision, "intention": intention,
                    "intention_length": length}  # fmt: skip
            info.update((f"reward_{k}", float(terms[r.name][k])) for k in REWARD_TERMS)
            info.update((f"agent_{k}", float(r.stats[k]) if k == "reward" else int(r.stats[k])) for k in AGENT_STATS)
            info.update(team)
            if self._predicted:
                info[INTENTION_TARGET] = self._targets[r.name].copy()
            if self.config.communication is not None:
                info.update(self._received_info(r))
            infos[r.name] = info
        return infos

    def _received_info(self, robot) -> dict[str, Any]:
        """What ``robot`` has received, per sender in agent order (``sim_env.infos``: the ``received_*`` keys)."""
        inbox = self.sim.received(robot)
        n = len(inbox)
        paths = np.zeros((n, MAX_INTENTION_WAYPOINTS, 2), np.float32)
        lengths, ages = np.zeros(n, np.int64), np.full(n, -1, np.int64)
        for s, received in enumerate(inbox):
            if received is None:
                continue
            ages[s] = received.age
            if received.broadcast is not None:
                path = simplify_path(received.broadcast.path, MAX_INTENTION_WAYPOINTS)
                paths[s, : len(path)], lengths[s] = path, len(path)
        channel = self.sim.channel
        return {"received_intention": paths, "received_intention_length": lengths, "received_intention_age": ages,
                "messages_received": int(channel.delivered[robot.index]),
                "messages_lost": int(channel.lost[robot.index])}  # fmt: skip

    # -- extras ----------------------------------------------------------------------------------------------
    def state(self) -> np.ndarray:
        """Global ground-truth overhead and agent maps (2, H, W) in [0, 1], for centralised critics (state_space)."""
        self._require_episode("state")
        return self.observer.state()

    def _require_episode(self, call: str) -> None:
        if self.sim.layout is None:  # nothing is built before the first reset
            raise ResetNeededError(f"{call}() needs an episode: call reset() first")

    def render(self):
        if self.render_mode is None:
            gymnasium.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        self._require_episode("render")
        if self._renderer is None:
            self._renderer = Renderer(self.render_mode)
        frame = self._renderer.frame(self.sim)
        if self.render_mode == "rgb_array":
            return frame
        self._renderer.show(frame)
        return None

    def __reduce__(self):
        # A PyBullet client cannot be copied: a field-by-field copy would drive the same physics server as the
        # original. A pickled or deep-copied env is therefore a fresh env of the same config (what vector-env
        # constructors such as SuperSuit's concat_vec_envs need); a running episode cannot travel.
        if not self._done:
            raise pickle.PicklingError("this env has a running episode, which cannot be copied or pickled; copy it "
                                       "before reset() or after the episode ends (the copy is a fresh env of the "
                                       "same config)")  # fmt: skip
        return (type(self), (self.config, self.render_mode))

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        self.sim.close()


def _room_grid(config: EnvConfig) -> MapGrid:
    """The global map grid of the config's room (its size is fixed per layout; only offsets inside it are random)."""
    geometry = LAYOUTS[config.layout](np.random.default_rng(0), TASKS[config.task].has_receptacle)
    return MapGrid(geometry.room_length, geometry.room_width, config.pixels_per_metre)
