"""The FumeBot CNN pilot (FumeBot paper Section 3.2) and its memory models (Sections 4.3-4.4).

`CNNPilot` is the estimator and the one entry point: `CNNPilot(...)`, `fit(train, test)`,
`scores(...)` / `outputs_of_inputs(x)`, `quantized()`, `onnx(int8=...)`, `save` / `load`
(`PATH.json` + `PATH.npz`, no pickle). Each of its jobs lives in a module of its own:

- `visavoid.fumebot.cnn_nets`: the networks (`ARCHS`: the published "fumebot" network and a
  "small" one; `RecurrentNet`; the ray head's branch `RayBranchNet`), `build_network`;
- `visavoid.fumebot.cnn_inputs`: the input planes of each memory (`MEMORY`: none, concat,
  stack, recurrent) and of the previous key, from recorded samples or a live episode;
- `visavoid.fumebot.cnn_train`: the training loop, the weight average, resuming a run;
- `visavoid.fumebot.cnn_runtime`: the runtimes (torch, torch int8, ONNX Runtime) behind one
  interface: the pilot, and the `cnn` policy, call the same methods whichever runs it;
- `visavoid.fumebot.cnn_io`: the model files.

The names that lived here before (`build_network`, `block_shapes`, `RayBranchNet`,
`UnfoldConv`, `partial_model_path`, ...) are imported from those modules below, so that
`from visavoid.fumebot.cnn import ...` keeps working.

>>> net = build_network("fumebot", in_channels=1)
>>> sum(p.numel() for p in net.parameters())
21570243
>>> [tuple(s) for _, s in block_shapes(net, (1, 60, 80))][:3]
[(96, 13, 18), (96, 8, 10), (256, 3, 4)]
"""

from __future__ import annotations

import copy
import math
from collections import deque
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
import torch
from pydantic import Field, ValidationInfo, field_validator
from torch import nn

from visavoid.core.config import config, to_dict
from visavoid.fumebot.cnn_inputs import MEMORY, InputLayout, previous_keys
from visavoid.fumebot.cnn_io import load_pilot, save_pilot
from visavoid.fumebot.cnn_nets import (
    ARCHS,
    COLUMN_FEATURES,
    H,
    RayBranchNet,
    RecurrentNet,
    UnfoldConv,
    W,
    block_shapes,
    build_network,
)
from visavoid.fumebot.cnn_nets import _unfold_convs as _unfold_convs  # its earlier home
from visavoid.fumebot.cnn_runtime import (
    INT8_CONV_MIN_IN,
    CNNRuntime,
    OnnxRuntime,
    TorchRuntime,
    onnx_runtime,
    torch_int8,
)
from visavoid.fumebot.cnn_train import (
    RAY_LOSS_NEAR,
    TrainingRun,
    WeightAverage,
    partial_model_path,
    ray_loss,
    training_state_path,
)
from visavoid.fumebot.samples import RAY_COUNT, SIDE_POINTS_M, KeySamples
from visavoid.robot.fumebot_keys import KEYS

# private names that tests and benchmarks imported from here when everything lived here
_ray_loss = ray_loss
_WeightAverage = WeightAverage

__all__ = [
    "ARCHS",
    "COLUMN_FEATURES",
    "INT8_CONV_MIN_IN",
    "MEMORY",
    "RAY_LOSS_NEAR",
    "CNNConfig",
    "CNNPilot",
    "CNNRuntime",
    "H",
    "InputLayout",
    "OnnxRuntime",
    "RayBranchNet",
    "RecurrentNet",
    "TorchRuntime",
    "UnfoldConv",
    "W",
    "block_shapes",
    "build_network",
    "partial_model_path",
    "training_state_path",
]


@config("the cnn model")
class CNNConfig:
    """The settings of a `CNNPilot`, each with its constraint: what `CNNPilot(...)` is
    built with, what `params()` gives and what the model file saves ("params").

    Attributes:
        arch: "fumebot" (the paper's network) or "small" (`ARCHS`).
        memory: one of `MEMORY`.
        epochs: passes over the training set (the paper: 12, 15, 20, 40).
        lr: Adam learning rate, in (0, 1) (the paper: 1e-4); None (given) = 1e-4 for
            "fumebot", 1e-3 for the small and recurrent networks: the config holds the
            rate chosen.
        batch_size: the paper's 32 (windows of frames for "recurrent").
        balance: "undersample" (the paper: every class cut to the smallest), "weights"
            (class-weighted loss) or "none" (`BALANCE`). Undersampling picks which frames
            are trained on; their memory inputs (past frames, windows) still come from
            whole episodes.
        past_frames: frames back of the "concat" memory (the paper: 10, 0.5 s at 20 fps).
        stack_offsets: frames back of each channel of the "stack" memory: at least one,
            distinct, each >= 0.
        seq_len: frames per window of the "recurrent" memory.
        seq_stride: frames between the window's frames.
        prev_key: also read the previous frame's key (action memory; memory none, concat
            or stack: the recurrent model keeps its own state).
        goal: also read where the course's goal lies from the robot (`goal_planes`: the
            plan; memory none, concat or stack); trained from the simulator's poses,
            driven from the goal given at the start and the robot's odometry.
        key_noise: share of training samples whose previous key is replaced by a random
            key, in [0, 1); needs `prev_key`.
        side_weight: weight, in [0, 100], of a second training target against the key's
            loss: the clearance at `SIDE_POINTS_M` beside the robot (`side_clearance`,
            from the simulator), mostly out of view, so that a memory model's features must
            hold what left the view; 0 = no side head. Driving reads the keys only.
        ray_weight: weight, in [0, 100], of a third target: the range along `RAY_COUNT`
            rays across the camera's view (`ray_ranges`, from the simulator), what one
            frame shows; the `cnn` policy's ray memory carries these points once they leave
            the view. The head is a branch of its own (`RayBranchNet`), its squared errors
            weighted toward near rays (`RAY_LOSS_NEAR`). 0 = no ray head.
        ray_columns: the ray branch also reads a map of its own that keeps 20 of the
            frame's 80 columns (`_column_trunk`), where the trunk keeps 3 or 4: the outer
            rays end on obstacles in the last few columns. Needs ray_weight > 0, memory
            none, concat or stack.
        mirror: train on each sample mirrored left to right half of the time (W+A and W+D
            swapped, and the side targets' sides): the camera is centred and the operator
            symmetric, so the mirrored drive is one it could have made.
        average: decay of an exponential moving average of the weights, in [0, 1), updated
            after every step (Polyak averaging; 0.999 averages over about 1,000 steps): the
            averaged weights are tested after every epoch, saved and driven, while Adam goes
            on from the raw ones (each epoch's record keeps their accuracy as
            "test_accuracy_raw"). 0 = none, the paper's last weights.
        average_warmup: in (1, 1000]: the average's decay is min(average, (1 + n) /
            (average_warmup + n)) after n steps, so that it starts from the first weights
            without keeping them: until n = (average_warmup - 1) / (1 - average) the
            averaged steps are on average n / average_warmup steps old. 10 (the default) is
            the usual choice; 2 makes it the plain mean of every step so far until then.
        seed: initial weights, shuffling and dropout (>= 0).
        threads: torch threads while fitting (>= 1; None: leave as is); a speed setting,
            which a resumed run may change.

    >>> CNNConfig(memory="recurrent", prev_key=True)  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    visavoid.errors.ConfigError: The cnn model: prev_key works with memory none, concat or ...
    """

    arch: Literal["fumebot", "small"] = "small"
    memory: Literal["none", "concat", "stack", "recurrent"] = "none"
    epochs: Annotated[int, Field(ge=1)] = 15
    lr: Annotated[float, Field(gt=0, lt=1)] | None = Field(None, validate_default=True)
    batch_size: Annotated[int, Field(ge=1)] = 32
    balance: Literal["undersample", "weights", "none"] = "undersample"
    past_frames: Annotated[int, Field(ge=1)] = 10
    stack_offsets: tuple[Annotated[int, Field(ge=0)], ...] = (0, 5, 10)
    seq_len: Annotated[int, Field(ge=1)] = 8
    seq_stride: Annotated[int, Field(ge=1)] = 2
    prev_key: bool = False
    goal: bool = False
    key_noise: Annotated[float, Field(ge=0, lt=1)] = 0.0
    side_weight: Annotated[float, Field(ge=0, le=100)] = 0.0
    ray_weight: Annotated[float, Field(ge=0, le=100)] = 0.0
    ray_columns: bool = False
    mirror: bool = False
    average: Annotated[float, Field(ge=0, lt=1)] = 0.0
    average_warmup: Annotated[float, Field(gt=1, le=1000)] = 10.0
    seed: Annotated[int, Field(ge=0)] = 0
    threads: Annotated[int, Field(ge=1)] | None = None

    @field_validator("lr")
    @classmethod
    def _default_lr(cls, lr, info: ValidationInfo):
        if lr is not None or "arch" not in info.data or "memory" not in info.data:
            return lr  # given, or a bad arch or memory (that error is raised)
        fumebot = info.data["arch"] == "fumebot" and info.data["memory"] != "recurrent"
        return 1e-4 if fumebot else 1e-3

    @field_validator("stack_offsets")
    @classmethod
    def _distinct(cls, offsets):
        if not offsets or len(set(offsets)) != len(offsets):
            raise ValueError(f"needs at least one frame count, all distinct. Got {offsets}.")
        return offsets

    def __post_init__(self):
        if self.prev_key and self.memory == "recurrent":
            raise ValueError(
                "prev_key works with memory none, concat or stack; the recurrent model keeps "
                "its own state. Got prev_key with memory recurrent."
            )
        if self.goal and self.memory == "recurrent":
            raise ValueError(
                "goal works with memory none, concat or stack (its planes join the frames'). "
                "Got goal with memory recurrent."
            )
        if self.key_noise and not self.prev_key:
            raise ValueError(
                f"key_noise needs prev_key (it randomises the previous key). Got key_noise "
                f"{self.key_noise} without prev_key."
            )
        if self.ray_columns and not (self.ray_weight > 0 and self.memory != "recurrent"):
            raise ValueError(
                f"ray_columns needs ray_weight > 0 and memory none, concat or stack (it widens "
                f"the ray head's branch). Got ray_weight {self.ray_weight} and memory "
                f"{self.memory}."
            )


class CNNPilot:
    """Frames -> one of the keys W+A, W, W+D.

    Args:
        arch, memory, ...: the fields of `CNNConfig` (see it for each one's meaning and
            constraint), checked at once: a bad value, alone or with the others, raises one
            `ConfigError` ("The cnn model's epochs must be ≥ 1. Got 0.").

    Attributes:
        config: the `CNNConfig` it was built with; each of its fields is also a read-only
            attribute (`pilot.arch`, `pilot.ray_weight`, ..., `pilot.lr` the rate chosen).

    Attributes (after fit or load):
        net_: the torch module (int8 after `quantized()`). runtime_: what runs it
        (`visavoid.fumebot.cnn_runtime`). history_: per epoch {"loss", "train_accuracy",
        "test_accuracy", "seconds", "samples_per_s"}. class_counts_: the classes seen
        before and after balancing. meta_: what the caller recorded (the data, the split).

    Raises:
        ConfigError: a bad setting.

    >>> from visavoid.fumebot.samples import KeySamples
    >>> rng = np.random.default_rng(0)
    >>> s = KeySamples(
    ...     rng.integers(0, 256, (64, 60, 80), dtype=np.uint8),
    ...     rng.integers(0, 3, 64).astype(np.int8), np.zeros(64, int), np.arange(64))
    >>> pilot = CNNPilot("small", "stack", stack_offsets=(0, 2), epochs=1).fit(s)
    >>> history = pilot.new_history()
    >>> history.extend(s.gray[:3])
    >>> scores, heads = pilot.quantized().outputs_of_inputs(pilot.input_from_history(list(history)))
    >>> scores.shape, heads
    ((1, 3), {})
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
        goal: bool = False,
        key_noise: float = 0.0,
        side_weight: float = 0.0,
        ray_weight: float = 0.0,
        ray_columns: bool = False,
        mirror: bool = False,
        average: float = 0.0,
        average_warmup: float = 10.0,
        seed: int = 0,
        threads: int | None = None,
    ) -> None:
        self.config = CNNConfig(
            arch=arch,
            memory=memory,
            epochs=epochs,
            lr=lr,
            batch_size=batch_size,
            balance=balance,
            past_frames=past_frames,
            stack_offsets=stack_offsets,
            seq_len=seq_len,
            seq_stride=seq_stride,
            prev_key=prev_key,
            goal=goal,
            key_noise=key_noise,
            side_weight=side_weight,
            ray_weight=ray_weight,
            ray_columns=ray_columns,
            mirror=mirror,
            average=average,
            average_warmup=average_warmup,
            seed=seed,
            threads=threads,
        )
        self._training: TrainingRun | None = None
        self.net_ = None
        self.history_: list[dict] = []
        self.class_counts_: dict = {}
        self.meta_: dict = {}

    @classmethod
    def from_config(cls, config: CNNConfig) -> CNNPilot:
        """An untrained pilot of `config`."""
        return cls(**to_dict(config))

    # ---- inputs (`cnn_inputs`) -----------------------------------------------------------
    @property
    def layout(self) -> InputLayout:
        """The input this model reads (its memory and previous-key settings)."""
        return InputLayout(
            self.memory,
            self.past_frames,
            self.stack_offsets,
            self.seq_len,
            self.seq_stride,
            self.prev_key,
            self.goal,
        )

    @property
    def in_channels(self) -> int:
        """Input planes: the frames (stacked for "stack"), then the goal's with `goal`,
        then 3 key planes with `prev_key`."""
        return self.layout.in_channels

    previous_keys = staticmethod(previous_keys)

    @property
    def history_frames(self) -> int:
        """Past frames (besides the current one) the model reads."""
        return self.layout.history_frames

    def inputs(
        self, samples: KeySamples, idx: np.ndarray, prev_keys: np.ndarray | None = None
    ) -> np.ndarray:
        """uint8 network inputs of samples `idx`: (n, C, 60, 80), or (n, T, 60, 80) for the
        recurrent model (oldest frame first). With `prev_key` the last 3 planes hold the
        previous key (`prev_keys`, default the recorded one: `previous_keys`)."""
        return self.layout.of_samples(samples, idx, prev_keys)

    def input_from_history(
        self, frames: list[np.ndarray], prev_key: int | None = None, goal=None
    ) -> np.ndarray:
        """The (1, ...) input from the frames seen so far in this episode (newest last),
        with the same clamping to the first frame as in training; `prev_key` (the index of
        the key pressed at the previous frame, None = W) feeds a `prev_key` model, `goal`
        ((forward, left) m from the robot now) a `goal` model (others ignore it)."""
        return self.layout.from_history(frames, prev_key, goal)

    def new_history(self) -> deque:
        """A frame buffer long enough for this model's memory."""
        return self.layout.new_history()

    def _mirrored(self, x, y, side, flip, rays=None):
        """`InputLayout.mirrored`: samples `flip` mirrored left to right."""
        return self.layout.mirrored(x, y, side, flip, rays)

    # ---- the network and its runtime (`cnn_nets`, `cnn_runtime`) -------------------------
    @property
    def net_(self) -> nn.Module | None:
        """The torch module (None before `fit` or `load`); setting it runs it in torch."""
        return self._net

    @net_.setter
    def net_(self, net: nn.Module | None) -> None:
        self._net, self._runtime = net, None

    @property
    def runtime_(self) -> CNNRuntime:
        """What runs the network: torch on `net_`, unless `quantized()` or `onnx()` made
        this copy with another runtime. Every runtime answers `outputs(x, batch)`."""
        self._check_fitted()
        if self._runtime is None:
            self._runtime = TorchRuntime(self._net, recurrent=self.memory == "recurrent")
        return self._runtime

    @property
    def onnx_ops_(self) -> list[str]:
        """The operator types of the ONNX graph, of a copy made by `onnx()`."""
        runtime = self.runtime_
        if not isinstance(runtime, OnnxRuntime):
            raise AttributeError(f"onnx_ops_: this pilot runs in {runtime.name}, not ONNX Runtime.")
        return runtime.ops

    def _outputs(self, xb: torch.Tensor) -> torch.Tensor:
        """The network's outputs of float inputs `xb` in [0, 1] (the last step of a
        recurrent one), with gradients: what training reads."""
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

    # ---- training (`cnn_train`) ----------------------------------------------------------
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
        validation: bool = False,
        init: CNNPilot | None = None,
    ):
        """Train on the samples `train_idx` of `train` (all by default), balanced per
        `balance`; report accuracy on the samples `test_idx` of `test` per epoch. With
        `validation`, `test` is a validation set: each record holds `val_accuracy`, and the
        pilot ends with the weights of its best epoch (`cnn_train.fit_on_validation`). Past
        frames of the memory models come from the whole arrays, so a split by frames
        (the paper's) passes the same samples twice with disjoint indices. `on_epoch(self,
        record)` runs after every epoch (to save a long run as it goes, with `save` and
        `save_training_state`).

        `resume`: a path saved that way; training goes on from its last epoch with the
        same weights, Adam moments and random streams, so the result is the one an
        unbroken run of `epochs` would give on the same samples.

        `init`: a trained pilot of the same network whose weights training starts from
        (fine-tuning, e.g. a simulator-trained pilot on a real robot's recordings); a fresh
        network by default. `resume` takes precedence: its saved weights replace them.

        Raises:
            CheckpointError: `resume` is missing, corrupt, of another model, or of a run
                trained with a retired option.
            ConfigError: `init` is of another network (`cnn_train.load_initial_weights`).
            ValueError: `resume` already holds `epochs` epochs or more."""
        run = TrainingRun(self, train, train_idx=train_idx, init=init)
        if resume is not None:
            run.resume(resume)
        self._training = run
        run.run(test, test_idx=test_idx, progress=progress, on_epoch=on_epoch,
                validation=validation)  # fmt: skip
        return self

    def save_training_state(self, path) -> Path:
        """Write `PATH.train.pt` beside the model's `PATH.json` / `PATH.npz`: the epochs done,
        the weights, the optimiser's state and the random streams, all that
        `fit(resume=PATH)` needs to go on (tensors and plain values only: read back with
        `weights_only=True`). Written to a temporary file first, so that a run killed while
        writing keeps the previous one."""
        if self._training is None:
            raise RuntimeError("No training in progress: save_training_state runs from fit().")
        return self._training.save_state(path)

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
        pass of the network, in whichever runtime runs it."""
        self._check_fitted()
        n_side, n_ray = self.side_outputs, self.ray_outputs
        scores, aux = self.runtime_.outputs(x, batch)
        if not len(aux):
            aux = np.zeros((0, n_side + n_ray), np.float32)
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
        quantisation, `cnn_runtime.torch_int8`), for fast CPU inference; the earlier
        convolutions stay float32. This pilot is untouched."""
        self._check_fitted()
        runtime = torch_int8(self.net_, recurrent=self.memory == "recurrent")
        q = copy.copy(self)
        q.net_ = runtime.net
        q._runtime = runtime
        return q

    def onnx(self, *, int8: bool = True, threads: int = 1, convs: bool = True) -> CNNPilot:
        """A copy that runs in ONNX Runtime (the `onnx` extra, `cnn_runtime.onnx_runtime`),
        with int8 weights in the dense layers (and, with `convs`, the convolutions) by ONNX
        Runtime's dynamic quantisation; the first convolution, on one input channel, stays
        float32. `threads`: ONNX Runtime's intra-op threads.

        Feedforward models only (memory none, concat, stack): a recurrent model runs in
        torch (`quantized()`).

        Raises:
            ImportError: onnxruntime or onnx is not installed (`pip install visavoid[onnx]`).
            ValueError: a recurrent model.
        """
        self._check_fitted()
        runtime = onnx_runtime(
            self.net_,
            self.in_channels,
            recurrent=self.memory == "recurrent",
            int8=int8,
            threads=threads,
            convs=convs,
        )
        q = copy.copy(self)
        q._runtime = runtime
        return q

    # ---- files (`cnn_io`) ----------------------------------------------------------------
    def params(self) -> dict:
        """The config as JSON values (lists for tuples): what `save` writes as "params"
        and what resuming a run compares."""
        values = to_dict(self.config)
        values["stack_offsets"] = list(values["stack_offsets"])
        return values

    def save(self, path) -> tuple[Path, Path]:
        """Write `PATH.json` (parameters, history, meta) and `PATH.npz` (weights)."""
        return save_pilot(self, path)

    @classmethod
    def load(cls, path) -> CNNPilot:
        """Read a model written by `save`, checking every array's name and shape.

        Raises:
            CheckpointError: missing, foreign or corrupt files, or weights of another model.
        """
        return load_pilot(cls, path)


def _from_config(name: str) -> property:
    """A read-only attribute that gives the config's field `name`."""
    return property(lambda self: getattr(self.config, name), doc=f"`config.{name}`.")


# the config's fields as attributes of the pilot: pilot.arch, pilot.memory, ..., pilot.threads
for _name in CNNConfig.__dataclass_fields__:
    setattr(CNNPilot, _name, _from_config(_name))
del _name
