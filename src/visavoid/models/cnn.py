"""The FumeBot CNN pilot (FumeBot paper Section 3.2) and its memory models (Sections 4.3-4.4).

Architectures (`ARCHS`):
- "fumebot", the published network, 80x60x1 in (60 rows by 80 columns): Conv 96 11x11
  stride 4 + ReLU, MaxPool 3/2, zero padding 1, Conv 256 5x5 + ReLU, MaxPool 3/2, padding 1,
  Conv 384 3x3 + ReLU, padding 1, Conv 384 3x3 + ReLU, padding 1, Conv 256 3x3 + ReLU,
  MaxPool 3/2 (padded by 1, the only way the 1x2 map of conv 5 pools to the paper's 256
  flattened inputs), Dense 4096 tanh + Dropout 0.5, Dense 4096 tanh + Dropout 0.5, Dense 3
  softmax: 21,570,243 parameters.
- "small", three small conv layers and one 128-wide tanh layer (72 k parameters): trains
  in minutes on a CPU.

Memory (`MEMORY`):
- "none": the current frame;
- "concat": the paper's snapshot memory: the bottom halves (80x30) of the frame
  `past_frames` back (top) and of the current frame (bottom), one 80x60 image;
- "stack": the frames `stack_offsets` back as channels;
- "recurrent": per-frame features of the small conv trunk into a GRU over the last
  `seq_len` frames (every `seq_stride`-th), trained on windows inside one episode.

Action memory (`prev_key`, with memory none, concat or stack): the key pressed at the
previous frame as three more input planes (one-hot, constant over the image), the memory
of "the previous action that the robot took" whose absence the paper blames for its
jagged driving. Training reads the operator's previous key (W at an episode's first frame);
driving, the pilot's own. `key_noise` replaces that key by a random one in a share of the
training samples, so that the network cannot just repeat it.

`CNNPilot` is the estimator: `fit(train, test)`, `scores(...)`, `save`/`load`
(`PATH.json` + `PATH.npz`, no pickle).

>>> net = build_network("fumebot", in_channels=1)
>>> sum(p.numel() for p in net.parameters())
21570243
>>> [tuple(s) for _, s in block_shapes(net, (1, 60, 80))][:3]
[(96, 13, 18), (96, 8, 10), (256, 3, 4)]
"""

from __future__ import annotations

import math
import time
import warnings
from collections import deque
from pathlib import Path

import numpy as np
import torch
from torch import nn

from visavoid.data.key_samples import (
    BALANCE,
    RAY_COUNT,
    SIDE_POINTS_M,
    KeySamples,
    class_weights,
    undersample,
)
from visavoid.errors import ConfigError
from visavoid.experts.key_operator import KEYS
from visavoid.models._checkpoint import (
    checkpoint_paths,
    read_json,
    read_npz,
    write_checkpoint,
)

ARCHS = ("fumebot", "small")
MEMORY = ("none", "concat", "stack", "recurrent")
_FORMAT = "visavoid-cnn"
_TRAIN_FORMAT = "visavoid-cnn-training"
#: `quantized()` runs convolutions with this many input channels or more in int8: conv 4
#: and 5 of the FumeBot network (384 in). With conv 3 (256 in) as well, the int8 network
#: pressed another key than float32 on 3 % of a test set and lost 1.4 points of accuracy
#: (PyTorch's dynamic quantisation reads activations at 7 bits); without it, 0.6 %.
INT8_CONV_MIN_IN = 300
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


def _onnx_int8(model, *, convs: bool):
    """ONNX Runtime's dynamic int8 quantisation of an exported network's dense layers (and
    convolutions past the first): int8 weights, activations quantised per call."""
    import logging
    import tempfile

    from onnxruntime.quantization import QuantType, quantize_dynamic

    first_conv = next(n.name for n in model.graph.node if n.op_type == "Conv")
    root, level = logging.getLogger(), logging.getLogger().level
    root.setLevel(logging.ERROR)  # quantize_dynamic logs pre-processing advice on the root logger
    try:
        with tempfile.TemporaryDirectory() as tmp:
            src, dst = Path(tmp) / "float32.onnx", Path(tmp) / "int8.onnx"
            src.write_bytes(model.SerializeToString())
            quantize_dynamic(
                src,
                dst,
                weight_type=QuantType.QInt8,
                op_types_to_quantize=["MatMul", "Gemm"] + (["Conv"] if convs else []),
                nodes_to_exclude=[first_conv],
            )
            return dst.read_bytes()
    finally:
        root.setLevel(level)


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


def partial_model_path(path) -> Path:
    """`PATH.partial`: where a run at `PATH` saves its model after every epoch (as
    `PATH.partial.json` / `.npz`), so that `PATH` keeps the previous model until the run ends.
    """
    json_path, _ = checkpoint_paths(path)
    return json_path.with_name(json_path.name[: -len(".json")] + ".partial")


def training_state_path(path) -> Path:
    """`PATH.train.pt`, where a run saved at `PATH` keeps what resuming it needs."""
    json_path, _ = checkpoint_paths(path)
    return json_path.with_name(json_path.name[: -len(".json")] + ".train.pt")


def block_shapes(net: nn.Sequential, input_shape: tuple[int, ...]) -> list[tuple[str, tuple]]:
    """(block name, output shape without the batch) after each top-level block of `net`."""
    x = torch.zeros(1, *input_shape)
    out = []
    with torch.no_grad():
        for name, block in net.named_children():
            x = block(x)
            out.append((name, tuple(x.shape[1:])))
    return out


#: the ray loss weighs each ray's squared error by 1 / (target + RAY_LOSS_NEAR): a ray
#: ending on an obstacle close by (what the ray memory is for, and 1 % of the rays) counts
#: up to 11 times one that sees nothing. Unweighted, the head read 0.4-0.8 m as 0.73 m.
RAY_LOSS_NEAR = 0.1


def _ray_loss(
    estimate: torch.Tensor, target: torch.Tensor, quantile: float | None = None
) -> torch.Tensor:
    """The ray head's loss: squared errors, or with `quantile` q the pinball loss, whose
    minimum is the q-quantile of the range given the frame (q < 0.5 reads a range the
    frame leaves unsure nearer than the mean would); both weighted toward near rays."""
    error = target - estimate
    if quantile is None:
        per_ray = error**2
    else:
        per_ray = torch.maximum(quantile * error, (quantile - 1) * error)
    return (per_ray / (target + RAY_LOSS_NEAR)).mean()


class _WeightAverage:
    """An exponential moving average of a network's parameters, warmed up so that the
    first steps do not drag the start in: decay min(`decay`, (1 + n) / (warmup + n)) after
    n updates. While the warm-up rules, the averaged steps are on average n / warmup steps
    old (under `decay` alone, 1 / (1 - decay)); it rules until n = (warmup - 1) /
    (1 - decay): with the usual warmup 10 and decay 0.9995, for the first 18,000 steps.
    `swap()` exchanges the network's weights with the average's in place (no copy), so
    the network is tested with the average, then goes on training."""

    def __init__(self, net: nn.Module, decay: float, warmup: float = 10.0):
        self.params = [p for p in net.parameters()]
        self.other = [p.detach().clone() for p in self.params]
        self.decay, self.updates, self.swapped = decay, 0, False
        self.warmup = warmup

    @torch.no_grad()
    def update(self) -> None:
        d = min(self.decay, (1 + self.updates) / (self.warmup + self.updates))
        for o, p in zip(self.other, self.params, strict=True):
            o.lerp_(p.detach(), 1.0 - d)
        self.updates += 1

    @torch.no_grad()
    def swap(self) -> None:
        for p, o in zip(self.params, self.other, strict=True):
            tmp = p.data
            p.data = o.data
            o.data = tmp
        self.swapped = not self.swapped

    def averaged(self) -> list[torch.Tensor]:
        return self.params if self.swapped else self.other

    def state(self) -> dict:
        return {"updates": self.updates, "weights": [t.detach().clone() for t in self.averaged()]}

    @torch.no_grad()
    def load(self, state: dict) -> None:
        weights = state["weights"]
        if len(weights) != len(self.other) or any(
            w.shape != o.shape for w, o in zip(weights, self.other, strict=True)
        ):
            raise ValueError("the saved weight average has other shapes than this network")
        for o, w in zip(self.other, weights, strict=True):
            o.copy_(w)
        self.updates = int(state["updates"])


class CNNPilot:
    """Frames -> one of the keys W+A, W, W+D.

    Args:
        arch: "fumebot" (the paper's network) or "small".
        memory: one of `MEMORY`.
        epochs: passes over the training set (the paper: 12, 15, 20, 40).
        lr: Adam learning rate (the paper: 1e-4); None = 1e-4 for "fumebot", 1e-3 for the
            small and recurrent networks.
        batch_size: the paper's 32 (windows of frames for "recurrent").
        balance: "undersample" (the paper: every class cut to the smallest), "weights"
            (class-weighted loss) or "none". Undersampling picks which frames are trained
            on; their memory inputs (past frames, windows) still come from whole episodes.
        past_frames: frames back of the "concat" memory (the paper: 10, 0.5 s at 20 fps).
        stack_offsets: frames back of each channel of the "stack" memory.
        seq_len: frames per window of the "recurrent" memory.
        seq_stride: frames between the window's frames.
        prev_key: also read the previous frame's key (action memory; not "recurrent").
        key_noise: share of training samples whose previous key is replaced by a random
            key, in [0, 1).
        side_weight: weight of a second training target against the key's loss: the
            clearance at `SIDE_POINTS_M` beside the robot (`side_clearance`, from the
            simulator), mostly out of view, so that a memory model's features must hold
            what left the view; 0 = no side head. Driving reads the keys only.
        ray_weight: weight of a third target: the range along `RAY_COUNT` rays across the
            camera's view (`ray_ranges`, from the simulator), what one frame shows; the
            `cnn` policy's ray memory carries these points once they leave the view.
            The head is a branch of its own (`RayBranchNet`), its squared errors weighted
            toward near rays (`RAY_LOSS_NEAR`). 0 = no ray head.
        ray_quantile: None (the default): the ray head estimates the mean range; q in
            (0, 1): it is trained with the pinball loss to estimate the q-quantile, so
            with q < 0.5 a range the frame leaves unsure (an obstacle at the view's edge)
            reads nearer, on the side the ray memory needs.
        ray_columns: the ray branch also reads a map of its own that keeps 20 of the
            frame's 80 columns (`_column_trunk`), where the trunk keeps 3 or 4: the outer
            rays end on obstacles in the last few columns. Needs ray_weight > 0, memory
            none, concat or stack.
        mirror: train on each sample mirrored left to right half of the time (W+A and W+D
            swapped, and the side targets' sides): the camera is centred and the operator
            symmetric, so the mirrored drive is one it could have made.
        average: decay of an exponential moving average of the weights, updated after every
            step (Polyak averaging; 0.999 averages over about 1,000 steps): the averaged
            weights are tested after every epoch, saved and driven, while Adam goes on
            from the raw ones (each epoch's record keeps their accuracy as
            "test_accuracy_raw"). 0 = none, the paper's last weights.
        average_warmup: the average's decay is min(average, (1 + n) / (average_warmup +
            n)) after n steps, so that it starts from the first weights without keeping
            them: until n = (average_warmup - 1) / (1 - average) the averaged steps are on
            average n / average_warmup steps old. 10 (the default) is the usual choice; 2
            makes it the plain mean of every step so far until then.
        seed: initial weights, shuffling and dropout.
        threads: torch threads while fitting (None: leave as is).

    Attributes (after fit):
        net_: the torch module. history_: per epoch {"loss", "train_accuracy",
        "test_accuracy", "seconds", "samples_per_s"}. class_counts_: the classes seen
        before and after balancing.
    """

    def __init__(
        self,
        arch: str = "small",
        memory: str = "none",
        *,
        epochs: int = 15,
        lr: float | None = None,
        batch_size: int = 32,
        balance: str = "undersample",
        past_frames: int = 10,
        stack_offsets: tuple[int, ...] = (0, 5, 10),
        seq_len: int = 8,
        seq_stride: int = 2,
        prev_key: bool = False,
        key_noise: float = 0.0,
        side_weight: float = 0.0,
        ray_weight: float = 0.0,
        ray_quantile: float | None = None,
        ray_columns: bool = False,
        mirror: bool = False,
        average: float = 0.0,
        average_warmup: float = 10.0,
        seed: int = 0,
        threads: int | None = None,
    ) -> None:
        if arch not in ARCHS:
            raise ConfigError(f"arch must be one of {ARCHS}. Got {arch!r}.")
        if memory not in MEMORY:
            raise ConfigError(f"memory must be one of {MEMORY}. Got {memory!r}.")
        if balance not in BALANCE:
            raise ConfigError(f"balance must be one of {BALANCE}. Got {balance!r}.")
        for name, value, low in (
            ("epochs", epochs, 1),
            ("batch_size", batch_size, 1),
            ("past_frames", past_frames, 1),
            ("seq_len", seq_len, 1),
            ("seq_stride", seq_stride, 1),
        ):
            if not isinstance(value, int) or value < low:
                raise ConfigError(f"{name} must be an int of at least {low}. Got {value!r}.")
        offsets = tuple(int(o) for o in stack_offsets)
        if not offsets or min(offsets) < 0 or len(set(offsets)) != len(offsets):
            raise ConfigError(f"stack_offsets must be distinct frame counts >= 0. Got {offsets}.")
        if lr is not None and not 0 < lr < 1:
            raise ConfigError(f"lr must be in (0, 1). Got {lr}.")
        if prev_key and memory == "recurrent":
            raise ConfigError(
                "prev_key works with memory none, concat or stack; the recurrent model keeps "
                "its own state."
            )
        if not 0 <= float(key_noise) < 1:
            raise ConfigError(f"key_noise must be in [0, 1). Got {key_noise}.")
        if key_noise and not prev_key:
            raise ConfigError("key_noise randomises the previous key: it needs prev_key.")
        for name, value in (("side_weight", side_weight), ("ray_weight", ray_weight)):
            if not 0 <= float(value) <= 100:
                raise ConfigError(f"{name} must be in [0, 100]. Got {value}.")
        self.arch, self.memory, self.epochs, self.batch_size = arch, memory, epochs, batch_size
        self.lr = (
            lr
            if lr is not None
            else (1e-4 if arch == "fumebot" and memory != "recurrent" else 1e-3)
        )
        self.balance = balance
        self.past_frames, self.stack_offsets = past_frames, offsets
        self.seq_len, self.seq_stride, self.seed, self.threads = seq_len, seq_stride, seed, threads
        self.prev_key, self.key_noise = bool(prev_key), float(key_noise)
        self.side_weight, self.mirror = float(side_weight), bool(mirror)
        self.ray_weight = float(ray_weight)
        if ray_quantile is not None and not 0 < float(ray_quantile) < 1:
            raise ConfigError(
                f"ray_quantile is the quantile the ray head estimates, in (0, 1) (0.3 reads "
                f"unsure ranges nearer; None = the mean). Got {ray_quantile}."
            )
        if ray_quantile is not None and not self.ray_weight:
            raise ConfigError("ray_quantile shapes the ray head's loss: it needs ray_weight > 0.")
        self.ray_quantile = None if ray_quantile is None else float(ray_quantile)
        if ray_columns and not (self.ray_weight and memory != "recurrent"):
            raise ConfigError(
                "ray_columns widens the ray head's branch: it needs ray_weight > 0 and memory "
                "none, concat or stack."
            )
        self.ray_columns = bool(ray_columns)
        if not 0 <= float(average) < 1:
            raise ConfigError(
                f"average is the decay of the weights' moving average, in [0, 1) (0.999 is "
                f"typical; 0 = none). Got {average}."
            )
        self.average = float(average)
        if not 1 < float(average_warmup) <= 1000:
            raise ConfigError(
                f"average_warmup must be in (1, 1000] (the average's decay is min(average, "
                f"(1 + n) / (average_warmup + n)) after n steps; 10 is usual). Got "
                f"{average_warmup}."
            )
        self.average_warmup = float(average_warmup)
        self._average: _WeightAverage | None = None
        self.net_: nn.Module | None = None
        self.history_: list[dict] = []
        self.class_counts_: dict = {}
        self.meta_: dict = {}

    # ---- inputs --------------------------------------------------------------------------
    @property
    def in_channels(self) -> int:
        """Input planes: the frames (stacked for "stack"), then 3 key planes with
        `prev_key`."""
        frames = len(self.stack_offsets) if self.memory == "stack" else 1
        return frames + (len(KEYS) if self.prev_key else 0)

    @staticmethod
    def previous_keys(samples: KeySamples, idx: np.ndarray) -> np.ndarray:
        """The key of the frame before each sample `idx` in its episode (W at the first)."""
        idx = np.asarray(idx)
        first = samples.frame[idx] == 0
        return np.where(first, KEYS.index("W"), samples.key[idx - (~first)]).astype(np.int64)

    @staticmethod
    def _with_key_planes(x: np.ndarray, keys: np.ndarray) -> np.ndarray:
        planes = np.zeros((len(x), len(KEYS), H, W), np.uint8)
        planes[np.arange(len(x)), np.asarray(keys, np.int64)] = 255
        return np.concatenate([x, planes], axis=1)

    @property
    def history_frames(self) -> int:
        """Past frames (besides the current one) the model reads."""
        return {
            "none": 0,
            "concat": self.past_frames,
            "stack": max(self.stack_offsets),
            "recurrent": (self.seq_len - 1) * self.seq_stride,
        }[self.memory]

    def inputs(
        self, samples: KeySamples, idx: np.ndarray, prev_keys: np.ndarray | None = None
    ) -> np.ndarray:
        """uint8 network inputs of samples `idx`: (n, C, 60, 80), or (n, T, 60, 80) for the
        recurrent model (oldest frame first). With `prev_key` the last 3 planes hold the
        previous key (`prev_keys`, default the recorded one: `previous_keys`)."""
        idx = np.asarray(idx)
        x = self._frame_inputs(samples, idx)
        if self.prev_key:
            keys = self.previous_keys(samples, idx) if prev_keys is None else prev_keys
            x = self._with_key_planes(x, keys)
        return x

    def _frame_inputs(self, samples: KeySamples, idx: np.ndarray) -> np.ndarray:
        g = samples.gray
        if self.memory == "none":
            return g[idx][:, None]
        if self.memory == "concat":
            past = g[samples.past(idx, self.past_frames)]
            return np.concatenate([past[:, H // 2 :], g[idx][:, H // 2 :]], axis=1)[:, None]
        if self.memory == "stack":
            return np.stack([g[samples.past(idx, o)] for o in self.stack_offsets], axis=1)
        backs = [(self.seq_len - 1 - k) * self.seq_stride for k in range(self.seq_len)]
        return np.stack([g[samples.past(idx, b)] for b in backs], axis=1)

    def input_from_history(
        self, frames: list[np.ndarray], prev_key: int | None = None
    ) -> np.ndarray:
        """The (1, ...) input from the frames seen so far in this episode (newest last),
        with the same clamping to the first frame as in training; `prev_key` (the index of
        the key pressed at the previous frame, None = W) feeds a `prev_key` model."""
        n = len(frames)

        def back(k):
            return frames[max(0, n - 1 - k)]

        if self.memory == "none":
            x = frames[-1][None, None]
        elif self.memory == "concat":
            x = np.concatenate([back(self.past_frames)[H // 2 :], frames[-1][H // 2 :]])[None, None]
        elif self.memory == "stack":
            x = np.stack([back(o) for o in self.stack_offsets])[None]
        else:
            backs = [(self.seq_len - 1 - k) * self.seq_stride for k in range(self.seq_len)]
            x = np.stack([back(b) for b in backs])[None]
        if self.prev_key:
            k = KEYS.index("W") if prev_key is None else int(prev_key)
            if not 0 <= k < len(KEYS):
                raise ValueError(f"prev_key must be a key index 0..{len(KEYS) - 1}. Got {k}.")
            x = self._with_key_planes(x, np.array([k]))
        return x

    # ---- training ------------------------------------------------------------------------
    def _mirrored(self, x, y, side, flip, rays=None):
        """Samples `flip` mirrored left to right: frames flipped, W+A and W+D swapped (in the
        label and the previous-key planes), left and right side targets swapped, the rays'
        order reversed. Returns (x, y, side), or (x, y, side, rays) when given `rays`."""
        if rays is not None:
            x, y, side = self._mirrored(x, y, side, flip)
            if flip.any():
                rays = rays.copy()
                rays[flip] = rays[flip][:, ::-1]
            return x, y, side, rays
        if not flip.any():
            return x, y, side
        x, y = x.copy(), y.copy()
        x[flip] = x[flip][..., ::-1]
        y[flip] = len(KEYS) - 1 - y[flip]  # W+A <-> W+D, W stays
        if self.prev_key:
            planes = x[flip]
            planes[:, -len(KEYS) :] = planes[:, -len(KEYS) :][:, ::-1]
            x[flip] = planes
        if side is not None:
            half = len(SIDE_POINTS_M) // 2  # the left points, then the right in the same order
            side = side.copy()
            side[flip] = np.concatenate([side[flip][:, half:], side[flip][:, :half]], axis=1)
        return x, y, side

    def _outputs(self, xb: torch.Tensor) -> torch.Tensor:
        out = self.net_(xb)
        return out[:, -1] if self.memory == "recurrent" else out

    def _logits(self, xb: torch.Tensor) -> torch.Tensor:
        return self._outputs(xb)[:, : len(KEYS)]

    @property
    def side_outputs(self) -> int:
        """Outputs of the side clearance head (0 without one)."""
        return len(SIDE_POINTS_M) if self.side_weight > 0 else 0

    @property
    def ray_outputs(self) -> int:
        """Outputs of the ray range head (0 without one); they follow the side head's."""
        return RAY_COUNT if self.ray_weight > 0 else 0

    def fit(
        self,
        train: KeySamples,
        test: KeySamples | None = None,
        *,
        train_idx: np.ndarray | None = None,
        test_idx: np.ndarray | None = None,
        progress=False,
        on_epoch=None,
        resume=None,
    ):
        """Train on the samples `train_idx` of `train` (all by default), balanced per
        `balance`; report accuracy on the samples `test_idx` of `test` per epoch. Past
        frames of the memory models come from the whole arrays, so a split by frames
        (the paper's) passes the same samples twice with disjoint indices. `on_epoch(self,
        record)` runs after every epoch (to save a long run as it goes, with `save` and
        `save_training_state`).

        `resume`: a path saved that way; training goes on from its last epoch with the
        same weights, Adam moments and random streams, so the result is the one an
        unbroken run of `epochs` would give on the same samples.

        Raises:
            CheckpointError: `resume` is missing, corrupt, or of another model.
            ValueError: `resume` already holds `epochs` epochs or more."""
        from tqdm import tqdm

        if len(train) == 0:
            raise ValueError("No training samples.")
        torch.manual_seed(self.seed)
        if self.threads:
            torch.set_num_threads(self.threads)
        rng = np.random.default_rng(self.seed)
        if self.side_weight > 0 and train.side is None:
            raise ConfigError(
                "side_weight > 0 trains a side clearance head: it needs samples with side "
                "targets (load_key_samples(..., side=True); `visavoid train cnn --side-weight` "
                "loads them)."
            )
        if self.ray_weight > 0 and train.rays is None:
            raise ConfigError(
                "ray_weight > 0 trains a ray range head: it needs samples with ray targets "
                "(load_key_samples(..., rays=True); `visavoid train cnn --ray-weight` loads "
                "them)."
            )
        self.net_ = build_network(
            self.arch,
            self.in_channels,
            self.memory,
            self.side_outputs,
            self.ray_outputs,
            self.ray_columns,
        )
        idx = np.arange(len(train)) if train_idx is None else np.asarray(train_idx)
        before = np.bincount(train.key[idx], minlength=len(KEYS))
        weight = None
        if self.balance == "undersample":
            idx = np.sort(idx[undersample(train.key[idx], self.seed)])
        elif self.balance == "weights":
            weight = torch.tensor(class_weights(train.key[idx]), dtype=torch.float32)
        self.class_counts_ = {
            "before": before.tolist(),
            "after": np.bincount(train.key[idx], minlength=len(KEYS)).tolist(),
        }
        loss_fn = nn.CrossEntropyLoss(weight=weight)
        opt = torch.optim.Adam(self.net_.parameters(), lr=self.lr)
        self.history_ = []
        self._average = (
            None
            if not self.average
            else _WeightAverage(self.net_, self.average, self.average_warmup)
        )
        first = 0 if resume is None else self._resume(resume, opt, rng)
        self._opt, self._rng = opt, rng
        for epoch in range(first, self.epochs):
            self.net_.train()
            order = rng.permutation(idx)
            t0, total, seen = time.perf_counter(), 0.0, 0
            bar = tqdm(
                range(0, len(order), self.batch_size),
                desc=f"epoch {epoch + 1}/{self.epochs}",
                unit="batch",
                disable=not progress,
                leave=False,
            )
            for start in bar:
                b = order[start : start + self.batch_size]
                keys = None
                if self.prev_key and self.key_noise > 0:
                    keys = self.previous_keys(train, b)
                    swap = rng.random(len(b)) < self.key_noise
                    keys[swap] = rng.integers(0, len(KEYS), int(swap.sum()))
                x, y = self.inputs(train, b, keys), train.key[b].astype(np.int64)
                side = None if train.side is None else train.side[b]
                rays = None if train.rays is None else train.rays[b]
                if self.mirror:
                    flip = rng.random(len(b)) < 0.5
                    if rays is None:  # the same random draws as before ray heads existed
                        x, y, side = self._mirrored(x, y, side, flip)
                    else:
                        x, y, side, rays = self._mirrored(x, y, side, flip, rays)
                xb = torch.from_numpy(x).float().div_(255.0)
                yb = torch.from_numpy(y)
                out = self._outputs(xb)
                loss = loss_fn(out[:, : len(KEYS)], yb)
                k, n_side = len(KEYS), self.side_outputs
                if n_side:
                    loss = loss + self.side_weight * nn.functional.mse_loss(
                        torch.sigmoid(out[:, k : k + n_side]), torch.from_numpy(side)
                    )
                if self.ray_outputs:
                    loss = loss + self.ray_weight * _ray_loss(
                        torch.sigmoid(out[:, k + n_side :]),
                        torch.from_numpy(rays),
                        self.ray_quantile,
                    )
                opt.zero_grad()
                loss.backward()
                opt.step()
                if self._average is not None:
                    self._average.update()
                total += float(loss.detach()) * len(b)
                seen += len(b)
            seconds = time.perf_counter() - t0
            raw = None
            if self._average is not None:
                if test is not None and len(test):
                    raw = self.accuracy(test, test_idx)
                self._average.swap()  # the averaged weights are tested, saved and driven
            record = {
                "epoch": epoch + 1,
                "loss": total / seen,
                "seconds": round(seconds, 2),
                "samples_per_s": round(seen / seconds, 1),
                "train_accuracy": self.accuracy(train, idx[: min(len(idx), 5000)]),
            }
            if test is not None and len(test):
                record["test_accuracy"] = self.accuracy(test, test_idx)
            if raw is not None:
                record["test_accuracy_raw"] = raw
            self.history_.append(record)
            if on_epoch is not None:
                self.net_.eval()
                on_epoch(self, record)
            if self._average is not None and epoch + 1 < self.epochs:
                self._average.swap()  # back to the raw weights, which Adam goes on from
            if progress:
                shown = {k: round(v, 4) for k, v in record.items() if k != "epoch"}
                tqdm.write(f"epoch {epoch + 1}: {shown}")
        self.net_.eval()
        return self

    def save_training_state(self, path) -> Path:
        """Write `PATH.train.pt` beside the model's `PATH.json` / `PATH.npz`: the epochs done,
        the weights, the optimiser's state and the random streams, all that
        `fit(resume=PATH)` needs to go on (tensors and plain values only: read back with
        `weights_only=True`). Written to a temporary file first, so that a run killed while
        writing keeps the previous one."""
        import json
        import os

        if getattr(self, "_opt", None) is None:
            raise RuntimeError("No training in progress: save_training_state runs from fit().")
        out = training_state_path(path)
        out.parent.mkdir(parents=True, exist_ok=True)
        state = {
            "format": _TRAIN_FORMAT,
            "epoch": len(self.history_),
            "params": json.dumps(self.params(), sort_keys=True),
            "history": json.dumps(self.history_),
            "model": self._raw_state(),
            "optimizer": self._opt.state_dict(),
            "torch_rng": torch.get_rng_state(),
            "numpy_rng": json.dumps(self._rng.bit_generator.state),
        }
        if self._average is not None:
            state["average"] = self._average.state()
        tmp = out.with_name(out.name + ".tmp")
        torch.save(state, tmp)
        os.replace(tmp, out)
        return out

    def _raw_state(self) -> dict:
        """The weights Adam trains (the averaged ones are in the network between epochs)."""
        sd = self.net_.state_dict()
        if self._average is None or not self._average.swapped:
            return sd
        raw = dict(
            zip((n for n, _ in self.net_.named_parameters()), self._average.other, strict=True)
        )
        return {k: raw.get(k, v) for k, v in sd.items()}

    def _resume(self, path, opt, rng) -> int:
        """Load the run saved at `path` into the fresh network, `opt` and `rng`; return the
        epochs it had done."""
        import json

        from visavoid.errors import CheckpointError

        state_path = training_state_path(path)
        if not state_path.is_file():
            raise CheckpointError(
                f"{state_path} not found: nothing to resume. A run saves it after every epoch "
                f"(`visavoid train cnn` does); start without resuming, or check --out."
            )
        try:
            state = torch.load(state_path, weights_only=True)
        except Exception as e:  # torch raises many types for a foreign or truncated file
            raise CheckpointError(
                f"{state_path} is not a readable training state ({type(e).__name__}: {e}); "
                f"it is corrupt or foreign: start the run again without resuming."
            ) from None
        if not isinstance(state, dict) or state.get("format") != _TRAIN_FORMAT:
            raise CheckpointError(f"{state_path}: not a visavoid CNN training state.")
        try:
            theirs = json.loads(state["params"])
            history = json.loads(state["history"])
            epoch = int(state["epoch"])
        except (KeyError, TypeError, ValueError) as e:
            raise CheckpointError(f"{state_path}: incomplete training state ({e}).") from None
        ours = self.params()
        defaults = {
            "ray_weight": 0.0,
            "ray_quantile": None,
            "ray_columns": False,
            "average": 0.0,
            "average_warmup": 10.0,
        }  # settings added since: a state without one had its default
        differ = sorted(
            k for k in ours if k != "epochs" and theirs.get(k, defaults.get(k)) != ours[k]
        )
        if differ:
            raise CheckpointError(
                f"{state_path}: the saved run differs in {', '.join(differ)} "
                f"(saved {[theirs.get(k) for k in differ]}, asked {[ours[k] for k in differ]}); "
                f"resume with the same settings, or start a new run."
            )
        if epoch != len(history) or epoch < 1:
            raise CheckpointError(f"{state_path}: {epoch} epochs but {len(history)} records.")
        if epoch >= self.epochs:
            raise ConfigError(
                f"The run at {path} has done {epoch} epochs already; ask for more than that "
                f"to go on (epochs {self.epochs})."
            )
        try:
            self.net_.load_state_dict(state["model"])
            opt.load_state_dict(state["optimizer"])
            torch.set_rng_state(state["torch_rng"])
            rng.bit_generator.state = json.loads(state["numpy_rng"])
            if self._average is not None:
                self._average.load(state["average"])
        except (KeyError, TypeError, ValueError, RuntimeError) as e:
            raise CheckpointError(
                f"{state_path}: the saved state does not fit this model ({e}); start the run again."
            ) from None
        self.history_ = history
        return epoch

    # ---- inference -----------------------------------------------------------------------
    def _check_fitted(self):
        if self.net_ is None:
            raise RuntimeError("The CNN pilot is not trained: call fit() or CNNPilot.load().")

    def scores_of_inputs(self, x: np.ndarray, batch: int = 256) -> np.ndarray:
        """(n, 3) softmax class scores of uint8 inputs `x` (as `inputs` makes them)."""
        return self.outputs_of_inputs(x, batch)[0]

    def outputs_of_inputs(self, x: np.ndarray, batch: int = 256) -> tuple[np.ndarray, dict]:
        """((n, 3) softmax class scores, {"side": (n, 8), "rays": (n, RAY_COUNT)} for the
        heads the model has, on their targets' [0, 1] scale) of uint8 inputs `x`, from one
        pass of the network."""
        self._check_fitted()
        k, n_side, n_ray = len(KEYS), self.side_outputs, self.ray_outputs
        scores, aux = [], []
        session = getattr(self, "_ort", None)
        if session is not None:  # the ONNX Runtime copy (`onnx()`)
            for s in range(0, len(x), batch):
                xb = np.ascontiguousarray(x[s : s + batch], np.float32) * np.float32(1 / 255)
                out = session.run(None, {"x": xb})[0]
                z = np.exp(out[:, :k] - out[:, :k].max(axis=1, keepdims=True))
                scores.append((z / z.sum(axis=1, keepdims=True)).astype(np.float32))
                aux.append((1 / (1 + np.exp(-out[:, k:]))).astype(np.float32))
        else:
            self.net_.eval()
            with torch.no_grad():
                for s in range(0, len(x), batch):
                    xb = torch.from_numpy(np.ascontiguousarray(x[s : s + batch])).float()
                    out = self._outputs(xb.div_(255.0))
                    scores.append(torch.softmax(out[:, :k], dim=-1).numpy())
                    aux.append(torch.sigmoid(out[:, k:]).numpy())
        scores = np.concatenate(scores) if scores else np.zeros((0, k), np.float32)
        aux = np.concatenate(aux) if aux else np.zeros((0, n_side + n_ray), np.float32)
        heads = {}
        if n_side:
            heads["side"] = aux[:, :n_side]
        if n_ray:
            heads["rays"] = aux[:, n_side : n_side + n_ray]
        return scores, heads

    def scores(self, samples: KeySamples, idx: np.ndarray | None = None) -> np.ndarray:
        """(n, 3) class scores of samples `idx` (all by default)."""
        idx = np.arange(len(samples)) if idx is None else np.asarray(idx)
        return (
            np.concatenate(
                [
                    self.scores_of_inputs(self.inputs(samples, idx[s : s + 1024]))
                    for s in range(0, len(idx), 1024)
                ]
            )
            if len(idx)
            else np.zeros((0, len(KEYS)), np.float32)
        )

    def side(self, samples: KeySamples, idx: np.ndarray | None = None) -> np.ndarray:
        """(n, 8) the side clearance head's estimates (targets' scale, [0, 1]) for samples
        `idx` (all by default).

        Raises:
            ValueError: the model has no side head (`side_weight` 0)."""
        if not self.side_outputs:
            raise ValueError("This model has no side clearance head (trained with side_weight 0).")
        return self._head(samples, idx, "side", self.side_outputs)

    def rays(self, samples: KeySamples, idx: np.ndarray | None = None) -> np.ndarray:
        """(n, RAY_COUNT) the ray range head's estimates (targets' scale, [0, 1]) for
        samples `idx` (all by default).

        Raises:
            ValueError: the model has no ray head (`ray_weight` 0)."""
        if not self.ray_outputs:
            raise ValueError("This model has no ray range head (trained with ray_weight 0).")
        return self._head(samples, idx, "rays", self.ray_outputs)

    def _head(self, samples, idx, name, width):
        self._check_fitted()
        idx = np.arange(len(samples)) if idx is None else np.asarray(idx)
        out = [
            self.outputs_of_inputs(self.inputs(samples, idx[s : s + 512]))[1][name]
            for s in range(0, len(idx), 512)
        ]
        return np.concatenate(out) if out else np.zeros((0, width), np.float32)

    def accuracy(self, samples: KeySamples, idx: np.ndarray | None = None) -> float:
        """Share of samples `idx` whose highest score is the key pressed."""
        idx = np.arange(len(samples)) if idx is None else np.asarray(idx)
        if len(idx) == 0:
            return math.nan
        return float(np.mean(self.scores(samples, idx).argmax(1) == samples.key[idx]))

    def quantized(self) -> CNNPilot:
        """A copy whose dense layers, and convolutions with at least `INT8_CONV_MIN_IN`
        input channels (as `UnfoldConv`), run with int8 weights (PyTorch dynamic
        quantisation), for fast CPU inference; the earlier convolutions stay float32."""
        import copy

        self._check_fitted()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            from torch.ao.quantization import quantize_dynamic

            q = copy.copy(self)
            net = copy.deepcopy(self.net_).eval()
            _unfold_convs(net, INT8_CONV_MIN_IN)
            q.net_ = quantize_dynamic(net, {nn.Linear}, torch.qint8)
        return q

    def onnx(self, *, int8: bool = True, threads: int = 1, convs: bool = True) -> CNNPilot:
        """A copy that runs in ONNX Runtime (the `onnx` extra), with int8 weights in the
        dense layers (and, with `convs`, the convolutions) by ONNX Runtime's dynamic
        quantisation; the first convolution, on one input channel, stays float32.

        Feedforward models only (memory none, concat, stack): a recurrent model runs in
        torch (`quantized()`).

        Raises:
            ImportError: onnxruntime or onnx is not installed (`pip install visavoid[onnx]`).
            ValueError: a recurrent model.
        """
        import copy
        import io

        self._check_fitted()
        if self.memory == "recurrent":
            raise ConfigError(
                "The ONNX Runtime path runs feedforward models (memory none, concat, stack); "
                "run a recurrent model with quantized() instead."
            )
        try:
            import onnx
            import onnxruntime as ort
        except ImportError:
            raise ImportError(
                "The ONNX Runtime path needs onnxruntime and onnx: pip install 'visavoid[onnx]'."
            ) from None
        net = copy.deepcopy(self.net_).eval()
        buf = io.BytesIO()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            torch.onnx.export(
                net,
                (torch.zeros(1, self.in_channels, H, W),),
                buf,
                dynamo=False,
                input_names=["x"],
                output_names=["logits"],
                dynamic_axes={"x": {0: "n"}, "logits": {0: "n"}},
                opset_version=17,
            )
        model = buf.getvalue()
        if int8:
            model = _onnx_int8(onnx.load_from_string(model), convs=convs)
        options = ort.SessionOptions()
        options.intra_op_num_threads = int(threads)
        options.inter_op_num_threads = 1
        options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        q = copy.copy(self)
        q._ort = ort.InferenceSession(model, options, providers=["CPUExecutionProvider"])
        q.onnx_ops_ = sorted({n.op_type for n in onnx.load_from_string(model).graph.node})
        return q

    def new_history(self) -> deque:
        """A frame buffer long enough for this model's memory."""
        return deque(maxlen=self.history_frames + 1)

    # ---- files ---------------------------------------------------------------------------
    def params(self) -> dict:
        return {
            "arch": self.arch,
            "memory": self.memory,
            "epochs": self.epochs,
            "lr": self.lr,
            "batch_size": self.batch_size,
            "balance": self.balance,
            "past_frames": self.past_frames,
            "stack_offsets": list(self.stack_offsets),
            "seq_len": self.seq_len,
            "seq_stride": self.seq_stride,
            "prev_key": self.prev_key,
            "key_noise": self.key_noise,
            "side_weight": self.side_weight,
            "ray_weight": self.ray_weight,
            "ray_quantile": self.ray_quantile,
            "ray_columns": self.ray_columns,
            "mirror": self.mirror,
            "average": self.average,
            "average_warmup": self.average_warmup,
            "seed": self.seed,
        }

    def save(self, path) -> tuple[Path, Path]:
        """Write `PATH.json` (parameters, history, meta) and `PATH.npz` (weights)."""
        self._check_fitted()
        json_path, npz_path = checkpoint_paths(path)
        state = {k: v.detach().cpu().numpy() for k, v in self.net_.state_dict().items()}
        doc = {
            "format": _FORMAT,
            "format_version": 1,
            "keys": list(KEYS),
            "params": self.params(),
            "history": self.history_,
            "class_counts": self.class_counts_,
            "meta": self.meta_,
        }
        # a run killed while saving keeps the previous model (both files) as it was
        write_checkpoint(
            json_path, npz_path, doc, {k.replace(".", "/"): v for k, v in state.items()}
        )
        return json_path, npz_path

    @classmethod
    def load(cls, path) -> CNNPilot:
        """Read a model written by `save`, checking every array's name and shape.

        Raises:
            CheckpointError: missing, foreign or corrupt files, or weights of another model.
        """
        from visavoid.errors import CheckpointError

        json_path, npz_path = checkpoint_paths(path)
        doc = read_json(json_path, "CNNPilot")
        if doc.get("format") != _FORMAT:
            raise CheckpointError(
                f"{json_path}: not a visavoid CNN model (format {doc.get('format')!r}); "
                f"train one with `visavoid train cnn`."
            )
        if doc.get("format_version") != 1:
            raise CheckpointError(
                f"{json_path}: format version {doc.get('format_version')!r}, this code reads 1;"
                f" upgrade visavoid or train the model again."
            )
        if doc.get("keys") != list(KEYS):
            raise CheckpointError(f"{json_path}: key order {doc.get('keys')}, expected {KEYS}.")
        params = dict(doc.get("params") or {})
        try:
            params["stack_offsets"] = tuple(params.get("stack_offsets", (0, 5, 10)))
            model = cls(**params)
        except (TypeError, ValueError) as e:
            raise CheckpointError(f"{json_path}: bad parameters ({e}); train it again.") from None
        net = build_network(
            model.arch,
            model.in_channels,
            model.memory,
            model.side_outputs,
            model.ray_outputs,
            model.ray_columns,
        )
        shapes = {k.replace(".", "/"): tuple(v.shape) for k, v in net.state_dict().items()}
        arrays = read_npz(npz_path, shapes, json_path)
        net.load_state_dict({k.replace("/", "."): torch.from_numpy(v) for k, v in arrays.items()})
        net.eval()
        model.net_ = net
        model.history_ = list(doc.get("history") or [])
        model.class_counts_ = dict(doc.get("class_counts") or {})
        model.meta_ = dict(doc.get("meta") or {})
        return model
