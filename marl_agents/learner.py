"""One robot type's learner: Q-network, target, TorchRL double-DQN loss, optimizer, target updater, replay buffer.

Robots of one type share all of it (parameter sharing, decentralised execution); a 2 + 2 team has two learners that
never see each other's transitions. The math is TorchRL's: ``DQNLoss(double_dqn=True, delay_value=True,
loss_function="smooth_l1")`` with a TD(0) estimator and ``HardUpdate``.

BatchNorm, deliberately (as the authors' code does): the online network is in train mode for updates, including the
double-DQN argmax pass on s' (which updates its running statistics); the target network always normalises with its
running statistics (see ``TargetAwareBatchNorm2d``); acting uses eval mode.

Discount: TorchRL's TD(0) estimator raises gamma to the power of a batch key whenever the batch holds it. The learner
points that key at ``DISCOUNT_EXPONENT_KEY``, which only ``discount="smdp"`` batches carry
(``duration_ticks / smdp_ticks_per_step``); constant-discount batches have no such key, so the target is
``r + gamma * Q'`` per macro-transition, the paper's discount.

Acting reads a separate copy of the online network (``TypeLearner.sync_acting`` refreshes it), so an update
may run in a background thread while the team keeps acting (``overlap_updates``).
"""

from __future__ import annotations

import contextlib
import copy
from dataclasses import dataclass

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torch import nn
from torchrl.data import Categorical
from torchrl.modules import QValueActor
from torchrl.objectives import DQNLoss, HardUpdate, ValueEstimators

from marl_agents.config import TrainConfig
from marl_agents.networks import FlatQValues, build_network, mark_target_statistics
from marl_agents.numerics import portable_active
from marl_agents.optimizers import OPTIMIZERS
from marl_agents.replay import DURATION_KEY, add_transitions, make_replay_buffer, sample_batch
from marl_agents.transitions import MacroTransition

MAP_SIZE = 96
# The key TorchRL's value estimator raises gamma to the power of; present only in SMDP batches (see the module doc).
DISCOUNT_EXPONENT_KEY = "discount_exponent"


def cpu_has_native_bfloat16() -> bool:
    """Whether this CPU computes bfloat16 natively (AVX512-BF16 or AMX), where autocast pays off."""
    probes = ("_is_avx512_bf16_supported", "_is_amx_tile_supported")
    return any(bool(getattr(torch.cpu, name, lambda: False)()) for name in probes)


@dataclass(frozen=True)
class Precision:
    """The autocast dtype of updates on one device (``None``: float32) and whether gradients need a scaler."""

    device_type: str
    dtype: torch.dtype | None

    @classmethod
    def for_device(cls, device: torch.device, amp: bool) -> Precision:
        """float16 with a gradient scaler on CUDA; bfloat16 on a CPU that has it natively (not under portable
        numerics, which compute the same on every CPU); else float32."""
        if amp and device.type == "cuda":
            return cls("cuda", torch.float16)
        if amp and device.type == "cpu" and cpu_has_native_bfloat16() and not portable_active():
            return cls("cpu", torch.bfloat16)
        return cls(device.type, None)

    @property
    def scaled(self) -> bool:
        return self.dtype is torch.float16  # bfloat16 has float32's range: no loss scaling

    def autocast(self) -> contextlib.AbstractContextManager:
        if self.dtype is None:
            return contextlib.nullcontext()
        return torch.autocast(self.device_type, dtype=self.dtype)


class TypeLearner:
    """Everything one robot type learns with. ``in_channels`` counts the stored state's channels."""

    def __init__(
        self,
        robot_type: str,
        in_channels: int,
        action_channels: int,
        config: TrainConfig,
        device: torch.device,
        predicted_intention: bool = False,
        map_size: int = MAP_SIZE,
    ):
        self.robot_type = robot_type
        self.map_size = map_size  # the side of the (square) observation and action maps
        self.config = config
        self.device = device
        self.in_channels = in_channels
        self.action_channels = action_channels
        self.n_actions = action_channels * map_size * map_size
        self.q_network = FlatQValues(self._network(in_channels, action_channels), config.channels_last).to(device)
        spec = Categorical(self.n_actions)
        self.actor = QValueActor(self.q_network, in_keys=["observation"], spec=spec)
        self.loss = DQNLoss(
            self.actor, loss_function="smooth_l1", double_dqn=True, delay_value=True, action_space=spec
        ).to(device)
        self.loss.make_value_estimator(ValueEstimators.TD0, gamma=config.gamma)
        self.loss.value_estimator.set_keys(steps_to_next_obs=DISCOUNT_EXPONENT_KEY)
        # Registered before anything reads the target parameters (TorchRL warns about reads from a loss that has no
        # updater), but never stepped: its interval counts differently from one TorchRL release to the next (0.14
        # copied every interval + 1 calls, 0.15 every interval), so step_target counts and copies itself.
        self.target_updater = HardUpdate(self.loss, value_network_update_interval=config.target_update_every)
        self.target_counter = 0  # env steps since the last copy
        mark_target_statistics(self.loss.target_value_network_params)
        self.optimizer = OPTIMIZERS[config.optimizer](self.loss.parameters(), config)
        self.buffer = make_replay_buffer(config.buffer_size, config.batch_size)
        self.precision = Precision.for_device(device, config.amp)
        self.scaler = torch.amp.GradScaler(device.type, enabled=self.precision.scaled)
        self.intention_network: nn.Module | None = None
        self.intention_optimizer: torch.optim.Optimizer | None = None
        self.intention_scaler = torch.amp.GradScaler(device.type, enabled=self.precision.scaled)
        if predicted_intention:
            self.intention_network = FlatQValues(self._network(in_channels - 1, 1), config.channels_last).to(device)
            self.intention_optimizer = OPTIMIZERS[config.optimizer](self.intention_network.parameters(), config)
        # What acting reads: copies, refreshed by sync_acting, so an update can run while the team acts.
        self.acting_q_network = copy.deepcopy(self.q_network).eval().requires_grad_(False)
        self.acting_intention_network = (
            None
            if self.intention_network is None
            else copy.deepcopy(self.intention_network).eval().requires_grad_(False)
        )

    def _network(self, in_channels: int, out_channels: int) -> nn.Module:
        network = build_network(self.config.network, in_channels, out_channels)
        return network.to(memory_format=torch.channels_last) if self.config.channels_last else network

    def sync_acting(self) -> None:
        """Copy the online networks into the acting ones (call only while no update is running)."""
        with torch.no_grad():
            for source, copy_ in ((self.q_network, self.acting_q_network),
                                  (self.intention_network, self.acting_intention_network)):  # fmt: skip
                if source is None or copy_ is None:
                    continue
                for s, c in zip(source.state_dict().values(), copy_.state_dict().values(), strict=True):
                    c.copy_(s)

    # -- acting ------------------------------------------------------------------------------------------------
    def q_values(self, states: np.ndarray | torch.Tensor) -> torch.Tensor:
        """Q-maps ``(B, action_channels, 96, 96)`` of the acting network for stored-layout states ``(B, C, 96, 96)``."""
        x = torch.as_tensor(states, device=self.device, dtype=torch.float32)
        with torch.inference_mode():  # the acting copies are always in eval mode
            return self.acting_q_network(x).reshape(-1, self.action_channels, self.map_size, self.map_size)

    def greedy_action(self, state: np.ndarray) -> int:
        return int(self.q_values(state[None]).flatten(1).argmax(1).item())

    def predict_intention(self, observation: np.ndarray) -> np.ndarray:
        """The predicted intention map (96 x 96, in [0, 1]) for an observation without the intention channel."""
        if self.intention_network is None:
            raise RuntimeError(f"the {self.robot_type} learner has no intention network")
        assert self.acting_intention_network is not None
        x = torch.as_tensor(observation[None], device=self.device, dtype=torch.float32)
        with torch.inference_mode():
            logits = self.acting_intention_network(x).reshape(self.map_size, self.map_size)
        return torch.sigmoid(logits).cpu().numpy()

    # -- learning ----------------------------------------------------------------------------------------------
    def store(self, transitions: list[MacroTransition]) -> None:
        if transitions:
            add_transitions(self.buffer, transitions)

    def can_update(self) -> bool:
        return len(self.buffer) >= self.config.batch_size

    def sample(self) -> TensorDictBase:
        """A batch from the buffer, in the layout the loss reads (the discount exponent added for SMDP)."""
        batch = sample_batch(self.buffer, self.device)
        if self.config.discount == "smdp":
            batch[DISCOUNT_EXPONENT_KEY] = batch[DURATION_KEY] / self.config.smdp_ticks_per_step
        return batch

    def update(self, batch: TensorDictBase | None = None) -> dict[str, float]:
        """One double-DQN step (and one intention-network step) on ``batch`` (default: a fresh sample)."""
        if batch is None:
            batch = self.sample()
        stats = self._dqn_step(batch)
        if self.intention_network is not None:
            stats["intention_loss"] = self._intention_step(batch)
        return stats

    def _dqn_step(self, batch: TensorDictBase) -> dict[str, float]:
        self.q_network.train()
        # The loss runs the network three times on two state tensors: cast and lay out each once, in one copy, not
        # at every pass (FlatQValues then finds them ready).
        dtype = self.precision.dtype or torch.float32
        layout = torch.channels_last if self.config.channels_last else torch.preserve_format
        states = batch.clone(False)
        for key in ("observation", ("next", "observation")):
            states[key] = batch[key].to(dtype, memory_format=layout)
        with self.precision.autocast():
            loss = self.loss(states)["loss"]
        self.optimizer.zero_grad(set_to_none=True)
        self.scaler.scale(loss).backward()
        self.scaler.unscale_(self.optimizer)
        grad_norm = torch.nn.utils.clip_grad_norm_(self.loss.parameters(), self.config.grad_clip)
        self.scaler.step(self.optimizer)
        self.scaler.update()
        td_error = states.get("td_error")
        return {
            "loss": float(loss.detach()),
            "td_error": float(td_error.abs().mean()) if td_error is not None else float("nan"),
            "grad_norm": float(grad_norm),
        }

    def _intention_step(self, batch: TensorDictBase) -> float:
        assert self.intention_network is not None and self.intention_optimizer is not None
        states = batch["observation"].float()
        self.intention_network.train()
        with self.precision.autocast():
            logits = self.intention_network(states[:, :-1])
        loss = nn.functional.binary_cross_entropy_with_logits(logits, states[:, -1].flatten(1))
        self.intention_optimizer.zero_grad(set_to_none=True)
        self.intention_scaler.scale(loss).backward()  # no gradient clipping for the intention network, as the paper's
        self.intention_scaler.step(self.intention_optimizer)
        self.intention_scaler.update()
        return float(loss.detach())

    def target_copy_due(self) -> bool:
        """Whether the next ``step_target`` copies the online network (no update may be running then)."""
        return self.target_counter + 1 >= self.config.target_update_every

    def step_target(self) -> None:
        """Count one env step toward the target update: a copy every ``target_update_every`` steps, the first at
        step ``target_update_every`` (counted from 0 including warm-up, as the paper's code)."""
        if not self.target_copy_due():
            self.target_counter += 1
            return
        self.target_counter = 0
        # A full copy, BatchNorm statistics included (the target normalises with them), in place, so the target
        # flags of mark_target_statistics stay.
        online, target = self.loss.value_network_params, self.loss.target_value_network_params
        with torch.no_grad():
            for key in online.keys(include_nested=True, leaves_only=True):
                target[key].data.copy_(online[key].data)

    # -- checkpoints -------------------------------------------------------------------------------------------
    def state_dict(self) -> dict:
        state = {
            "loss": self.loss.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "scaler": self.scaler.state_dict(),
            "target_counter": self.target_counter,
            "acting_q_network": self.acting_q_network.state_dict(),
        }
        if self.intention_network is not None and self.intention_optimizer is not None:
            state["intention_network"] = self.intention_network.state_dict()
            state["intention_optimizer"] = self.intention_optimizer.state_dict()
            state["intention_scaler"] = self.intention_scaler.state_dict()
            assert self.acting_intention_network is not None
            state["acting_intention_network"] = self.acting_intention_network.state_dict()
        return state

    def load_state_dict(self, state: dict) -> None:
        self.loss.load_state_dict(state["loss"])
        mark_target_statistics(self.loss.target_value_network_params)
        self.optimizer.load_state_dict(state["optimizer"])
        self.scaler.load_state_dict(state["scaler"])
        self.target_counter = int(state["target_counter"])
        self.acting_q_network.load_state_dict(state["acting_q_network"])
        if self.intention_network is not None and self.intention_optimizer is not None:
            self.intention_network.load_state_dict(state["intention_network"])
            self.intention_optimizer.load_state_dict(state["intention_optimizer"])
            self.intention_scaler.load_state_dict(state["intention_scaler"])
            assert self.acting_intention_network is not None
            self.acting_intention_network.load_state_dict(state["acting_intention_network"])

    def policy_state_dict(self) -> dict:
        """The online networks (what the policy has learnt so far): a policy snapshot."""
        state = {"q_network": self.q_network.network.state_dict()}
        if self.intention_network is not None:
            state["intention_network"] = self.intention_network.network.state_dict()
        return state

    def load_policy_state_dict(self, state: dict) -> None:
        """Load a snapshot into the online and the acting networks."""
        self.q_network.network.load_state_dict(state["q_network"])
        if self.intention_network is not None:
            self.intention_network.network.load_state_dict(state["intention_network"])
        self.sync_acting()


def batch_from_arrays(states: np.ndarray, actions: np.ndarray, rewards: np.ndarray, next_states: np.ndarray,
                      terminated: np.ndarray) -> TensorDict:  # fmt: skip
    """A DQNLoss batch from plain arrays (tests and tools)."""
    n = len(states)
    term = torch.as_tensor(terminated, dtype=torch.bool).reshape(n, 1)
    return TensorDict(
        {
            "observation": torch.as_tensor(states, dtype=torch.float32),
            "action": torch.as_tensor(actions, dtype=torch.int64),
            "next": {
                "observation": torch.as_tensor(next_states, dtype=torch.float32),
                "reward": torch.as_tensor(rewards, dtype=torch.float32).reshape(n, 1),
                "terminated": term,
                "truncated": torch.zeros(n, 1, dtype=torch.bool),
                "done": term.clone(),
            },
        },
        batch_size=[n],
    )
