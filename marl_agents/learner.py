"""One robot type's learner: Q-network, target, TorchRL double-DQN loss, optimizer, target updater, replay buffer.

Robots of one type share all of it (parameter sharing, decentralised execution); a 2 + 2 team has two learners that
never see each other's transitions. The math is TorchRL's: ``DQNLoss(double_dqn=True, delay_value=True,
loss_function="smooth_l1")`` with a TD(0) estimator and ``HardUpdate``.

BatchNorm, deliberately (reference §8.2): the online network is in train mode for updates, including the double-DQN
argmax pass on s' (which updates its running statistics, as in the reference); the target network always normalises
with its running statistics (see :class:`~marl_agents.networks.TargetAwareBatchNorm2d`); acting uses eval mode.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torch import nn
from torchrl.data import Categorical
from torchrl.modules import QValueActor
from torchrl.objectives import DQNLoss, HardUpdate, ValueEstimators

from marl_agents.config import TrainConfig
from marl_agents.networks import FlatQValues, build_network, mark_target_statistics
from marl_agents.replay import add_transitions, make_replay_buffer, sample_batch
from marl_agents.transitions import MacroTransition

MAP_SIZE = 96
_BN_BUFFERS = ("running_mean", "running_var", "num_batches_tracked")


@contextlib.contextmanager
def eval_mode(*modules: nn.Module) -> Iterator[None]:
    """Eval mode and no gradients for the block, then each module's previous mode."""
    previous = [m.training for m in modules]
    for m in modules:
        m.eval()
    try:
        with torch.no_grad():
            yield
    finally:
        for m, mode in zip(modules, previous, strict=True):
            m.train(mode)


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
    ):
        self.robot_type = robot_type
        self.config = config
        self.device = device
        self.in_channels = in_channels
        self.action_channels = action_channels
        self.n_actions = action_channels * MAP_SIZE * MAP_SIZE
        self.q_network = FlatQValues(build_network(config.network, in_channels, action_channels)).to(device)
        spec = Categorical(self.n_actions)
        self.actor = QValueActor(self.q_network, in_keys=["observation"], spec=spec)
        self.loss = DQNLoss(
            self.actor, loss_function="smooth_l1", double_dqn=True, delay_value=True, action_space=spec
        ).to(device)
        self.loss.make_value_estimator(ValueEstimators.TD0, gamma=config.gamma)
        if config.discount == "smdp":
            # TorchRL's TD(0) raises gamma to the power of this key: gamma ** (duration / ticks_per_step).
            self.loss.value_estimator.set_keys(steps_to_next_obs="steps_to_next_obs")
        mark_target_statistics(self.loss.target_value_network_params)
        # HardUpdate copies when its counter reaches the interval and then restarts from 0, i.e. every interval + 1
        # calls; the reference copies every target_update_every decisions.
        self.target_updater = HardUpdate(self.loss, value_network_update_interval=config.target_update_every - 1)
        self.optimizer = torch.optim.SGD(
            self.loss.parameters(), lr=config.lr, momentum=config.momentum, weight_decay=config.weight_decay
        )
        self.buffer = make_replay_buffer(config.buffer_size, config.batch_size)
        self.use_amp = bool(config.amp and device.type == "cuda")
        self.scaler = torch.amp.GradScaler("cuda", enabled=self.use_amp)
        self.intention_network: nn.Module | None = None
        self.intention_optimizer: torch.optim.Optimizer | None = None
        if predicted_intention:
            self.intention_network = build_network(config.network, in_channels - 1, 1).to(device)
            self.intention_optimizer = torch.optim.SGD(
                self.intention_network.parameters(),
                lr=config.lr,
                momentum=config.momentum,
                weight_decay=config.weight_decay,
            )

    # -- acting ------------------------------------------------------------------------------------------------
    def q_values(self, states: np.ndarray | torch.Tensor) -> torch.Tensor:
        """Q-maps ``(B, action_channels, 96, 96)`` for stored-layout states ``(B, C, 96, 96)``, in eval mode."""
        x = torch.as_tensor(states, device=self.device, dtype=torch.float32)
        with eval_mode(self.q_network):
            return self.q_network(x).reshape(-1, self.action_channels, MAP_SIZE, MAP_SIZE)

    def greedy_action(self, state: np.ndarray) -> int:
        return int(self.q_values(state[None]).flatten(1).argmax(1).item())

    def predict_intention(self, observation: np.ndarray) -> np.ndarray:
        """The predicted intention map (96 x 96, in [0, 1]) for an observation without the intention channel."""
        if self.intention_network is None:
            raise RuntimeError(f"the {self.robot_type} learner has no intention network")
        x = torch.as_tensor(observation[None], device=self.device, dtype=torch.float32)
        with eval_mode(self.intention_network):
            return torch.sigmoid(self.intention_network(x))[0, 0].cpu().numpy()

    # -- learning ----------------------------------------------------------------------------------------------
    def store(self, transitions: list[MacroTransition]) -> None:
        if transitions:
            add_transitions(self.buffer, transitions)

    def can_update(self) -> bool:
        return len(self.buffer) >= self.config.batch_size

    def update(self) -> dict[str, float]:
        """One double-DQN step (and one intention-network step) on a sampled batch; returns the losses."""
        batch = sample_batch(self.buffer, self.device)
        stats = self._dqn_step(batch)
        if self.intention_network is not None:
            stats["intention_loss"] = self._intention_step(batch)
        return stats

    def _dqn_step(self, batch: TensorDictBase) -> dict[str, float]:
        self.q_network.train()
        with torch.autocast(self.device.type, enabled=self.use_amp):
            loss = self.loss(batch)["loss"]
        self.optimizer.zero_grad(set_to_none=True)
        self.scaler.scale(loss).backward()
        self.scaler.unscale_(self.optimizer)
        grad_norm = torch.nn.utils.clip_grad_norm_(self.loss.parameters(), self.config.grad_clip)
        self.scaler.step(self.optimizer)
        self.scaler.update()
        td_error = batch.get("td_error")
        return {
            "loss": float(loss.detach()),
            "td_error": float(td_error.abs().mean()) if td_error is not None else float("nan"),
            "grad_norm": float(grad_norm),
        }

    def _intention_step(self, batch: TensorDictBase) -> float:
        assert self.intention_network is not None and self.intention_optimizer is not None
        states = batch["observation"].float()
        self.intention_network.train()
        with torch.autocast(self.device.type, enabled=self.use_amp):
            logits = self.intention_network(states[:, :-1])
            loss = nn.functional.binary_cross_entropy_with_logits(logits.float(), states[:, -1:])
        self.intention_optimizer.zero_grad(set_to_none=True)
        loss.backward()  # no gradient clipping for the intention network (reference §5.9)
        self.intention_optimizer.step()
        return float(loss.detach())

    def step_target(self) -> None:
        """Count one env step toward the target update (counted from 0 including warm-up, as the reference)."""
        copies_now = self.target_updater.counter == self.target_updater.value_network_update_interval
        self.target_updater.step()
        if copies_now:
            # HardUpdate copies parameters only; the reference's target is a full copy, BatchNorm statistics
            # included (the target normalises with them). Copied in place, so the target flags stay.
            online, target = self.loss.value_network_params, self.loss.target_value_network_params
            for key in online.keys(include_nested=True, leaves_only=True):
                if key[-1] in _BN_BUFFERS:
                    target[key].data.copy_(online[key].data)

    # -- checkpoints -------------------------------------------------------------------------------------------
    def state_dict(self) -> dict:
        state = {
            "loss": self.loss.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "scaler": self.scaler.state_dict(),
            "target_counter": self.target_updater.counter,
        }
        if self.intention_network is not None and self.intention_optimizer is not None:
            state["intention_network"] = self.intention_network.state_dict()
            state["intention_optimizer"] = self.intention_optimizer.state_dict()
        return state

    def load_state_dict(self, state: dict) -> None:
        self.loss.load_state_dict(state["loss"])
        mark_target_statistics(self.loss.target_value_network_params)
        self.optimizer.load_state_dict(state["optimizer"])
        self.scaler.load_state_dict(state["scaler"])
        self.target_updater.counter = int(state["target_counter"])
        if self.intention_network is not None and self.intention_optimizer is not None:
            self.intention_network.load_state_dict(state["intention_network"])
            self.intention_optimizer.load_state_dict(state["intention_optimizer"])

    def policy_state_dict(self) -> dict:
        """Only what acting needs (online network, intention network): a policy snapshot."""
        state = {"q_network": self.q_network.network.state_dict()}
        if self.intention_network is not None:
            state["intention_network"] = self.intention_network.state_dict()
        return state

    def load_policy_state_dict(self, state: dict) -> None:
        self.q_network.network.load_state_dict(state["q_network"])
        if self.intention_network is not None:
            self.intention_network.load_state_dict(state["intention_network"])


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
