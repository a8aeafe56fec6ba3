"""Fully convolutional Q-networks: one Q-value per pixel of the spatial action map.

Both networks map a ``(B, C_in, 96, 96)`` observation to a ``(B, C_out, 96, 96)`` map, pixel-aligned with the
action map, so a flat argmax is an action index in the env's (channel, row, col) order.

* ``paper``: the ResNet-18 FCN of the paper (docs/behaviour.md#learner): stride-2 stem and max-pool, four stride-1
  stages, 24 x 24 x 512 features, 1x1 convolutions with two bilinear x2 upsamplings. About 10 s per batch-32 update
  on two CPU cores; meant for GPUs.
* ``fast``: a small ResNet U-Net for CPUs between 48 x 48 and 12 x 12; the input enters and the Q-map leaves
  through an exact 2 x 2 space-to-depth rearrangement, so nothing runs at 96 x 96. Each Q-value sees the
  46 x 46 input pixels (0.48 m) around its own.
* ``fast_fullview``: ``fast`` with two more basic blocks at 6 x 6, so that each Q-value sees the whole 96 x 96 map, as
  the paper's network's do (its receptive field spans about 150 px): where a door or a far object matters to the
  value of a pixel 0.3 m from it, ``fast`` cannot see it.
* ``fast_fullres``: the first CPU network, whose last stage runs at 96 x 96; the learner benchmark's baseline.

BatchNorm layers are ``TargetAwareBatchNorm2d``: they behave as usual, except that when they run with a
target network's parameters (inside TorchRL's functional ``DQNLoss``) they normalise with the running statistics, so
the target network is effectively in eval mode, as in the reference.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from functools import partial

import torch
import torch.nn.functional as F  # noqa: N812
from tensordict import TensorDictBase
from torch import nn

from marl_agents.errors import ConfigError
from sim_env.registry import Registry

# The agent map's place among the observation's channels (overhead, agents, ...: every task's scene channels begin
# so; a test checks it against sim_env's tasks): where a lifting robot's carrying flag is painted.
AGENT_MAP_CHANNEL = 1

_TARGET_FLAG = "_is_target_statistics"


class TargetAwareBatchNorm2d(nn.BatchNorm2d):
    """BatchNorm2d that uses running statistics whenever its buffers belong to a target network."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if self.training and getattr(self.running_mean, _TARGET_FLAG, False):
            return F.batch_norm(x, self.running_mean, self.running_var, self.weight, self.bias, False, 0.0, self.eps)
        return super().forward(x)


def mark_target_statistics(target_params: TensorDictBase) -> int:
    """Flag the BatchNorm running statistics in a loss module's target parameters; returns how many were flagged.

    TorchRL swaps these very tensors into the network for the target pass and updates them in place
    (``HardUpdate`` copies with ``.data.copy_``), so the flag survives updates. Call again after loading a state dict.
    """
    flagged = 0
    for key, tensor in target_params.items(include_nested=True, leaves_only=True):
        name = key[-1] if isinstance(key, tuple) else key
        if name in ("running_mean", "running_var"):
            setattr(tensor, _TARGET_FLAG, True)
            flagged += 1
    return flagged


def _init_weights(module: nn.Module) -> None:
    # Kaiming normal (fan_out, relu) for convolutions; BN weight 1, bias 0 (docs/behaviour.md#learner).
    for m in module.modules():
        if isinstance(m, nn.Conv2d):
            nn.init.kaiming_normal_(m.weight, mode="fan_out", nonlinearity="relu")
            if m.bias is not None:
                nn.init.zeros_(m.bias)
        elif isinstance(m, nn.BatchNorm2d):
            nn.init.ones_(m.weight)
            nn.init.zeros_(m.bias)


class BasicBlock(nn.Module):
    """The ResNet basic block: two 3x3 convolutions with a (1x1 conv + BN) shortcut when the shape changes."""

    def __init__(self, in_channels: int, out_channels: int, stride: int = 1, dilation: int = 1):
        super().__init__()
        d = dilation
        self.conv1 = nn.Conv2d(in_channels, out_channels, 3, stride, d, dilation=d, bias=False)
        self.bn1 = TargetAwareBatchNorm2d(out_channels)
        self.conv2 = nn.Conv2d(out_channels, out_channels, 3, 1, d, dilation=d, bias=False)
        self.bn2 = TargetAwareBatchNorm2d(out_channels)
        self.shortcut: nn.Module = nn.Identity()
        if stride != 1 or in_channels != out_channels:
            self.shortcut = nn.Sequential(
                nn.Conv2d(in_channels, out_channels, 1, stride, bias=False), TargetAwareBatchNorm2d(out_channels)
            )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out = F.relu(self.bn1(self.conv1(x)))
        out = self.bn2(self.conv2(out))
        return F.relu(out + self.shortcut(x))


def _stage(in_channels: int, out_channels: int, stride: int) -> nn.Sequential:
    return nn.Sequential(BasicBlock(in_channels, out_channels, stride), BasicBlock(out_channels, out_channels))


def _conv_bn_relu(in_channels: int, out_channels: int, kernel: int, stride: int = 1) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(in_channels, out_channels, kernel, stride, padding=kernel // 2, bias=False),
        TargetAwareBatchNorm2d(out_channels),
        nn.ReLU(inplace=True),
    )


def _up(x: torch.Tensor, size: tuple[int, int] | None = None) -> torch.Tensor:
    if size is None:
        return F.interpolate(x, scale_factor=2, mode="bilinear", align_corners=True)
    return F.interpolate(x, size=size, mode="bilinear", align_corners=True)


class PaperFCN(nn.Module):
    """The paper's ResNet-18 FCN: features at 1/4 resolution, two bilinear x2 upsamplings.

    See docs/behaviour.md#learner.
    """

    def __init__(self, in_channels: int, out_channels: int):
        super().__init__()
        self.stem = nn.Sequential(
            nn.Conv2d(in_channels, 64, 7, 2, 3, bias=False),
            TargetAwareBatchNorm2d(64),
            nn.ReLU(inplace=True),
            nn.MaxPool2d(3, 2, 1),
        )
        # All four stages at stride 1, as in the reference (its stride-2 variants are commented out).
        self.layers = nn.Sequential(_stage(64, 64, 1), _stage(64, 128, 1), _stage(128, 256, 1), _stage(256, 512, 1))
        self.head1 = nn.Sequential(
            nn.Conv2d(512, 128, 1), TargetAwareBatchNorm2d(128), nn.ReLU(inplace=True)
        )  # conv with bias, as in the reference
        self.head2 = nn.Sequential(nn.Conv2d(128, 32, 1), TargetAwareBatchNorm2d(32), nn.ReLU(inplace=True))
        self.out = nn.Conv2d(32, out_channels, 1)
        _init_weights(self)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = self.layers(self.stem(x))
        x = _up(self.head1(x))
        x = _up(self.head2(x))
        return self.out(x)


class PatchConv2d(nn.Conv2d):
    """A 2 x 2 stride-2 convolution whose weight is kept as the 1x1 convolution after ``pixel_unshuffle(x, 2)``
    (``(out, 4C, 1, 1)``, channels in (c, dy, dx) order), the form the CPU networks' checkpoints hold.

    The two compute the same sums; this one reads the input as it is, where a rearranged copy of the input
    (``pixel_unshuffle`` or a space-to-depth view) cost two copies of the 96 x 96 input per pass. Its output is
    channels-last, the layout oneDNN's CPU convolutions run fastest in, whatever the input's layout.
    """

    def __init__(self, in_channels: int, out_channels: int, bias: bool = False):
        super().__init__(4 * in_channels, out_channels, 1, bias=bias)
        self.patch_channels = in_channels

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out_channels = self.weight.shape[0]
        weight = self.weight.view(out_channels, self.patch_channels, 2, 2)
        return F.conv2d(x, weight.contiguous(memory_format=torch.channels_last), self.bias, stride=2)


def depth_to_space(x: torch.Tensor) -> torch.Tensor:
    """``pixel_shuffle(x, 2)`` into a contiguous (NCHW) result, from a tensor in either layout."""
    b, c4, h, w = x.shape
    blocks = x.permute(0, 2, 3, 1).reshape(b, h, w, c4 // 4, 2, 2).permute(0, 3, 1, 4, 2, 5)  # (b, c, h, dy, w, dx)
    return blocks.reshape(b, c4 // 4, 2 * h, 2 * w)


class FastFCN(nn.Module):
    """The CPU network: a small ResNet U-Net between 48 x 48 and 12 x 12, pixel-exact through 2 x 2 patches.

    Each 2 x 2 block of the 96 x 96 input is mixed by a 2 x 2 stride-2 convolution (``PatchConv2d``: a 1x1
    convolution of the block's pixels as channels, lossless) to 48 x 48 x w; stride-2 basic blocks go down to
    24 x 24 x 2w and 12 x 12 x 4w. The decoder adds a 1x1 lateral of each encoder feature to the bilinearly
    upsampled coarser one (feature-pyramid style, no concatenation at the finer scales), sees the input's 2 x 2
    blocks again at 48 x 48, and predicts each 2 x 2 block's four Q-values per action channel, put back in place by
    ``depth_to_space``. So every output pixel is computed from its own input pixel's values, as in a
    full-resolution head, with no work at 96 x 96: on a CPU a batch-32 update costs about a quarter of
    ``FullResolutionFCN``'s (``nox -s bench_learner``).
    """

    def __init__(self, in_channels: int, out_channels: int, width: int = 16, full_view: bool = False):
        super().__init__()
        w, c = width, in_channels
        # 48: a 2x2 stride-2 convolution, kept as a 1x1 on the rearranged input
        self.stem = nn.Sequential(PatchConv2d(c, w), TargetAwareBatchNorm2d(w), nn.ReLU(True))
        self.down1 = BasicBlock(w, 2 * w, 2)  # 24
        self.down2 = BasicBlock(2 * w, 4 * w, 2)  # 12
        self.project2 = nn.Conv2d(4 * w, 2 * w, 1, bias=False)
        self.lateral1 = nn.Conv2d(2 * w, 2 * w, 1, bias=False)
        self.norm1 = TargetAwareBatchNorm2d(2 * w)
        self.project1 = nn.Conv2d(2 * w, w, 1, bias=False)
        self.lateral0 = nn.Conv2d(w, w, 1, bias=False)
        self.pixels0 = PatchConv2d(c, w)  # the input again (a sum, not a concatenation)
        self.norm0 = TargetAwareBatchNorm2d(w)
        self.out = nn.Conv2d(w, 4 * out_channels, 1)  # 2 x 2 Q-values per action channel and 48 x 48 cell
        self.context: nn.Module | None = None
        if full_view:  # 6 x 6: a stride-2 block and a stride-1 one widen the receptive field from 46 px to the map
            self.context = nn.Sequential(BasicBlock(4 * w, 8 * w, 2), BasicBlock(8 * w, 8 * w))
            self.project3 = nn.Conv2d(8 * w, 4 * w, 1, bias=False)
            self.lateral2 = nn.Conv2d(4 * w, 4 * w, 1, bias=False)
            self.norm2 = TargetAwareBatchNorm2d(4 * w)
        _init_weights(self)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        f0 = self.stem(x)
        f1 = self.down1(f0)
        f2 = self.down2(f1)
        if self.context is not None:
            f2 = F.relu(self.norm2(self.lateral2(f2) + _up(self.project3(self.context(f2)), f2.shape[-2:])))
        y1 = F.relu(self.norm1(self.lateral1(f1) + _up(self.project2(f2), f1.shape[-2:])))
        y0 = F.relu(self.norm0(self.lateral0(f0) + self.pixels0(x) + _up(self.project1(y1), f0.shape[-2:])))
        return depth_to_space(self.out(y0))


class SmoothFCN(nn.Module):
    """A CPU network with a whole-map view and a Q-map that is smooth at 96 x 96: ``fast_fullview``'s encoder.

    Encoder as in ``FastFCN(full_view=True)``: the input's 2 x 2 blocks mixed to 48 x 48, stride-2 basic blocks to
    24 x 24, 12 x 12 and 6 x 6, so that every Q-value sees the whole map. The decoder adds 1x1 laterals of each
    encoder feature to the bilinearly upsampled coarser one up to 48 x 48, where a 1x1 convolution gives one Q-value
    per action channel and cell, and the Q-map is the bilinear x2 upsampling of that. This is the paper network's
    head in form: its last 1x1 convolution acts on bilinearly upsampled features, and a 1x1 convolution commutes with
    bilinear interpolation, so the paper's Q-map is a bilinear upsampling of a 48 x 48 one too. Neighbouring targets,
    nearly the same action, get nearly the same value and learn from each other's data; ``fast``'s head gives each
    pixel of a 2 x 2 block weights of its own (a checkerboard in its Q-maps).
    """

    def __init__(self, in_channels: int, out_channels: int, width: int = 16):
        super().__init__()
        w, c = width, in_channels
        self.stem = nn.Sequential(PatchConv2d(c, w), TargetAwareBatchNorm2d(w), nn.ReLU(True))
        self.down1 = BasicBlock(w, 2 * w, 2)  # 24
        self.down2 = BasicBlock(2 * w, 4 * w, 2)  # 12
        self.context = nn.Sequential(BasicBlock(4 * w, 8 * w, 2), BasicBlock(8 * w, 8 * w))  # 6: the whole map
        self.project3 = nn.Conv2d(8 * w, 4 * w, 1, bias=False)
        self.lateral2 = nn.Conv2d(4 * w, 4 * w, 1, bias=False)
        self.norm2 = TargetAwareBatchNorm2d(4 * w)
        self.project2 = nn.Conv2d(4 * w, 2 * w, 1, bias=False)
        self.lateral1 = nn.Conv2d(2 * w, 2 * w, 1, bias=False)
        self.norm1 = TargetAwareBatchNorm2d(2 * w)
        self.project1 = nn.Conv2d(2 * w, w, 1, bias=False)
        self.lateral0 = nn.Conv2d(w, w, 1, bias=False)
        self.norm0 = TargetAwareBatchNorm2d(w)
        self.out = nn.Conv2d(w, out_channels, 1)  # one Q-value per action channel and 48 x 48 cell
        _init_weights(self)

    def features(self, x: torch.Tensor) -> torch.Tensor:
        """The 48 x 48 features the 1x1 head reads."""
        f0 = self.stem(x)
        f1 = self.down1(f0)
        f2 = self.down2(f1)
        f2 = F.relu(self.norm2(self.lateral2(f2) + _up(self.project3(self.context(f2)), f2.shape[-2:])))
        y1 = F.relu(self.norm1(self.lateral1(f1) + _up(self.project2(f2), f1.shape[-2:])))
        return F.relu(self.norm0(self.lateral0(f0) + _up(self.project1(y1), f0.shape[-2:])))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return _up(self.out(self.features(x)), x.shape[-2:]).contiguous()


class SmoothEgoFCN(SmoothFCN):
    """``smooth`` with its whole Q-map conditioned on the robot's own state, which the egocentric map puts at its
    centre.

    Whether a lifting robot carries an object (painted on its own footprint) decides what every target is worth:
    carrying, a move earns 2 per metre the object comes nearer the receptacle; not carrying, nothing. ``smooth``
    can see the footprint from every pixel, but only through its whole encoder and decoder, and carrying states
    are about one in twenty of the replay (measured on a lifting_4 probe), so it never learnt the split (its Q-maps
    on carrying states do not follow the receptacle distance: docs/reproduction.md). Here the central 16 x 16
    pixels of every input channel (the robot's footprint and what it holds) go through one linear layer to a
    per-channel scale and shift of the head's features (FiLM), the same for every pixel: the carrying flag can
    switch the whole Q-map at once. The layer starts at zero, so an untrained ``smooth_ego`` is ``smooth``.

    ``own_channels`` picks the input channels whose central patch conditions the map (default: all of them, as
    ``smooth_ego``); ``smooth_ego_agent`` reads the agent map alone, where the carrying flag is, and none of what
    the other channels show beside the robot, which changes from decision to decision in every task (on rescue,
    where nothing is carried, ``smooth_ego`` learns far later than ``smooth``: docs/reproduction.md).

    ``own_scale`` multiplies the patch before the layer. The layer starts at zero and reads 256 pixels a channel,
    most of them near 1 on the robot's own footprint, so one SGD step moves its output about as far as a step of
    that many biases would: a gain the map's own weights do not have. ``smooth_ego_scaled`` divides the patch by its
    side (16), which brings that gain to about one bias's; ``smooth_ego_quarter`` divides it by 4 (a gain of 16).
    """

    PATCH = 16

    def __init__(self, in_channels: int, out_channels: int, width: int = 16,
                 own_channels: Sequence[int] | None = None, own_scale: float = 1.0):  # fmt: skip
        super().__init__(in_channels, out_channels, width)
        if own_channels is not None and not all(0 <= c < in_channels for c in own_channels):
            raise ConfigError(
                f"own_channels {list(own_channels)} name channels outside the input's 0 to {in_channels - 1}"
            )
        self.own_channels = None if own_channels is None else list(own_channels)
        self.own_scale = float(own_scale)
        conditioning = in_channels if own_channels is None else len(own_channels)
        self.own_state = nn.Linear(conditioning * self.PATCH * self.PATCH, 2 * width)
        nn.init.zeros_(self.own_state.weight)
        nn.init.zeros_(self.own_state.bias)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y0 = self.features(x)
        centre, half = x.shape[-1] // 2, self.PATCH // 2
        own = x if self.own_channels is None else x[:, self.own_channels]
        patch = own[:, :, centre - half : centre + half, centre - half : centre + half].reshape(x.shape[0], -1)
        if self.own_scale != 1.0:
            patch = patch * self.own_scale
        scale, shift = self.own_state(patch).chunk(2, dim=1)
        y0 = y0 * (1 + scale[:, :, None, None]) + shift[:, :, None, None]
        return _up(self.out(y0), x.shape[-2:]).contiguous()


class Trunk24FCN(nn.Module):
    """The paper network's shape at a CPU's cost: every stage at 24 x 24, a fraction of its width.

    The paper network keeps all four ResNet stages (64 to 512 channels) at 24 x 24 and sees the whole map through
    their depth; ``fast`` and ``smooth`` go down to 12 x 12 and 6 x 6 and bring the coarse context back through 1x1
    laterals. Here the input's 2 x 2 blocks are mixed by a 2 x 2 stride-2 convolution (``PatchConv2d``) to 48 x 48, a
    stride-2 basic block goes to 24 x 24, and six basic blocks of ``width`` channels stay there, dilated
    1, 1, 2, 2, 4, 4 so that six of them reach the whole map (a receptive-field radius of 29 cells of 4 px) at the
    cost of six undilated ones. The head is the paper's in form: a 1x1 convolution, bilinear x2 to 48 x 48 where a
    1x1 lateral of the stem adds the pixel-level detail, and a 1x1 convolution whose Q-map is bilinearly upsampled
    to 96 x 96 (smooth: no block pattern).
    """

    DILATIONS = (1, 1, 2, 2, 4, 4)

    def __init__(self, in_channels: int, out_channels: int, width: int = 24):
        super().__init__()
        w, w0, c = width, 16, in_channels
        self.stem = nn.Sequential(PatchConv2d(c, w0), TargetAwareBatchNorm2d(w0), nn.ReLU(True))
        self.down = BasicBlock(w0, w, 2)  # 24
        self.trunk = nn.Sequential(*(BasicBlock(w, w, dilation=d) for d in self.DILATIONS))
        self.head = _conv_bn_relu(w, w0, 1)
        self.lateral0 = nn.Conv2d(w0, w0, 1, bias=False)
        self.norm0 = TargetAwareBatchNorm2d(w0)
        self.out = nn.Conv2d(w0, out_channels, 1)  # one Q-value per action channel and 48 x 48 cell
        _init_weights(self)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        f0 = self.stem(x)
        y = self.head(self.trunk(self.down(f0)))
        y0 = F.relu(self.norm0(self.lateral0(f0) + _up(y, f0.shape[-2:])))
        return _up(self.out(y0), x.shape[-2:]).contiguous()


class FullResolutionFCN(nn.Module):
    """The first ``fast`` network (``fast_fullres``): a small ResNet U-Net whose last stage works at 96 x 96.

    Encoder: a 3x3 stride-2 stem (48 x 48 x w), then stride-2 basic blocks (24 x 24 x 2w, 12 x 12 x 4w). Decoder:
    bilinear x2 upsampling concatenated with the encoder feature (and, at full resolution, with the input itself)
    and mixed by 1x1 convolutions, as the paper's head does. Kept as the learner benchmark's baseline: its
    full-resolution stage (bilinear upsampling to 96 x 96, a concatenation and two 1x1 convolutions there) costs
    most of its update on a CPU, although it holds a tenth of the arithmetic.
    """

    def __init__(self, in_channels: int, out_channels: int, width: int = 16):
        super().__init__()
        w = width
        self.stem = _conv_bn_relu(in_channels, w, 3, stride=2)  # 48
        self.down1 = BasicBlock(w, 2 * w, 2)  # 24
        self.down2 = BasicBlock(2 * w, 4 * w, 2)  # 12
        self.up1 = _conv_bn_relu(4 * w + 2 * w, 2 * w, 1)  # 24
        self.up0 = _conv_bn_relu(2 * w + w, w, 1)  # 48
        self.full = _conv_bn_relu(w + in_channels, w // 2, 1)  # 96: the input's pixel-exact detail joins here
        self.out = nn.Conv2d(w // 2, out_channels, 1)
        _init_weights(self)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        f0 = self.stem(x)
        f1 = self.down1(f0)
        f2 = self.down2(f1)
        y = self.up1(torch.cat([_up(f2, f1.shape[-2:]), f1], 1))
        y = self.up0(torch.cat([_up(y, f0.shape[-2:]), f0], 1))
        y = self.full(torch.cat([_up(y, x.shape[-2:]), x], 1))
        return self.out(y)


NETWORKS: Registry[Callable[[int, int], nn.Module]] = Registry("network", error=ConfigError)
NETWORKS.register("paper", PaperFCN)  # the paper's ResNet-18 FCN, for GPUs
NETWORKS.register("fast", FastFCN)  # the CPU network
NETWORKS.register("fast_fullview", partial(FastFCN, full_view=True))  # the CPU network that sees the whole map
NETWORKS.register("smooth", SmoothFCN)  # whole-map view through 6 x 6, smooth Q-map
NETWORKS.register("smooth_ego", SmoothEgoFCN)  # smooth, its Q-map conditioned on the robot's own state (FiLM)
# the same, conditioned on the agent map's centre alone (the observation's second channel: DESIGN's channel order)
NETWORKS.register("smooth_ego_agent", partial(SmoothEgoFCN, own_channels=(AGENT_MAP_CHANNEL,)))
# the same as smooth_ego, its conditioning's input scaled by 1/16 (the gain of one bias, not of 256)
NETWORKS.register("smooth_ego_scaled", partial(SmoothEgoFCN, own_scale=1 / SmoothEgoFCN.PATCH))
# in between: its conditioning's input scaled by 1/4 (the gain of 16 biases)
NETWORKS.register("smooth_ego_quarter", partial(SmoothEgoFCN, own_scale=1 / 4))
NETWORKS.register("trunk24", Trunk24FCN)  # the paper network's 24 x 24 trunk at width 24, dilated to the whole map
NETWORKS.register("smooth_wide", partial(SmoothFCN, width=24))  # smooth at 1.5x the width
NETWORKS.register("fast_fullres", FullResolutionFCN)  # the first CPU network: the learner benchmark's baseline


def build_network(name: str, in_channels: int, out_channels: int) -> nn.Module:
    """A registered network (``paper`` or ``fast``) for ``in_channels`` inputs and ``out_channels`` output maps."""
    builder = NETWORKS[name]
    if in_channels < 1 or out_channels < 1:
        raise ConfigError(f"channel counts must be positive, got in={in_channels}, out={out_channels}")
    return builder(in_channels, out_channels)


class FlatQValues(nn.Module):
    """Wraps a fully convolutional network so it outputs flat ``C * H * W`` action values (TorchRL's QValueActor).

    With ``channels_last`` the input is laid out channels-last (the network's weights should be too): oneDNN's CPU
    convolutions, and the batch norms and upsamplings between them, run about twice as fast that way. The Q-values
    leave in float32 whatever precision the network ran in, so targets, losses and argmaxes are float32 math.
    """

    def __init__(self, network: nn.Module, channels_last: bool = False):
        super().__init__()
        self.network = network
        self.channels_last = channels_last

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        device = observation.device.type
        # Under autocast, straight to its dtype (the first convolution would cast a float32 copy again); the cast
        # and the layout change are one copy.
        dtype = torch.get_autocast_dtype(device) if torch.is_autocast_enabled(device) else torch.float32
        layout = torch.channels_last if self.channels_last else torch.preserve_format
        x = observation.to(dtype, memory_format=layout)
        return self.network(x).float().flatten(-3)
