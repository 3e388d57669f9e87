"""One frame of the single-image MRF pipeline at 160x120, and the spikes-accuracy trade-off.

Renders labelled images at 160x120 with the aerial robot (trees, poles, fences, buildings),
fits the region model (four classes, one model per class, 20 non-zero weights) on 80 % of
them and times, on one core, per test frame:

- features (filter bank) + local classifiers + loopy BP for the four classes: the issue's
  "features plus BP inference" figure (budget 20 ms);
- the spiking network for the four classes (budget 50 ms), with its spikes and energy;
- a per-node Python loop of the same BP update (`loopy_bp_naive`) on the same frames, for
  the ratio of the vectorised BP to it (at least 20x).

Then the trade-off of Section IV.E: the spiking network's neighbour weight w_ij, leak λ and
running time (rate window) varied, the average F1 over the classes (pixels, on the test
images) against the spikes per frame, next to BP's and the local classifier's F1; written
as `tradeoff.png` and `frame.json` to `--out`.

    python bench/bench_mrf_frame.py [--images 60] [--rounds 5] [--out visavoid-data/mrf-frame]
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
import warnings  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).parent))
from _timing import pin_one_core  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
CLASSES = ("tree", "building", "fence", "pole")


def median_ms(fn, items, rounds: int) -> float:
    samples = []
    for _ in range(rounds):
        for item in items:
            t0 = time.perf_counter()
            fn(item)
            samples.append(1e3 * (time.perf_counter() - t0))
    return statistics.median(samples)


def average_f1(labels, truth_px, cell_px) -> float:
    from visavoid.mrf.metrics import cells_to_pixels, class_scores

    pred = cells_to_pixels(np.stack(labels), cell_px, truth_px.shape[-2:])
    scores = class_scores(pred, truth_px, CLASSES)
    p, r = scores["average"]["precision"], scores["average"]["recall"]
    return 0.0 if p + r == 0 else 2 * p * r / (p + r)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--images", type=int, default=60)
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=ROOT / "visavoid-data" / "mrf-frame")
    args = parser.parse_args()
    pin_one_core()

    from visavoid.errors import ConvergenceWarning
    from visavoid.mrf.belief_propagation import loopy_bp_naive
    from visavoid.mrf.images import render_labelled_images, train_val_split
    from visavoid.mrf.region_mrf import RegionMRF, class_value, logit_unary
    from visavoid.mrf.spiking import SpikingConfig, run_spiking

    warnings.simplefilter("ignore", ConvergenceWarning)
    t0 = time.perf_counter()
    sim = render_labelled_images(
        args.images, ("trees", "poles", "fences", "buildings"), seed=args.seed, size=(120, 160)
    )
    train, test = train_val_split(len(sim), seed=args.seed, groups=sim.groups)
    train, test = sim.subset(train), sim.subset(test)
    model = RegionMRF(CLASSES, max_nonzero=20, max_samples=4000, seed=args.seed)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        model.fit(list(train.images), list(train.labels))
    print(f"{len(train)} training, {len(test)} test images at 160x120; fitted in "
          f"{time.perf_counter() - t0:.1f} s", flush=True)  # fmt: skip
    frames = list(test.images)
    bank = model.filter_bank_
    cell = bank.config.cell_px
    truth = np.stack([test.labels == int(class_value(c)) for c in CLASSES], axis=1)

    def bp_frame(image):
        return model.set_params(inference="bp").predict(image)

    def spiking_frame(image):
        return model.set_params(inference="spiking").predict(image)

    features_ms = median_ms(bank.transform, frames, args.rounds)
    bp_ms = median_ms(bp_frame, frames, args.rounds)
    spk_ms = median_ms(spiking_frame, frames, args.rounds)
    probs = [model.predict_proba(image) for image in frames]
    smooth_ms = median_ms(lambda p: model.set_params(inference="bp").smooth(p), probs, args.rounds)
    # the per-node Python BP: the same sum-product update, one frame's four classes, a
    # fixed 20 iterations for both (the vectorised one timed the same way)
    from visavoid.mrf.belief_propagation import loopy_bp

    def vec(p):
        for c in range(len(CLASSES)):
            loopy_bp(logit_unary(p[c]), coupling=0.4, damping=0.5, max_iter=20, tol=1e-300)

    def naive(p):
        for c in range(len(CLASSES)):
            loopy_bp_naive(logit_unary(p[c]), coupling=0.4, damping=0.5, max_iter=20, tol=1e-300)

    few = probs[:3]
    vec_ms = median_ms(vec, few, args.rounds)
    naive_ms = median_ms(naive, few, 1)
    spk = [spiking_frame(image) for image in frames]
    spikes = float(np.mean([s.n_spikes for s in spk]))
    energy = float(np.mean([s.energy_pj for s in spk])) * 1e-12
    bp_labels = [bp_frame(image).labels for image in frames]
    result = {
        "image": "160x120",
        "grid": list(probs[0].shape[1:]),
        "features_ms": round(features_ms, 2),
        "frame_bp_ms": round(bp_ms, 2),
        "bp_smoothing_ms": round(smooth_ms, 2),
        "frame_spiking_ms": round(spk_ms, 2),
        "bp_20_iterations_ms": round(vec_ms, 3),
        "naive_bp_20_iterations_ms": round(naive_ms, 1),
        "naive_over_vectorised": round(naive_ms / vec_ms, 1),
        "spikes_per_frame": round(spikes),
        "energy_j_per_frame": energy,
        "bp_f1": round(average_f1(bp_labels, truth, cell), 4),
        "local_f1": round(average_f1([p >= 0.5 for p in probs], truth, cell), 4),
    }
    print(f"features, 160x120:                 {features_ms:7.2f} ms")
    print(f"features + local + BP, 4 classes:  {bp_ms:7.2f} ms (budget 20 ms: "
          f"{bp_ms / 20:.2f} of it)")  # fmt: skip
    print(f"features + local + spiking:        {spk_ms:7.2f} ms (spiking alone about "
          f"{spk_ms - (bp_ms - smooth_ms):.1f} ms; budget 50 ms)")  # fmt: skip
    print(f"BP, 20 iterations x 4 classes:     {vec_ms:7.3f} ms; per-node Python loop "
          f"{naive_ms:.1f} ms: {naive_ms / vec_ms:.0f}x")  # fmt: skip
    print(f"spiking: {spikes:.0f} spikes, {energy * 1e6:.2f} µJ per frame at 45 pJ/spike")

    # Section IV.E: what sets the spike count is the weight of the neighbours against the
    # evidence, the leak, and how long the network runs (the rate window, and the settling
    # test over half of it); α = 100 throughout (scaling every weight with α changes nothing)
    sweep = []
    for window in (16, 32):
        for neighbour in (10, 15, 20):
            for leak in (5, 10):
                cfg = SpikingConfig(
                    neighbour_weight=neighbour,
                    leak=leak,
                    rate_window_steps=window,
                    settle_steps=window // 2,
                )
                labels, n_spikes = [], []
                for p in probs:
                    runs = [run_spiking(p[c], cfg, seed=args.seed + c) for c in range(len(CLASSES))]
                    labels.append(np.stack([r.labels for r in runs]))
                    n_spikes.append(sum(r.n_spikes for r in runs))
                agree = np.mean([(a == b).mean() for a, b in zip(labels, bp_labels, strict=True)])
                row = {
                    "rate_window_steps": window,
                    "neighbour_weight": neighbour,
                    "leak": leak,
                    "spikes_per_frame": float(np.mean(n_spikes)),
                    "f1": round(average_f1(labels, truth, cell), 4),
                    "agree_bp": round(float(agree), 4),
                }
                sweep.append(row)
                print(f"window {window:2d}, w_ij {neighbour:2d}, leak {leak:2d}: "
                      f"{row['spikes_per_frame']:7.0f} spikes per frame, F1 {row['f1']:.3f}, "
                      f"labels equal to BP's {row['agree_bp']:.3f}", flush=True)  # fmt: skip
    result["tradeoff"] = sweep
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "frame.json").write_text(json.dumps(result, indent=1) + "\n")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4), dpi=110)
    for window in (16, 32):
        for leak, marker in ((5, "o"), (10, "s")):
            rows = [r for r in sweep if r["rate_window_steps"] == window and r["leak"] == leak]
            ax.plot([r["spikes_per_frame"] for r in rows], [r["f1"] for r in rows],
                    marker + "-", label=f"window {window}, leak {leak} (w_ij 10-20)")  # fmt: skip
    ax.axhline(result["bp_f1"], color="k", ls="--", label="loopy BP")
    ax.axhline(result["local_f1"], color="grey", ls=":", label="local only")
    ax.set_xscale("log")
    ax.set_xlabel("spikes per frame (4 classes)")
    ax.set_ylabel("average F1 over classes (pixels)")
    ax.set_title("spiking MRF: accuracy against spikes (Section IV.E)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(args.out / "tradeoff.png")
    print(f"wrote {args.out / 'frame.json'} and {args.out / 'tradeoff.png'}")


if __name__ == "__main__":
    main()
