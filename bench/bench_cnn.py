"""FumeBot CNN speed on one core: inference at batch 1 (float32 against int8 dense layers),
and training throughput of every model in samples per second.

Inference: the published network (21.6 M parameters; its two 4096-wide dense layers read
67 MB of float32 weights per frame) at batch 1 on one thread, float32 and with PyTorch
dynamic int8 quantisation of the dense layers (and the late convolutions as unfold +
linear), and in ONNX Runtime float32 and int8 (dense layers and convolutions past the
first), interleaved round by round; the small variant alongside. Budget: median under 5
ms. Each time's ratio to float32 is printed, as absolute times drift on this machine.

Training: Adam steps at batch 32 on random frames for the fumebot network, the small one
and each memory model, one thread; samples per second, and each as a ratio to the small
network measured in the same rounds.

    python bench/bench_cnn.py [--rounds 5] [--frames 200] [--inference-only]
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).parent))
from _timing import pin_one_core  # noqa: E402


def _pilot(arch: str, memory: str = "none", **kwargs):
    import torch

    from visavoid.fumebot.cnn import CNNPilot, build_network

    pilot = CNNPilot(arch, memory, seq_len=8, **kwargs)
    torch.manual_seed(0)
    pilot.net_ = build_network(arch, pilot.in_channels, memory).eval()
    return pilot


def inference(rounds: int, frames: int) -> dict:
    rng = np.random.default_rng(0)
    x = rng.integers(0, 256, (frames, 1, 1, 60, 80), dtype=np.uint8)
    fumebot = _pilot("fumebot")
    candidates = {
        "fumebot float32": fumebot,
        "fumebot int8": fumebot.quantized(),
        "small float32": _pilot("small"),
    }
    try:
        candidates["fumebot onnx f32"] = fumebot.onnx(int8=False)
        candidates["fumebot onnx int8"] = fumebot.onnx(int8=True)
    except ImportError as exc:
        print(f"ONNX Runtime candidates left out: {exc}")
    base = candidates["fumebot float32"].scores_of_inputs(x[:, 0]).argmax(1)
    agree = {
        k: round(float(np.mean(base == p.scores_of_inputs(x[:, 0]).argmax(1))), 4)
        for k, p in candidates.items()
        if k.startswith("fumebot") and k != "fumebot float32"
    }
    samples = {k: [] for k in candidates}
    for p in candidates.values():
        for xi in x[:10]:
            p.scores_of_inputs(xi)
    for _ in range(rounds):
        for name, p in candidates.items():
            for xi in x:
                t0 = time.perf_counter()
                p.scores_of_inputs(xi)
                samples[name].append(1e3 * (time.perf_counter() - t0))
    med = {k: statistics.median(v) for k, v in samples.items()}
    return {
        "median_ms": {k: round(v, 3) for k, v in med.items()},
        "over_float32": {
            k: round(v / med["fumebot float32"], 3) for k, v in med.items() if k != "small float32"
        },
        "same_key_share_random_weights": agree,
    }


def training(rounds: int) -> dict:
    import torch
    from torch import nn

    from visavoid.fumebot.samples import KeySamples

    rng = np.random.default_rng(0)
    n = 32 * 8
    s = KeySamples(
        rng.integers(0, 256, (n, 60, 80), dtype=np.uint8),
        rng.integers(0, 3, n).astype(np.int8),
        np.zeros(n, int),
        np.arange(n),
    )
    models = {
        "small": _pilot("small"),
        "fumebot": _pilot("fumebot"),
        "small concat": _pilot("small", "concat"),
        "fumebot stack 0,1,3": _pilot("fumebot", "stack", stack_offsets=(0, 1, 3)),
        "small stack": _pilot("small", "stack"),
        "small stack + prev key": _pilot("small", "stack", stack_offsets=(0, 1, 3), prev_key=True),
        "recurrent (8 frames)": _pilot("small", "recurrent"),
    }
    opts = {k: torch.optim.Adam(p.net_.parameters(), lr=1e-4) for k, p in models.items()}
    loss_fn = nn.CrossEntropyLoss()

    def epoch(name: str) -> float:
        p, opt = models[name], opts[name]
        p.net_.train()
        t0 = time.perf_counter()
        for start in range(0, n, 32):
            b = np.arange(start, start + 32)
            xb = torch.from_numpy(p.inputs(s, b)).float().div_(255.0)
            loss = loss_fn(p._logits(xb), torch.from_numpy(s.key[b].astype(np.int64)))
            opt.zero_grad()
            loss.backward()
            opt.step()
        return n / (time.perf_counter() - t0)

    for name in models:
        epoch(name)  # warm-up
    rates = {k: [] for k in models}
    for _ in range(rounds):
        for name in models:
            rates[name].append(epoch(name))
    med = {k: statistics.median(v) for k, v in rates.items()}
    return {
        "samples_per_s": {k: round(v, 1) for k, v in med.items()},
        "ratio_to_small": {k: round(v / med["small"], 3) for k, v in med.items()},
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--frames", type=int, default=200, help="frames per inference round")
    parser.add_argument("--out", type=Path, default=Path("visavoid-data/cnn-bench"))
    parser.add_argument("--inference-only", action="store_true", help="skip the training part")
    args = parser.parse_args()
    import torch

    pin_one_core()
    torch.set_num_threads(1)
    result = {"inference": inference(args.rounds, args.frames)}
    inf = result["inference"]
    print("inference at batch 1, one thread, median ms (budget 5 ms for the FumeBot CNN):")
    for k, v in inf["median_ms"].items():
        ratio = inf["over_float32"].get(k)
        same = inf["same_key_share_random_weights"].get(k)
        print(f"  {k:<18} {v:8.3f}" + ("" if ratio is None else f"   x{ratio:.3f} float32")
              + ("" if same is None else f"   same key {same:.3f} (random weights)"))  # fmt: skip
    if not args.inference_only:
        result["training"] = training(args.rounds)
        print("training at batch 32, one thread:")
        tr = result["training"]
        for k, v in tr["samples_per_s"].items():
            print(f"  {k:<22} {v:8.1f} samples/s   ({tr['ratio_to_small'][k]:.3f} x small)")
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "cnn.json").write_text(json.dumps(result, indent=1) + "\n")
    print(f"wrote {args.out / 'cnn.json'}")


if __name__ == "__main__":
    main()
