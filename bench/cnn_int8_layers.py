"""Which layers of a trained CNN pilot can run in int8 without changing its keys.

For each choice of convolutions to quantise (all past the first, those with 200+ or 300+
input channels, none), PyTorch dynamic int8 quantisation of them and of the dense layers;
prints the test accuracy, the share of test frames where the int8 network presses the same
key as float32, and the batch-1 time on one thread as a ratio to float32 measured in the
same process. The test frames are the model's own: its held-out episodes, or for a model
trained with `--split frames` the same balanced draw that training held out.

    python bench/cnn_int8_layers.py MODEL [--test-frames 500] [--rounds 40]
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import copy  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402

import numpy as np  # noqa: E402


def test_set(pilot, test_frames: int):
    from visavoid.fumebot.samples import load_key_samples, undersample

    meta = pilot.meta_
    if "dataset" not in meta:
        raise SystemExit("The model's metadata names no dataset: train it with visavoid train cnn.")
    if meta.get("split") == "frames":
        s = load_key_samples(meta["dataset"])
        n = meta.get("test_frames") or test_frames
        return s, np.sort(undersample(s.key, pilot.seed)[:n])
    s = load_key_samples(meta["dataset"], meta["test_episodes"])
    return s, np.arange(len(s))


def batch1_ms(net, x, rounds: int) -> float:
    import torch

    with torch.no_grad():
        for _ in range(5):
            net(x)
        t0 = time.perf_counter()
        for _ in range(rounds):
            net(x)
    return 1000 * (time.perf_counter() - t0) / rounds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("model")
    parser.add_argument(
        "--test-frames",
        type=int,
        default=500,
        help="frames split: held-out frames, if the "
        "model's metadata does not say (models trained before it was recorded)",
    )
    parser.add_argument("--rounds", type=int, default=40)
    args = parser.parse_args()
    import torch
    from torch import nn
    from torch.ao.quantization import quantize_dynamic

    from visavoid.fumebot.cnn import CNNPilot
    from visavoid.fumebot.cnn_nets import _unfold_convs

    torch.set_num_threads(1)
    pilot = CNNPilot.load(args.model)
    s, idx = test_set(pilot, args.test_frames)
    truth = s.key[idx]
    f32 = pilot.scores(s, idx).argmax(1)
    x = torch.from_numpy(pilot.inputs(s, idx[:1])).float() / 255
    base = batch1_ms(pilot.net_, x, args.rounds)
    print(f"{args.model}: {len(idx)} test frames; float32 accuracy {np.mean(f32 == truth):.4f}")
    for label, min_in in (
        ("convs 2+ in int8", 2),
        ("convs with 200+ inputs", 200),
        ("convs with 300+ inputs", 300),
        ("dense layers only", 10**9),
    ):
        q = copy.copy(pilot)
        net = copy.deepcopy(pilot.net_).eval()
        _unfold_convs(net, min_in)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            q.net_ = quantize_dynamic(net, {nn.Linear}, torch.qint8)
        pred = q.scores(s, idx).argmax(1)
        ms = batch1_ms(q.net_, x, args.rounds)
        print(
            f"  {label:<24} accuracy {np.mean(pred == truth):.4f}  same key as float32 "
            f"{np.mean(pred == f32):.4f}  batch 1 x{ms / base:.2f} float32"
        )


if __name__ == "__main__":
    main()
