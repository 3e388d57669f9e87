"""Table I of the MRF obstacle-map paper, on simulated images and on CamVid.

Per-class pixel precision and recall (percent) of the local L1 logistic classifier and of
the full MRF (loopy BP; also the spiking network at full cardinality), each with one model
and with three horizontal bands (the spatially varying model), at weight cardinality full,
8, 5 and 3, plus chance and the OR-combined obstacle map. Two data sets:

- simulated: `--images` (120, the paper's count) images rendered by the aerial robot in the
  trees, poles, fences and buildings worlds, split 80/20 per world (seeded);
- CamVid (`../shared/data/camvid-160x120`, skipped when absent): trained on its train
  split, scored on its val split.

A class is scored on the test images whose truth shows it (the paper's per-class test
images). Predictions are per 8x8 cell and scored per pixel. Also the paper's Figure 6
curve (3x5 cells over the lower half, occupied at 10 %) for trees and for the OR-combined
map, local against MRF, and the average F1 against the coupling. Prints markdown tables and
writes `table.json` and the curves' PNGs to `--out`.

    python bench/mrf_table.py [--images 120] [--max-nonzero 20] [--max-samples 4000]
        [--coupling 0.4] [--out visavoid-data/mrf-table] [--no-camvid]
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # small problems: BLAS threads only contend

import argparse  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
CAMVID = ROOT.parent / "shared" / "data" / "camvid-160x120"
CLASSES = ("tree", "building", "fence", "pole")  # Table I's column order
TITLES = {"tree": "Trees", "building": "Buildings", "fence": "Fences", "pole": "Poles"}
CARDS = (None, 8, 5, 3)


def card_name(card) -> str:
    return "full" if card is None else str(card)


def load_sets(args):
    """{name: (train LabelledImages, test LabelledImages)}."""
    from visavoid.mrf.images import (
        load_labelled_folder,
        render_labelled_images,
        train_val_split,
    )

    sets = {}
    t0 = time.perf_counter()
    sim = render_labelled_images(
        args.images, ("trees", "poles", "fences", "buildings"), seed=args.seed
    )
    train, test = train_val_split(len(sim), val_fraction=0.2, seed=args.seed, groups=sim.groups)
    sets["simulated"] = (sim.subset(train), sim.subset(test))
    print(f"rendered {len(sim)} images in {time.perf_counter() - t0:.1f} s", flush=True)
    if args.camvid and CAMVID.is_dir():
        sets["camvid"] = (
            load_labelled_folder(CAMVID, "train"),
            load_labelled_folder(CAMVID, "val"),
        )
    elif args.camvid:
        print(f"CamVid not found at {CAMVID}: skipped", flush=True)
    return sets


def scores(labels_cells, truth_px, cell_px):
    """Per-class and OR-combined pixel scores of (N, C, h, w) cell labels."""
    from visavoid.mrf.metrics import (
        cells_to_pixels,
        per_class_precision_recall,
        precision_recall,
    )

    pred_px = cells_to_pixels(labels_cells, cell_px, truth_px.shape[-2:])
    per = per_class_precision_recall(pred_px, truth_px, CLASSES, only_images_with_class=True)
    per["any"] = precision_recall(pred_px.any(axis=1), truth_px.any(axis=1))
    return per, pred_px


def summarise(per) -> dict:
    out = {k: v.to_dict() for k, v in per.items()}

    def zero(x):  # an undefined rate (nothing predicted) averages as 0
        return 0.0 if math.isnan(x) else x

    shown = [per[c] for c in CLASSES if per[c].tp + per[c].fn]  # classes the test images show
    out["average"] = {
        "precision": float(np.mean([zero(v.precision) for v in shown])),
        "recall": float(np.mean([v.recall for v in shown])),
        "f1": float(np.mean([zero(v.f1) for v in shown])),
    }
    return out


def run_set(name, train, test, args, out_dir):
    from visavoid.errors import ConvergenceWarning
    from visavoid.mrf.filter_bank import FilterBank
    from visavoid.mrf.metrics import cell_pr_curve, plot_pr_curves
    from visavoid.mrf.region_mrf import RegionMRF, cell_labels, class_value

    t0 = time.perf_counter()
    bank = FilterBank()
    cell_px = bank.config.cell_px
    f_train, f_test = bank.transform(train.images), bank.transform(test.images)
    y_train = cell_labels(train.labels, cell_px, CLASSES, threshold=args.cell_threshold)
    truth = np.stack([test.labels == int(class_value(c)) for c in CLASSES], axis=1)
    train_px = np.stack([train.labels == int(class_value(c)) for c in CLASSES], axis=1)
    print(f"[{name}] features {f_train.shape} / {f_test.shape} in "
          f"{time.perf_counter() - t0:.1f} s", flush=True)  # fmt: skip

    rows = []
    # chance: random labels at the training pixel rate of the class (on images showing it)
    chance = {}
    for c, cls in enumerate(CLASSES):
        shown = train_px[:, c].any(axis=(1, 2))
        rate_train = float(train_px[shown, c].mean()) if shown.any() else 0.0
        shown_test = truth[:, c].any(axis=(1, 2))
        rate_test = float(truth[shown_test, c].mean()) if shown_test.any() else math.nan
        chance[cls] = {"precision": rate_test, "recall": rate_train}
    chance["average"] = {
        "precision": float(np.nanmean([chance[c]["precision"] for c in CLASSES])),
        "recall": float(np.mean([chance[c]["recall"] for c in CLASSES])),
    }
    rows.append({"algorithm": "Chance", "card": "-", "scores": chance})

    n_warn, curves, sweep, fit_s, selected = 0, {}, {}, {}, {}
    for bands in (1, 3):
        t1 = time.perf_counter()
        full = RegionMRF(
            CLASSES,
            bands=bands,
            max_nonzero=args.max_nonzero,
            max_samples=args.max_samples,
            coupling=args.coupling,
            cell_threshold=args.cell_threshold,
            seed=args.seed,
        )
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # constant models of empty bands
            full.fit(f_train, y_train)
        fit_s[f"bands{bands}"] = round(time.perf_counter() - t1, 1)
        selected[f"bands{bands}"] = full.selected_features()
        where = "one model" if bands == 1 else "3 bands"
        for card in CARDS:
            model = full if card is None else full.quantised(card, f_train, y_train)
            prob = model.local_.predict_proba(f_test)
            local = prob >= 0.5
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always", ConvergenceWarning)
                mrf = np.stack([model.smooth(p)[1] for p in prob])
            n_warn += sum(issubclass(w.category, ConvergenceWarning) for w in caught)
            per_local, local_px = scores(local, truth, cell_px)
            per_mrf, mrf_px = scores(mrf, truth, cell_px)
            info = {
                "bands": bands,
                "card": card_name(card),
                "max_nonzero": int(model.local_.n_nonzero_.max()),
                "max_unique": int(model.local_.n_unique_nonzero_.max()),
            }
            rows.append(
                {"algorithm": f"Local only, {where}", **info, "scores": summarise(per_local)}
            )
            rows.append(
                {"algorithm": f"Full MRF (BP), {where}", **info, "scores": summarise(per_mrf)}
            )
            if card is None:
                spiking = model.set_params(inference="spiking")
                spk = np.stack([spiking.smooth(p)[1] for p in prob])
                model.set_params(inference="bp")
                per_spk, _ = scores(spk, truth, cell_px)
                rows.append({"algorithm": f"Full MRF (spiking), {where}", **info,
                             "scores": summarise(per_spk)})  # fmt: skip
                if bands == 1:  # Figure 6, and the coupling sweep
                    for key, sel in (("tree", 0), ("any", None)):
                        if sel is None:
                            t_mask, l_mask, m_mask = truth.any(1), local_px.any(1), mrf_px.any(1)
                        else:
                            keep = truth[:, sel].any(axis=(1, 2))
                            t_mask = truth[keep, sel]
                            l_mask, m_mask = local_px[keep, sel], mrf_px[keep, sel]
                        curves[key] = {
                            "local": cell_pr_curve(l_mask, t_mask),
                            "mrf": cell_pr_curve(m_mask, t_mask),
                        }
                        plot_pr_curves(
                            out_dir / f"{name}-{key}-cell-pr.png",
                            {"local only": curves[key]["local"], "full MRF": curves[key]["mrf"]},
                            title=f"{name}: 3x5 cells, {'trees' if sel == 0 else 'any obstacle'}",
                        )
                    for j in args.coupling_sweep:
                        with warnings.catch_warnings():
                            warnings.simplefilter("ignore", ConvergenceWarning)
                            model.set_params(coupling=j)
                            lab = np.stack([model.smooth(p)[1] for p in prob])
                        model.set_params(coupling=args.coupling)
                        s = summarise(scores(lab, truth, cell_px)[0])
                        sweep[f"{j:g}"] = {"f1": s["average"]["f1"], "any_f1": s["any"]["f1"]}
        print(f"[{name}] bands {bands} done at {time.perf_counter() - t0:.1f} s", flush=True)
    order = ["Chance"] + [
        f"{kind}, {where}"
        for kind in ("Local only", "Full MRF (BP)", "Full MRF (spiking)")
        for where in ("one model", "3 bands")
    ]
    rows.sort(key=lambda row: order.index(row["algorithm"]))  # stable: cardinality order kept
    return {
        "n_train": len(train),
        "n_test": len(test),
        "image_size": list(test.images.shape[1:3]),
        "rows": rows,
        "fig6": {k: {m: c.to_dict() for m, c in v.items()} for k, v in curves.items()},
        "coupling_sweep": sweep,
        "fit_s": fit_s,
        "selected_features": selected,
        "bp_not_converged": n_warn,
        "seconds": round(time.perf_counter() - t0, 1),
    }


def pct(v) -> str:
    return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{100 * v:.1f}"


def markdown(result) -> str:
    head = ["Algorithm", "Card"]
    for c in (*CLASSES, "average", "any"):
        title = {"average": "Average", "any": "Any (OR)"}.get(c, TITLES.get(c, c))
        head += [f"{title} P", f"{title} R"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for row in result["rows"]:
        cells = [row["algorithm"], row["card"]]
        for c in (*CLASSES, "average", "any"):
            s = row["scores"].get(c, {})
            cells += [pct(s.get("precision")), pct(s.get("recall"))]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--images", type=int, default=120, help="simulated images to render")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--max-nonzero", type=int, default=20, help="weight budget per model")
    parser.add_argument("--max-samples", type=int, default=4000, help="training cells per model")
    parser.add_argument("--coupling", type=float, default=0.4, help="BP coupling J, nats")
    parser.add_argument("--cell-threshold", type=float, default=0.5)
    parser.add_argument(
        "--coupling-sweep", type=float, nargs="*", default=[0.0, 0.2, 0.4, 0.6, 0.8]
    )
    parser.add_argument("--out", type=Path, default=ROOT / "visavoid-data" / "mrf-table")
    parser.add_argument("--no-camvid", dest="camvid", action="store_false")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    results = {"config": {k: str(v) if isinstance(v, Path) else v for k, v in vars(args).items()}}
    for name, (train, test) in load_sets(args).items():
        results[name] = run_set(name, train, test, args, args.out)
        r = results[name]
        print(f"\n### {name}: {r['n_train']} training, {r['n_test']} test images "
              f"{r['image_size'][1]}x{r['image_size'][0]}, {r['seconds']} s\n")  # fmt: skip
        print(markdown(r))
        sweep = ", ".join(f"J={j}: {v['f1']:.3f}" for j, v in r["coupling_sweep"].items())
        print(f"\naverage F1, one model, full cardinality, against the coupling: {sweep}")
        print(f"BP runs that hit the iteration limit: {r['bp_not_converged']}", flush=True)
    results["seconds"] = round(time.perf_counter() - t0, 1)
    (args.out / "table.json").write_text(json.dumps(results, indent=1) + "\n")
    print(f"\nwrote {args.out / 'table.json'} in {results['seconds']} s")


if __name__ == "__main__":
    main()
