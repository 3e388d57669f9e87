"""The CNN pilot's runtimes (torch, torch int8, ONNX Runtime) behind one interface: the
methods the `cnn` policy calls answer alike whichever runtime runs the network."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from visavoid.fumebot.cnn import CNNPilot
from visavoid.fumebot.cnn_nets import build_network
from visavoid.fumebot.cnn_runtime import CNNRuntime, OnnxRuntime, TorchRuntime
from visavoid.fumebot.samples import RAY_COUNT, SIDE_POINTS_M, KeySamples


def _samples(n_episodes=2, n=40, seed=0):
    rng = np.random.default_rng(seed)
    key = rng.integers(0, 3, n_episodes * n).astype(np.int8)
    s = KeySamples(
        rng.integers(0, 256, (len(key), 60, 80), dtype=np.uint8),
        key,
        np.repeat(np.arange(n_episodes), n),
        np.tile(np.arange(n), n_episodes),
    )
    s.side = rng.random((len(key), len(SIDE_POINTS_M))).astype(np.float32)
    s.rays = rng.random((len(key), RAY_COUNT)).astype(np.float32)
    return s


@pytest.fixture(scope="module")
def pilot():
    """A stack + previous-key pilot with both heads: every input and output the policy uses."""
    return CNNPilot(
        "small",
        "stack",
        epochs=1,
        stack_offsets=(0, 2),
        prev_key=True,
        side_weight=1.0,
        ray_weight=1.0,
        seed=0,
    ).fit(_samples())


def _runtimes(pilot):
    yield "torch", pilot
    yield "torch-int8", pilot.quantized()
    try:
        import onnx  # noqa: F401
        import onnxruntime  # noqa: F401
    except ImportError:
        return
    yield "onnx", pilot.onnx(int8=False)
    yield "onnx-int8", pilot.onnx(int8=True)


def _drive(pilot, frames, keys):
    """What the `cnn` policy does each frame: history, input, one pass, the heads."""
    history, out = pilot.new_history(), []
    for frame, key in zip(frames, keys, strict=True):
        history.append(frame)
        scores, heads = pilot.outputs_of_inputs(pilot.input_from_history(list(history), key))
        out.append((scores[0], heads["side"][0], heads["rays"][0]))
    return [np.stack(a) for a in zip(*out, strict=True)]


def test_every_runtime_answers_the_policy_s_calls_alike(pilot):
    s = _samples(n_episodes=1, seed=1)
    keys = [None] + [int(k) for k in s.key[:9]]
    want = _drive(pilot, s.gray[:10], keys)
    names = []
    for name, p in _runtimes(pilot):
        names.append(name)
        assert isinstance(p.runtime_, CNNRuntime) and p.runtime_.name == name
        assert (p.side_outputs, p.ray_outputs) == (len(SIDE_POINTS_M), RAY_COUNT)
        scores, side, rays = _drive(p, s.gray[:10], keys)
        assert scores.shape == (10, 3) and side.shape == (10, 8) and rays.shape == (10, RAY_COUNT)
        np.testing.assert_allclose(scores.sum(1), 1.0, atol=1e-5)
        assert scores.dtype == side.dtype == rays.dtype == np.float32
        tol = 1e-5 if name in ("torch", "onnx") else 0.1  # int8: close, not equal
        for got, exact in zip((scores, side, rays), want, strict=True):
            np.testing.assert_allclose(got, exact, atol=tol, err_msg=name)
        empty_scores, empty_heads = p.outputs_of_inputs(np.zeros((0, 5, 60, 80), np.uint8))
        assert empty_scores.shape == (0, 3) and empty_heads["rays"].shape == (0, RAY_COUNT)
    assert names[:2] == ["torch", "torch-int8"]


def test_the_runtime_follows_the_network_and_copies_leave_the_original(pilot):
    assert isinstance(pilot.runtime_, TorchRuntime) and pilot.runtime_.net is pilot.net_
    q = pilot.quantized()
    assert q.runtime_.net is q.net_ and q.net_ is not pilot.net_
    assert pilot.runtime_.name == "torch"
    other = copy.copy(pilot)
    other.net_ = build_network(
        "small", pilot.in_channels, "stack", pilot.side_outputs, pilot.ray_outputs
    ).eval()  # what a benchmark does: a network set by hand runs in torch
    assert other.runtime_.net is other.net_ and pilot.runtime_.net is pilot.net_
    with pytest.raises(AttributeError, match="runs in torch, not ONNX Runtime"):
        pilot.onnx_ops_  # noqa: B018
    with pytest.raises(RuntimeError, match="not trained"):
        CNNPilot().runtime_  # noqa: B018


def test_a_recurrent_pilot_runs_in_torch_float32_and_int8():
    s = _samples()
    pilot = CNNPilot("small", "recurrent", epochs=1, seq_len=2, seed=0).fit(s)
    x = pilot.inputs(s, np.arange(6))
    assert x.shape == (6, 2, 60, 80)
    exact = pilot.scores_of_inputs(x)
    assert exact.shape == (6, 3)
    assert np.abs(pilot.quantized().scores_of_inputs(x) - exact).max() < 0.05


onnxruntime = pytest.importorskip("onnxruntime", reason="the onnx extra is not installed")


def test_the_onnx_runtime_lists_its_operators(pilot):
    fast, exact = pilot.onnx(int8=True), pilot.onnx(int8=False)
    assert isinstance(fast.runtime_, OnnxRuntime) and fast.runtime_.name == "onnx-int8"
    assert fast.onnx_ops_ == fast.runtime_.ops and "MatMulInteger" in fast.onnx_ops_
    assert "MatMulInteger" not in exact.onnx_ops_
    assert fast.net_ is pilot.net_  # the torch network is still there, for save or train
    assert isinstance(fast.quantized().runtime_, TorchRuntime)  # int8 in torch again
