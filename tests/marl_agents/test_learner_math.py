"""The learner's math: double-DQN targets by hand, target/online separation, gradients, per-type isolation."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import torch

import sim_env
from marl_agents.config import train_config
from marl_agents.errors import ConfigError
from marl_agents.learner import TypeLearner, batch_from_arrays
from marl_agents.networks import PatchConv2d, build_network, depth_to_space
from marl_agents.policy import TeamPolicy
from marl_agents.transitions import MacroTransition

CPU = torch.device("cpu")


def _learner(**overrides) -> TypeLearner:
    cfg = train_config("rescue_1-small_empty-base", network="fast", batch_size=4, buffer_size=16, **overrides)
    torch.manual_seed(0)
    return TypeLearner("rescue", 3, 2, cfg, CPU)


def _batch(rng, n=4, terminated=(False, True, False, False)):
    return batch_from_arrays(rng.random((n, 3, 96, 96)), rng.integers(0, 2 * 9216, n), rng.normal(size=n),
                             rng.random((n, 3, 96, 96)), list(terminated))  # fmt: skip


def test_double_dqn_loss_matches_a_hand_computation():
    learner = _learner()
    rng = np.random.default_rng(1)
    batch = _batch(rng)
    # By hand, on copies: the online network in train mode for Q(s, a) and for the argmax on s'; the target network
    # (the online network's initial weights) with its running statistics (eval mode).
    online = copy.deepcopy(learner.q_network.network).train()
    target = copy.deepcopy(learner.q_network.network).eval()
    s, s2 = batch["observation"], batch["next", "observation"]
    a = batch["action"]
    with torch.no_grad():
        q_sa = online(s).flatten(1).gather(1, a[:, None])[:, 0]
        a_star = online(s2).flatten(1).argmax(1)
        q_next = target(s2).flatten(1).gather(1, a_star[:, None])[:, 0]
    r = batch["next", "reward"][:, 0]
    not_done = (~batch["next", "terminated"][:, 0]).float()
    expected_target = r + 0.2 * not_done * q_next  # rescue_1 gamma is 0.2
    expected = torch.nn.functional.smooth_l1_loss(q_sa, expected_target)

    learner.q_network.train()
    loss = learner.loss(batch)["loss"]
    assert float(loss.detach()) == pytest.approx(float(expected), rel=1e-5, abs=1e-6)
    # The priority TorchRL writes is the squared TD error of the same target.
    assert torch.allclose(batch["td_error"][:, 0], (q_sa - expected_target) ** 2, rtol=1e-4, atol=1e-6)


def test_target_frozen_by_optimizer_steps_and_copied_every_interval():
    learner = _learner(target_update_every=3)
    rng = np.random.default_rng(2)
    before_target = learner.loss.target_value_network_params.clone()
    before_online = copy.deepcopy(learner.q_network.network.state_dict())
    learner._dqn_step(_batch(rng))
    after_target = learner.loss.target_value_network_params
    assert all(torch.equal(before_target[k], after_target[k]) for k in before_target.keys(True, True))
    moved = [k for k, v in learner.q_network.network.state_dict().items() if not torch.equal(v, before_online[k])]
    assert len(moved) == len(before_online)  # every weight, bias and BN statistic moved
    online_flat = learner.loss.value_network_params
    for step in range(1, 4):
        learner.step_target()
        same = all(torch.equal(online_flat[k], after_target[k]) for k in online_flat.keys(True, True))
        assert same == (step == 3), f"target update at call {step}"


def test_gradients_reach_every_layer_of_both_networks():
    rng = np.random.default_rng(3)
    for name in ("fast", "fast_fullview", "smooth", "smooth_ego", "smooth_ego_agent", "smooth_ego_scaled",
                 "smooth_ego_quarter", "trunk24", "paper"):  # fmt: skip
        net = build_network(name, 3, 2)
        x = torch.as_tensor(rng.random((2, 3, 96, 96)), dtype=torch.float32)
        out = net(x)
        assert out.shape == (2, 2, 96, 96)
        out.square().mean().backward()
        missing = [n for n, p in net.named_parameters() if p.grad is None or not p.grad.abs().sum() > 0]
        assert not missing, f"{name}: no gradient in {missing}"


def _receptive_field(name: str) -> tuple[int, int]:
    """The rows of the input that reach the centre Q-value: the first and last with a nonzero gradient."""
    torch.manual_seed(0)
    net = build_network(name, 3, 2).eval()
    x = torch.rand(1, 3, 96, 96, requires_grad=True)
    net(x)[0, 0, 48, 48].backward()
    rows = torch.nonzero(x.grad[0].abs().sum((0, 2)) > 0)[:, 0]
    return int(rows.min()), int(rows.max())


def test_only_the_fast_network_sees_part_of_the_map():
    # fast: 46 rows around its own (0.48 m); fast_fullview and the paper's: the whole 96-pixel map.
    assert _receptive_field("fast") == (22, 67)
    assert _receptive_field("fast_fullview") == (0, 95) == _receptive_field("paper")


@pytest.mark.parametrize(
    "name", ["smooth", "smooth_ego", "smooth_ego_agent", "smooth_ego_scaled", "smooth_ego_quarter", "trunk24"]
)
def test_the_whole_view_networks_see_the_whole_map_and_their_own_footprint_from_the_corners(name):
    assert _receptive_field(name) == (0, 95)
    # The carrying flag is painted on the robot's own footprint at the map centre: a Q-value at the map's corners
    # must see it, or "carry it here" and "drive here empty" share one value there. Measured: smooth 0.63, trunk24 3.3.
    assert _footprint_gradient_from_corners(name) > 0.01
    assert _footprint_gradient_from_corners("fast") == 0.0


def _footprint_gradient_from_corners(name: str) -> float:
    """The smallest, over the four corner Q-values, of the gradient's magnitude on the central 8 x 8 pixels."""
    torch.manual_seed(0)
    net = build_network(name, 5, 2).eval()
    x = torch.rand(1, 5, 96, 96, requires_grad=True)
    q = net(x)
    sums = []
    for row, col in ((2, 2), (2, 93), (93, 2), (93, 93)):
        x.grad = None
        q[0, 0, row, col].backward(retain_graph=True)
        sums.append(float(x.grad[0, :, 44:52, 44:52].abs().sum()))
    return min(sums)


def _block_pattern(name: str) -> float:
    """The share of a Q-map's non-constant energy at the 2-pixel period, in rows or columns (a 2 x 2 block pattern:
    each pixel of a block with output weights of its own), averaged over random inputs and both action channels."""
    torch.manual_seed(0)
    net = build_network(name, 5, 2)
    with torch.no_grad():
        q = net(torch.rand(4, 5, 96, 96)).numpy()
    shares = []
    for qmap in q.reshape(-1, 96, 96):
        power = np.abs(np.fft.fft2(qmap - qmap.mean())) ** 2
        shares.append((power[48, :].sum() + power[:, 48].sum() - power[48, 48]) / power.sum())
    return float(np.mean(shares))


def test_the_smooth_and_paper_q_maps_have_no_block_pattern_and_fast_ones_do():
    # Measured: fast 0.13, fast_fullview 0.36, smooth 0.00018, trunk24 0.00016, paper 0.00015.
    assert _block_pattern("smooth") < 0.005 and _block_pattern("paper") < 0.005 and _block_pattern("trunk24") < 0.005
    for name in ("smooth_ego", "smooth_ego_agent", "smooth_ego_quarter", "smooth_ego_scaled"):
        assert _block_pattern(name) < 0.005, name
    assert _block_pattern("fast") > 0.05 and _block_pattern("fast_fullview") > 0.05


def test_patch_convolution_is_the_1x1_after_pixel_unshuffle_with_its_weights():
    torch.manual_seed(0)
    x = torch.rand(2, 3, 6, 8)
    conv = PatchConv2d(3, 5, bias=True)
    plain = torch.nn.Conv2d(12, 5, 1)
    plain.load_state_dict(conv.state_dict())  # the checkpoints' form: (out, 4C, 1, 1) in (c, dy, dx) order
    y = conv(x)
    assert y.shape == (2, 5, 3, 4) and y.is_contiguous(memory_format=torch.channels_last)
    torch.testing.assert_close(y, plain(torch.nn.functional.pixel_unshuffle(x, 2)))
    # The same numbers whatever the input's layout.
    assert torch.equal(conv(x.contiguous(memory_format=torch.channels_last)), y)


def test_depth_to_space_inverts_pixel_unshuffle():
    x = torch.arange(2 * 3 * 6 * 8, dtype=torch.float32).reshape(2, 3, 6, 8)
    assert torch.equal(depth_to_space(torch.nn.functional.pixel_unshuffle(x, 2)), x)


def test_paper_network_features_are_24x24x512():
    net = build_network("paper", 5, 2)
    features = net.layers(net.stem(torch.zeros(1, 5, 96, 96)))
    assert features.shape == (1, 512, 24, 24)
    assert 11_000_000 < sum(p.numel() for p in net.parameters()) < 11_500_000


def test_acting_uses_eval_mode_and_restores_train_mode():
    learner = _learner()
    learner.q_network.train()
    state = np.random.default_rng(4).random((3, 96, 96)).astype(np.float32)
    stats = [m.running_mean.clone() for m in learner.q_network.modules() if isinstance(m, torch.nn.BatchNorm2d)]
    a1 = learner.greedy_action(state)
    a2 = learner.greedy_action(state)
    assert a1 == a2  # eval mode: no batch statistics, no running-stat updates
    after = [m.running_mean for m in learner.q_network.modules() if isinstance(m, torch.nn.BatchNorm2d)]
    assert all(torch.equal(b, a) for b, a in zip(stats, after, strict=True))
    assert learner.q_network.training


def test_two_plus_two_team_keeps_types_apart():
    env = sim_env.parallel_env("lifting_2_pushing_2-large_empty-ours")
    cfg = train_config("lifting_2_pushing_2-large_empty-ours", network="fast", batch_size=2, buffer_size=8)
    policy = TeamPolicy(env, cfg, CPU)
    assert set(policy.learners) == {"lifting", "pushing"}
    lifting, pushing = policy.learners["lifting"], policy.learners["pushing"]
    assert lifting.action_channels == 2 and pushing.action_channels == 1
    assert lifting.in_channels == pushing.in_channels == len(env.channel_names())
    assert policy.learner("lifting_1") is lifting and policy.learner("pushing_0") is pushing
    lifting_ids = {id(p) for p in lifting.loss.parameters()}
    assert not lifting_ids & {id(p) for p in pushing.loss.parameters()}
    rng = np.random.default_rng(5)
    c = lifting.in_channels
    transitions = [MacroTransition("lifting_0", rng.random((c, 96, 96)).astype(np.float32), 7, 1.0,
                                   rng.random((c, 96, 96)).astype(np.float32), False, False, 30)
                   for _ in range(3)]  # fmt: skip
    lifting.store(transitions)
    assert len(lifting.buffer) == 3 and len(pushing.buffer) == 0
    pushing_before = copy.deepcopy(pushing.q_network.network.state_dict())
    lifting.update()
    assert all(torch.equal(v, pushing_before[k]) for k, v in pushing.q_network.network.state_dict().items())
    env.close()


@pytest.mark.parametrize(("name", "expected"), [("sgd", torch.optim.SGD), ("adam", torch.optim.Adam)])
def test_the_optimizer_setting_builds_that_optimizer_with_the_config_s_lr_and_steps_it(name, expected):
    learner = _learner(optimizer=name, lr=2.5e-4)
    assert type(learner.optimizer) is expected
    assert learner.optimizer.param_groups[0]["lr"] == 2.5e-4
    assert learner.optimizer.param_groups[0]["weight_decay"] == 1e-4
    before = copy.deepcopy(learner.q_network.network.state_dict())
    learner._dqn_step(_batch(np.random.default_rng(4)))
    after = learner.q_network.network.state_dict()
    assert any(not torch.equal(v, before[k]) for k, v in after.items() if v.is_floating_point())


def test_an_unknown_optimizer_is_refused_naming_the_valid_ones():
    with pytest.raises(ConfigError, match="unknown optimizer 'adamw' .*valid: sgd, adam"):
        train_config("rescue_1-small_empty-base", optimizer="adamw")


def _twins(first: str, second: str) -> tuple[torch.nn.Module, torch.nn.Module]:
    """Two networks built from the same seed, in eval mode (the FiLM variants start equal to ``smooth``)."""
    nets = []
    for name in (first, second):
        torch.manual_seed(0)
        nets.append(build_network(name, 5, 2).eval())
    return nets[0], nets[1]


def test_smooth_ego_starts_as_smooth_and_its_own_state_switches_the_whole_q_map():
    smooth, ego = _twins("smooth", "smooth_ego")
    x = torch.rand(2, 5, 96, 96)
    assert torch.equal(ego(x), smooth(x))  # the conditioning starts at zero: an untrained smooth_ego is smooth
    torch.nn.init.normal_(ego.own_state.weight, std=0.01)
    carrying = x.clone()
    carrying[:, 1, 44:52, 44:52] = 1.0  # the own footprint's carrying value, at the centre only
    with torch.no_grad():
        change = (ego(carrying) - ego(x)).abs()[:, 0]
    # every corner moves by more than 1 % of the map's spread: the whole map is conditioned at once. Measured: the
    # corners move 0.09 to 0.68 (spread 2.2); smooth's, through its encoder alone, 0.0025 to 0.06 (spread 2.0).
    spread = ego(x)[:, 0].std().item()
    assert min(float(change[:, r, c].min()) for r, c in ((2, 2), (2, 93), (93, 2), (93, 93))) > 0.01 * spread


def test_smooth_ego_agent_is_conditioned_on_the_agent_maps_centre_alone():
    from marl_agents.networks import AGENT_MAP_CHANNEL
    from sim_env.tasks.task import TASKS

    assert {TASKS[name].scene_channel_names().index("agents") for name in TASKS} == {AGENT_MAP_CHANNEL}
    smooth, net = _twins("smooth", "smooth_ego_agent")
    assert net.own_state.in_features == 16 * 16  # one channel's central patch
    x = torch.rand(2, 5, 96, 96)
    assert torch.equal(net(x), smooth(x))  # it too starts as smooth
    torch.nn.init.normal_(net.own_state.weight, std=0.01)
    beside = x.clone()
    beside[:, [0, 2, 3, 4], 40:56, 40:56] = 1.0  # every other channel's centre changes: the map does not
    carrying = x.clone()
    carrying[:, AGENT_MAP_CHANNEL, 44:52, 44:52] = 1.0
    with torch.no_grad():
        # the other channels reach the map through the encoder only: a corner moves far less than the flag moves it
        through_encoder = (net(beside) - net(x)).abs()[:, 0, 2, 2].max()
        through_film = (net(carrying) - net(x)).abs()[:, 0, 2, 2].min()
        torch.nn.init.zeros_(net.own_state.weight)
        assert torch.equal(net(beside) - net(x), smooth(beside) - smooth(x))  # with FiLM at zero: smooth's change
    assert through_film > through_encoder


def test_own_channels_outside_the_input_are_refused_by_name():
    from marl_agents.networks import SmoothEgoFCN

    with pytest.raises(ConfigError, match=r"own_channels \[5\] name channels outside the input's 0 to 4"):
        SmoothEgoFCN(5, 2, own_channels=[5])


@pytest.mark.parametrize("name, divisor", [("smooth_ego_scaled", 16), ("smooth_ego_quarter", 4)])
def test_the_scaled_variants_are_smooth_ego_with_its_conditioning_input_divided(name, divisor):
    ego, scaled = _twins("smooth_ego", name)
    x = torch.rand(2, 5, 96, 96)
    assert torch.equal(scaled(x), ego(x))  # both start as smooth
    torch.nn.init.normal_(ego.own_state.weight, std=0.01)
    with torch.no_grad():
        scaled.own_state.weight.copy_(divisor * ego.own_state.weight)  # that many times the weights on a part
    torch.testing.assert_close(scaled(x), ego(x))
    # one SGD step of the same loss moves the layer's output (the map's scale and shift) divisor squared times less
    moves = []
    for network in ("smooth_ego", name):
        torch.manual_seed(0)
        net = build_network(network, 5, 2)
        patch = x[:, :, 40:56, 40:56].reshape(2, -1) * net.own_scale  # what the layer reads
        net(x)[:, 0].mean().backward()
        before = net.own_state(patch).detach()
        with torch.no_grad():
            net.own_state.weight -= 0.01 * net.own_state.weight.grad
            moves.append(float((net.own_state(patch) - before).abs().mean()))
    assert moves[0] / moves[1] == pytest.approx(divisor**2, rel=1e-3)
