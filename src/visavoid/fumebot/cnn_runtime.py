"""Runtimes of a trained FumeBot CNN: torch float32, torch int8, ONNX Runtime (float32 or
int8), behind one interface (as donkeycar's interpreters: Keras, TFLite, TensorRT).

A `CNNPilot` holds one `CNNRuntime` (`CNNPilot.runtime_`) and asks it for the outputs of its
uint8 inputs; the pilot, and the `cnn` policy that drives it, do not know which runtime runs
the network:

- `TorchRuntime`: the torch module itself (float32, or int8 from `torch_int8`);
- `torch_int8(net)`: PyTorch dynamic quantisation of the dense layers, and of the
  convolutions with at least `INT8_CONV_MIN_IN` input channels (as `UnfoldConv`);
- `onnx_runtime(net, ...)`: the network exported to ONNX and run by ONNX Runtime (the
  `onnx` extra), optionally with ONNX Runtime's dynamic int8 quantisation.

>>> from visavoid.fumebot.cnn_nets import build_network
>>> runtime = TorchRuntime(build_network("small").eval())
>>> scores, heads = runtime.outputs(np.zeros((5, 1, 60, 80), np.uint8))
>>> runtime.name, scores.shape, heads.shape, bool(np.allclose(scores.sum(1), 1))
('torch', (5, 3), (5, 0), True)
"""

from __future__ import annotations

import contextlib
import copy
import warnings
from abc import ABC, abstractmethod
from pathlib import Path

import numpy as np
import torch
from torch import nn

from visavoid.errors import ConfigError
from visavoid.fumebot.cnn_nets import H, W, _unfold_convs
from visavoid.robot.fumebot_keys import KEYS

#: `torch_int8` runs convolutions with this many input channels or more in int8: conv 4
#: and 5 of the FumeBot network (384 in). With conv 3 (256 in) as well, the int8 network
#: pressed another key than float32 on 3 % of a test set and lost 1.4 points of accuracy
#: (PyTorch's dynamic quantisation reads activations at 7 bits); without it, 0.6 %.
INT8_CONV_MIN_IN = 300


class CNNRuntime(ABC):
    """Runs a CNN pilot's network: uint8 inputs -> key scores and head outputs.

    Attributes:
        name: "torch", "torch-int8", "onnx" or "onnx-int8".
    """

    name: str

    def outputs(self, x: np.ndarray, batch: int = 256) -> tuple[np.ndarray, np.ndarray]:
        """((n, 3) softmax key scores, (n, m) sigmoid outputs of the heads after the keys)
        float32, of uint8 inputs `x` ((n, C, 60, 80), or (n, T, 60, 80) frames for a
        recurrent network), `batch` at a time; m is the network's outputs beyond the keys
        (0 with no inputs)."""
        scores, aux = [], []
        with self._session():
            for s in range(0, len(x), batch):
                a, b = self._batch(x[s : s + batch])
                scores.append(a)
                aux.append(b)
        if not scores:
            return np.zeros((0, len(KEYS)), np.float32), np.zeros((0, 0), np.float32)
        return np.concatenate(scores), np.concatenate(aux)

    def _session(self):
        """A context around one `outputs` call."""
        return contextlib.nullcontext()

    @abstractmethod
    def _batch(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(scores, head outputs) of one batch of uint8 inputs."""


class TorchRuntime(CNNRuntime):
    """The torch module `net` itself, in eval mode and without gradients.

    Args:
        net: the network (`build_network`), float32 or quantised.
        recurrent: `net` answers per time step (N, T, out); the last step is read.
        name: what the runtime is called ("torch", "torch-int8").
    """

    def __init__(self, net: nn.Module, *, recurrent: bool = False, name: str = "torch"):
        self.net, self.recurrent, self.name = net, bool(recurrent), name

    def _session(self):
        self.net.eval()
        return torch.no_grad()

    def _batch(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        xb = torch.from_numpy(np.ascontiguousarray(x)).float()
        out = self.net(xb.div_(255.0))
        if self.recurrent:
            out = out[:, -1]
        k = len(KEYS)
        return torch.softmax(out[:, :k], dim=-1).numpy(), torch.sigmoid(out[:, k:]).numpy()


def torch_int8(
    net: nn.Module, *, recurrent: bool = False, min_in_channels: int = INT8_CONV_MIN_IN
) -> TorchRuntime:
    """A copy of `net` whose dense layers, and convolutions with at least `min_in_channels`
    input channels (as `UnfoldConv`), run with int8 weights (PyTorch dynamic quantisation),
    for fast CPU inference; the earlier convolutions stay float32. `net` is untouched."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        from torch.ao.quantization import quantize_dynamic

        q = copy.deepcopy(net).eval()
        _unfold_convs(q, min_in_channels)
        q = quantize_dynamic(q, {nn.Linear}, torch.qint8)
    return TorchRuntime(q, recurrent=recurrent, name="torch-int8")


class OnnxRuntime(CNNRuntime):
    """An ONNX Runtime session of an exported network (`onnx_runtime` makes one).

    Attributes:
        session: the `onnxruntime.InferenceSession`; input "x", float32 in [0, 1].
        ops: the sorted operator types of the ONNX graph (e.g. "ConvInteger" when int8).
    """

    def __init__(self, session, ops: list[str], *, name: str = "onnx"):
        self.session, self.ops, self.name = session, ops, name

    def _batch(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        k = len(KEYS)
        xb = np.ascontiguousarray(x, np.float32) * np.float32(1 / 255)
        out = self.session.run(None, {"x": xb})[0]
        z = np.exp(out[:, :k] - out[:, :k].max(axis=1, keepdims=True))
        scores = (z / z.sum(axis=1, keepdims=True)).astype(np.float32)
        return scores, (1 / (1 + np.exp(-out[:, k:]))).astype(np.float32)


def onnx_runtime(
    net: nn.Module,
    in_channels: int,
    *,
    recurrent: bool = False,
    int8: bool = True,
    threads: int = 1,
    convs: bool = True,
) -> OnnxRuntime:
    """`net` (taking `in_channels` planes of 60x80) in ONNX Runtime, with int8 weights in the
    dense layers (and, with `convs`, the convolutions) by ONNX Runtime's dynamic
    quantisation; the first convolution, on one input channel, stays float32.

    Feedforward networks only (memory none, concat, stack): a recurrent one runs in torch.

    Raises:
        ImportError: onnxruntime or onnx is not installed (`pip install visavoid[onnx]`).
        ConfigError: a recurrent network.
    """
    import io

    if recurrent:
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
    net = copy.deepcopy(net).eval()
    buf = io.BytesIO()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(
            net,
            (torch.zeros(1, in_channels, H, W),),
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
    session = ort.InferenceSession(model, options, providers=["CPUExecutionProvider"])
    ops = sorted({n.op_type for n in onnx.load_from_string(model).graph.node})
    return OnnxRuntime(session, ops, name="onnx-int8" if int8 else "onnx")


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
