"""The FumeBot CNN's networks (FumeBot paper Section 3.2), untrained: `build_network`.

Architectures (`ARCHS`):
- "fumebot", the published network, 80x60x1 in (60 rows by 80 columns): Conv 96 11x11
  stride 4 + ReLU, MaxPool 3/2, zero padding 1, Conv 256 5x5 + ReLU, MaxPool 3/2, padding 1,
  Conv 384 3x3 + ReLU, padding 1, Conv 384 3x3 + ReLU, padding 1, Conv 256 3x3 + ReLU,
  MaxPool 3/2 (padded by 1, the only way the 1x2 map of conv 5 pools to the paper's 256
  flattened inputs), Dense 4096 tanh + Dropout 0.5, Dense 4096 tanh + Dropout 0.5, Dense 3
  softmax: 21,570,243 parameters.
- "small", three small conv layers and one 128-wide tanh layer (72 k parameters): trains
  in minutes on a CPU.
- the recurrent memory's `RecurrentNet`: the small conv trunk per frame into a GRU.

Heads beyond the 3 key logits: the side clearance outputs follow them, then the ray range
outputs, on a branch of their own (`RayBranchNet`). `UnfoldConv` computes a convolution as
unfold + `nn.Linear`, for int8 dynamic quantisation (`visavoid.fumebot.cnn_runtime`).

>>> net = build_network("fumebot", in_channels=1)
>>> sum(p.numel() for p in net.parameters())
21570243
>>> [tuple(s) for _, s in block_shapes(net, (1, 60, 80))][:3]
[(96, 13, 18), (96, 8, 10), (256, 3, 4)]
"""

from __future__ import annotations

import torch
from torch import nn

from visavoid.errors import ConfigError
from visavoid.robot.fumebot_keys import KEYS

ARCHS = ("fumebot", "small")
#: the frame the networks read: 60 rows by 80 columns
H, W = 60, 80


def _fumebot_blocks(c: int, out: int = len(KEYS)) -> nn.Sequential:
    pad = nn.ZeroPad2d(1)
    return nn.Sequential(
        nn.Sequential(nn.Conv2d(c, 96, 11, stride=4), nn.ReLU()),  # conv1 -> 96x13x18
        nn.Sequential(nn.MaxPool2d(3, 2), pad),  # pool1 + pad -> 96x8x10
        nn.Sequential(nn.Conv2d(96, 256, 5), nn.ReLU(), nn.MaxPool2d(3, 2), pad),  # 256x3x4
        nn.Sequential(nn.Conv2d(256, 384, 3), nn.ReLU(), pad),  # conv3 + pad -> 384x3x4
        nn.Sequential(nn.Conv2d(384, 384, 3), nn.ReLU(), pad),  # conv4 + pad -> 384x3x4
        nn.Sequential(nn.Conv2d(384, 256, 3), nn.ReLU(), nn.MaxPool2d(3, 2, padding=1)),
        nn.Flatten(),  # 256
        nn.Sequential(nn.Linear(256, 4096), nn.Tanh(), nn.Dropout(0.5)),
        nn.Sequential(nn.Linear(4096, 4096), nn.Tanh(), nn.Dropout(0.5)),
        nn.Linear(4096, out),  # softmax in `scores`; the loss takes logits
    )


def _small_trunk(c: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Sequential(nn.Conv2d(c, 16, 5, stride=2), nn.ReLU(), nn.MaxPool2d(2)),  # 16x14x19
        nn.Sequential(nn.Conv2d(16, 32, 3), nn.ReLU(), nn.MaxPool2d(2)),  # 32x6x8
        nn.Sequential(nn.Conv2d(32, 64, 3), nn.ReLU(), nn.MaxPool2d(2)),  # 64x2x3
        nn.Flatten(),  # 384
    )


def _small_blocks(c: int, out: int = len(KEYS)) -> nn.Sequential:
    return nn.Sequential(
        *_small_trunk(c),
        nn.Sequential(nn.Linear(384, 128), nn.Tanh(), nn.Dropout(0.3)),
        nn.Linear(128, out),
    )


class UnfoldConv(nn.Module):
    """A convolution computed as unfold + `nn.Linear` (the same numbers), so that dynamic
    int8 quantisation, which covers linear layers only, covers it too. On the FumeBot
    network's small late maps (3x4 in, 1x2 out) the convolutions read more weight bytes
    than they compute with, so int8 weights are what makes them fast."""

    def __init__(self, conv: nn.Conv2d):
        super().__init__()
        if conv.groups != 1 or conv.dilation != (1, 1) or conv.padding != (0, 0):
            raise ValueError("UnfoldConv takes plain, unpadded, ungrouped convolutions.")
        self.kernel, self.stride = conv.kernel_size, conv.stride
        out_c = conv.out_channels
        self.linear = nn.Linear(conv.in_channels * self.kernel[0] * self.kernel[1], out_c)
        with torch.no_grad():
            self.linear.weight.copy_(conv.weight.reshape(out_c, -1))
            self.linear.bias.copy_(conv.bias)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        n, _, h, w = x.shape
        ho = (h - self.kernel[0]) // self.stride[0] + 1
        wo = (w - self.kernel[1]) // self.stride[1] + 1
        cols = nn.functional.unfold(x, self.kernel, stride=self.stride)  # (N, C*k*k, L)
        out = self.linear(cols.transpose(1, 2))  # (N, L, out)
        return out.transpose(1, 2).reshape(n, -1, ho, wo)


def _unfold_convs(module: nn.Module, min_in_channels: int = 2) -> None:
    """Replace, in place, every Conv2d with at least `min_in_channels` inputs by an
    `UnfoldConv` (the 1-channel first layer stays a convolution: it is compute-bound)."""
    for name, child in module.named_children():
        if isinstance(child, nn.Conv2d) and child.in_channels >= min_in_channels:
            setattr(module, name, UnfoldConv(child))
        else:
            _unfold_convs(child, min_in_channels)


class RecurrentNet(nn.Module):
    """Small conv trunk per frame -> GRU -> 3 logits per time step; input (N, T, 60, 80)."""

    def __init__(self, hidden: int = 64, out: int = len(KEYS)):
        super().__init__()
        self.trunk = _small_trunk(1)
        self.project = nn.Sequential(nn.Linear(384, 128), nn.Tanh())
        self.gru = nn.GRU(128, hidden, batch_first=True)
        self.head = nn.Linear(hidden, out)

    def features(self, x: torch.Tensor) -> torch.Tensor:
        """(N, T, 60, 80) frames -> (N, T, 128) per-frame features."""
        n, t = x.shape[:2]
        return self.project(self.trunk(x.reshape(n * t, 1, H, W))).reshape(n, t, -1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out, _ = self.gru(self.features(x))
        return self.head(out)  # (N, T, 3)


def _column_trunk(c: int) -> nn.Sequential:
    """Convolutions that keep a quarter of the frame's columns: (c, 60, 80) -> 32x2x20
    flattened (1,280), for a ray head that must place an obstacle within a few pixel
    columns of the view's edge (the trunks pool the width down to 3 or 4 columns)."""
    return nn.Sequential(
        nn.Conv2d(c, 16, 5, stride=2, padding=2),  # 16x30x40
        nn.ReLU(),
        nn.Conv2d(16, 32, 3, stride=2, padding=1),  # 32x15x20
        nn.ReLU(),
        nn.Conv2d(32, 32, 3, stride=(2, 1), padding=1),  # 32x8x20
        nn.ReLU(),
        nn.MaxPool2d((4, 1)),  # 32x2x20
        nn.Flatten(),
    )


#: features of `_column_trunk`
COLUMN_FEATURES = 32 * 2 * 20


class RayBranchNet(nn.Module):
    """A network of `_fumebot_blocks` or `_small_blocks` with the ray range head on a branch
    of its own from the flattened convolutional features (two dense layers, no dropout),
    beside the dense layers of the keys: sharing the key head's dropout bottleneck, the
    ranges regressed to their mean (far) near obstacles. With `columns` the branch also
    reads a column map of the input of its own (`_column_trunk`). Outputs the key logits
    and side outputs, then the rays, as one (N, 3 + side + rays) tensor like the other
    networks."""

    def __init__(
        self,
        blocks: nn.Sequential,
        rays: int,
        hidden: int = 256,
        *,
        columns: bool = False,
    ):
        super().__init__()
        cut = next(i for i, b in enumerate(blocks) if isinstance(b, nn.Flatten)) + 1
        self.trunk, self.head = blocks[:cut], blocks[cut:]
        width = self.head[0][0].in_features
        first = next(m for m in self.trunk.modules() if isinstance(m, nn.Conv2d))
        self.columns = _column_trunk(first.in_channels) if columns else None
        width += COLUMN_FEATURES if columns else 0
        self.rays = nn.Sequential(nn.Linear(width, hidden), nn.ReLU(), nn.Linear(hidden, rays))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h = self.trunk(x)
        r = h if self.columns is None else torch.cat([h, self.columns(x)], dim=1)
        return torch.cat([self.head(h), self.rays(r)], dim=1)


def build_network(
    arch: str,
    in_channels: int = 1,
    memory: str = "none",
    side_outputs: int = 0,
    ray_outputs: int = 0,
    ray_columns: bool = False,
) -> nn.Module:
    """The untrained network of `arch` for `in_channels` input planes (or the recurrent one),
    with `side_outputs` more outputs after the 3 key logits (the side clearance head) and
    then `ray_outputs` (the ray range head: on a branch of its own, `RayBranchNet`, except
    in the recurrent network, where it shares the last layer; `ray_columns`: the branch
    reads a column map of its own as well)."""
    out = len(KEYS) + side_outputs
    if ray_columns and not (ray_outputs and memory != "recurrent"):
        raise ConfigError(
            "ray_columns widens the ray branch: it needs ray_outputs > 0 and memory none, "
            "concat or stack."
        )
    if memory == "recurrent":
        return RecurrentNet(out=out + ray_outputs)
    if arch not in ARCHS:
        raise ConfigError(f"CNN arch must be one of {ARCHS}. Got {arch!r}.")
    blocks = (_fumebot_blocks if arch == "fumebot" else _small_blocks)(in_channels, out)
    return RayBranchNet(blocks, ray_outputs, columns=ray_columns) if ray_outputs else blocks


def block_shapes(net: nn.Sequential, input_shape: tuple[int, ...]) -> list[tuple[str, tuple]]:
    """(block name, output shape without the batch) after each top-level block of `net`."""
    x = torch.zeros(1, *input_shape)
    out = []
    with torch.no_grad():
        for name, block in net.named_children():
            x = block(x)
            out.append((name, tuple(x.shape[1:])))
    return out
