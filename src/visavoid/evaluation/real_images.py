"""Scoring a saved single-image model on real photos (`visavoid score`).

A single-image model is the FumeBot CNN (`visavoid train cnn`) or the region model
(`visavoid train mrf`); each says in its own policy what "obstacle ahead" is
(`CNNPolicy.obstacle_ahead`: 1 - P(W); `MRFPolicy.obstacle_ahead`: the share of obstacle in
the forward manoeuvre's mask) and when it calls a photo blocked (the CNN: it would not press
W; the region model: forward is not safe).

- Blocked/free photos (`PhotoSet` layout "blocked-free", label 1 = blocked):
  `blocked_free_summary` gives the ROC AUC of the score (blocked against free, with a 95 %
  interval by Hanley and McNeil's standard error), the accuracy of the model's own
  decision (with its Wilson interval) beside the majority class's, the confusion counts and
  the photos it gets most wrong: the free photos it scores highest and the blocked photos it
  scores lowest; beside it the AUCs of scores that read no model (`image_baselines`: how
  dark the photo, or its lower half, is).
- Images with per-pixel labels (layout "labelled", e.g. CamVid's `val/`): `table_one` gives
  the region model's Table I rows (per-class pixel precision and recall of its local and MRF
  labels, over all the images: `mrf.metrics.class_scores`).

`write_outputs` writes `results.json`, the figures (PNG) and `report.html` (one page, no
script, the most wrong photos embedded as thumbnails). Files that did not decode are
counted and listed (`PhotoSet.broken`), never scored. Loopy BP's `ConvergenceWarning`s are
silenced, as `visavoid train mrf` silences them when it scores images.

>>> s = blocked_free_summary([0.9, 0.2, 0.6, 0.1], [True, False, False, False], [1, 1, 0, 0],
...                          ["b/1", "b/2", "f/1", "f/2"], n_wrong=1)
>>> s["auc"], s["accuracy"]["rate"], s["confusion"], s["most_wrong"]["free"][0]["name"]
(0.75, 0.75, {'tp': 1, 'fn': 1, 'fp': 0, 'tn': 2}, 'f/1')
"""

from __future__ import annotations

import html
import json
import math
import warnings
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from visavoid.errors import ConfigError, ConvergenceWarning
from visavoid.evaluation.protocol import format_rate, rate

#: the single-image policies -> the robot their policy is built for (its camera is not read:
#: a photo is handed to `obstacle_ahead` directly)
SINGLE_IMAGE = {"cnn": "fumebot", "mrf": "aerial"}
#: files `write_outputs` writes into the output folder
OUTPUTS = ("results.json", "report.html", "roc.png", "scores.png", "table-one.png")
#: the thumbnails' longest side, px
THUMB_PX = 128


def load_single_image_policy(model) -> tuple[str, object]:
    """(policy name, policy) of the saved model at `model`, with the policy config saved
    beside it (`MODEL.policy.json`), if any.

    Raises:
        InputNotFoundError: no model at `model`. CheckpointError: a foreign or corrupt file.
        ConfigError: a model that does not read single images (NNOA reads optical flow).
    """
    from visavoid.policies import make_policy, model_policy
    from visavoid.robot.specs import robot_config

    name = model_policy(model)
    if name not in SINGLE_IMAGE:
        raise ConfigError(
            f"{model} is a {name} model, which does not score single images (NNOA reads the "
            f"optical flow between frames); score a model of `visavoid train cnn` or "
            f"`visavoid train mrf`."
        )
    return name, make_policy(name, robot_config(SINGLE_IMAGE[name]), model=str(model))


def image_baselines(photos) -> dict[str, float]:
    """ROC AUCs, blocked against free, of scores that read no model: how dark the photo is
    (255 minus its mean gray level) and how dark its lower half is (an obstacle close ahead
    fills the lower view and shades it). A model's AUC means little unless it beats these.

    >>> from visavoid.data.photos import PhotoSet
    >>> dark, light = np.full((4, 4, 3), 20, np.uint8), np.full((4, 4, 3), 200, np.uint8)
    >>> image_baselines(PhotoSet([dark, light], np.array([1, 0]), ["b", "f"], [], "blocked-free"))
    {'darker photo': 1.0, 'darker lower half': 1.0}
    """
    import cv2
    from sklearn.metrics import roc_auc_score

    gray = [cv2.cvtColor(im, cv2.COLOR_RGB2GRAY).astype(float) for im in photos.images]
    scores = {
        "darker photo": [255 - g.mean() for g in gray],
        "darker lower half": [255 - g[g.shape[0] // 2 :].mean() for g in gray],
    }
    truth = np.asarray(photos.labels) == 1
    return {name: round(float(roc_auc_score(truth, v)), 4) for name, v in scores.items()}


def score_photos(policy, photos, *, progress: bool = False) -> list[dict]:
    """Per photo of `photos` (a `PhotoSet`), in order: {"name", "label", and what
    `policy.obstacle_ahead` says: "score", "blocked", ...}."""
    from tqdm import tqdm

    records = []
    items = zip(photos.names, photos.images, photos.labels, strict=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)  # as `train mrf` scores images
        for name, image, label in tqdm(
            items, total=len(photos), unit="photo", desc="score", disable=not progress
        ):
            records.append({"name": name, "label": int(label), **policy.obstacle_ahead(image)})
    return records


def auc_interval(auc: float, n_pos: int, n_neg: int) -> tuple[float, float]:
    """The approximate 95 % interval of a ROC AUC from `n_pos` positives and `n_neg`
    negatives: ±1.96 standard errors of Hanley and McNeil (1982), clipped to [0, 1].

    >>> auc_interval(0.8, 21, 34)
    (0.6721, 0.9279)
    """
    q1, q2 = auc / (2 - auc), 2 * auc * auc / (1 + auc)
    var = (auc * (1 - auc) + (n_pos - 1) * (q1 - auc**2) + (n_neg - 1) * (q2 - auc**2)) / (
        n_pos * n_neg
    )
    se = math.sqrt(max(var, 0.0))
    return round(max(0.0, auc - 1.96 * se), 4), round(min(1.0, auc + 1.96 * se), 4)


def most_wrong(scores, labels, n: int) -> dict[str, list[int]]:
    """The indices of the `n` free photos (label 0) with the highest scores and of the `n`
    blocked photos (label 1) with the lowest, most wrong first (ties in input order).

    >>> most_wrong([0.2, 0.9, 0.5, 0.1], [0, 0, 1, 1], 1)
    {'free': [1], 'blocked': [3]}
    """
    scores, labels = np.asarray(scores, float), np.asarray(labels)
    free, blocked = np.flatnonzero(labels == 0), np.flatnonzero(labels == 1)
    return {
        "free": free[np.argsort(-scores[free], kind="stable")][:n].tolist(),
        "blocked": blocked[np.argsort(scores[blocked], kind="stable")][:n].tolist(),
    }


def blocked_free_summary(
    scores, blocked, labels, names: Sequence[str], *, n_wrong: int = 8
) -> dict:
    """The figures of a model on blocked/free photos.

    Args:
        scores: (N,) "obstacle ahead" scores, higher for blocked.
        blocked: (N,) bool, the model's own decision.
        labels: (N,) 1 blocked, 0 free.
        names: (N,) photo names.
        n_wrong: photos of each class in `most_wrong`.

    Returns:
        {"auc", "auc_interval", "accuracy" (a `protocol.rate` record), "majority_accuracy"
        (always the larger class), "confusion" {"tp", "fn", "fp", "tn"} (positive =
        blocked), "roc" {"fpr", "tpr", "thresholds"}, "operating_point" {"fpr", "tpr"} of
        the decision, "most_wrong" {"free": [{"name", "score"}], "blocked": [...]}}.

    Raises:
        ConfigError: the photos are not of both classes (an AUC needs both).
    """
    from sklearn.metrics import roc_auc_score, roc_curve

    scores, blocked, labels = np.asarray(scores, float), np.asarray(blocked, bool), np.array(labels)
    n_pos, n_neg = int((labels == 1).sum()), int((labels == 0).sum())
    if not (n_pos and n_neg):
        raise ConfigError(
            f"The ROC AUC needs photos of both classes; {n_pos} blocked and {n_neg} free "
            "photos were read (see the broken files)."
        )
    truth = labels == 1
    auc = float(roc_auc_score(truth, scores))
    fpr, tpr, thresholds = roc_curve(truth, scores)
    tp, fn = int((blocked & truth).sum()), int((~blocked & truth).sum())
    fp, tn = int((blocked & ~truth).sum()), int((~blocked & ~truth).sum())
    wrong = most_wrong(scores, labels, n_wrong)
    return {
        "auc": round(auc, 4),
        "auc_interval": auc_interval(auc, n_pos, n_neg),
        "accuracy": rate(tp + tn, len(labels)),
        "majority_accuracy": rate(max(n_pos, n_neg), len(labels)),
        "confusion": {"tp": tp, "fn": fn, "fp": fp, "tn": tn},
        "roc": {
            "fpr": np.round(fpr, 4).tolist(),
            "tpr": np.round(tpr, 4).tolist(),
            "thresholds": [round(float(t), 4) if np.isfinite(t) else None for t in thresholds],
        },
        "operating_point": {"fpr": round(fp / n_neg, 4), "tpr": round(tp / n_pos, 4)},
        "most_wrong": {
            k: [{"name": names[i], "score": round(float(scores[i]), 4)} for i in v]
            for k, v in wrong.items()
        },
    }


def table_one(policy, photos, *, progress: bool = False) -> dict:
    """The region model's Table I rows on labelled images, over all the images.

    Every image is predicted as the `mrf` policy predicts (its classes and inference); the
    pixel counts of all images are pooled, so images of different sizes mix.

    Returns:
        {"classes", "images", "rows": {"local only": row, "full MRF (INFERENCE)": row}
        (the second without `inference="local"`), each row as `mrf.metrics.class_scores`
        over all images, "markdown": the rows as a markdown table of percent}.

    Raises:
        ConfigError: `policy` is not the region model's, or no image was read.
    """
    from tqdm import tqdm

    from visavoid.mrf.metrics import cells_to_pixels, class_masks, class_scores, markdown_rows

    if not hasattr(policy, "obstacle_maps"):
        raise ConfigError(
            f"The {policy.name} model has no per-pixel output: Table I (images with per-pixel "
            "labels) scores a region model (`visavoid train mrf`). Score it on a blocked/free "
            "folder instead."
        )
    if not len(photos):
        raise ConfigError(f"No labelled image could be read ({len(photos.broken)} broken).")
    classes = policy.classes
    names = ["local only"] + ([] if policy.local_only else [f"full MRF ({policy.model.inference})"])
    truth, pooled = [], {name: [] for name in names}
    items = zip(photos.images, photos.pixel_labels, strict=True)
    for image, labels in tqdm(
        items, total=len(photos), unit="image", desc="table I", disable=not progress
    ):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConvergenceWarning)
            cells, prediction, _ = policy.obstacle_maps(image)
        shape = image.shape[:2]
        local = cells if prediction is None else prediction.local_labels
        truth.append(class_masks(labels[None], classes)[0])
        for name, maps in zip(
            names, (local, None if prediction is None else prediction.labels), strict=False
        ):
            pooled[name].append(cells_to_pixels(maps, policy.cell_px, shape))

    def flat(maps):  # (1, C, 1, all pixels): pixel counts pooled over images of any size
        return np.concatenate([m.reshape(len(classes), -1) for m in maps], axis=1)[None, :, None]

    truth = flat(truth)
    rows = {
        name: class_scores(flat(maps), truth, classes, only_images_with_class=False)
        for name, maps in pooled.items()
    }
    return {
        "classes": list(classes),
        "images": len(photos),
        "rows": rows,
        "markdown": markdown_rows(rows, classes),
    }


def score_model(
    model, photos, *, source="", n_wrong: int = 8, progress: bool = False, left_out=()
) -> dict:
    """Score the model at `model` on `photos` (read from the folder `source`): the results
    `write_outputs` writes. `left_out`: the names of the folder's photos not scored because
    the model was fine-tuned on them (`without_tuned_photos`), recorded as "left_out".

    Returns:
        {"model", "policy", "rule" (how the model scores and decides), "photos_dir"
        (`source`), "layout", "counts" (`PhotoSet.counts`), "broken" [{"file", "reason"}],
        and for blocked/free photos "summary" (`blocked_free_summary`), "soft_summary"
        (the region model's soft share: its AUC, interval, ROC curve and most wrong),
        "baselines" (`image_baselines`) and "per_photo" (name, label, score, decision and
        the policy's extras); for labelled
        images "table_one" (`table_one`)}.

    Raises:
        ConfigError: a model that is not a single-image one, a CNN on labelled images, or
            photos of one class only.
    """
    name, policy = load_single_image_policy(model)
    results = {
        "model": str(model),
        "policy": name,
        "rule": policy.obstacle_ahead_rule,
        "photos_dir": str(source),
        "layout": photos.layout,
        "counts": photos.counts(),
        "broken": [{"file": f, "reason": r} for f, r in photos.broken],
        "left_out": list(left_out),
    }
    if photos.layout == "labelled":
        results["table_one"] = table_one(policy, photos, progress=progress)
        return results
    records = score_photos(policy, photos, progress=progress)
    scores = [r["score"] for r in records]
    blocked = [r["blocked"] for r in records]
    results["summary"] = blocked_free_summary(
        scores, blocked, photos.labels, photos.names, n_wrong=n_wrong
    )
    if records and "soft" in records[0]:
        soft = blocked_free_summary(
            [r["soft"] for r in records], blocked, photos.labels, photos.names, n_wrong=n_wrong
        )
        results["soft_summary"] = {k: soft[k] for k in ("auc", "auc_interval", "roc", "most_wrong")}
    results["baselines"] = image_baselines(photos)
    results["per_photo"] = records
    return results


def without_tuned_photos(model, photos, source) -> tuple:
    """`photos` less the ones the model at `model` was fine-tuned on, when `source` is the
    folder it was fine-tuned from (`visavoid train cnn|mrf --init --photos` saves their
    names in the model's "meta"): (the photos to score, the names left out). A figure on a
    fine-tuned model is then over photos it never trained on."""
    from visavoid.core.checkpoint import checkpoint_paths, read_json

    json_path, _ = checkpoint_paths(model)
    tuned = ((read_json(json_path, "model").get("meta") or {}).get("photos")) or {}
    if not isinstance(tuned, dict) or not tuned.get("used"):
        return photos, []
    if Path(str(tuned.get("folder", ""))).resolve() != Path(source).resolve():
        return photos, []
    used = set(tuned["used"])
    keep = [i for i, n in enumerate(photos.names) if n not in used]
    if len(keep) == len(photos):
        return photos, []
    kept = photos.subset(keep)
    return kept, sorted(used & set(photos.names))


def summary_line(results: dict) -> str:
    """One line of the headline figures (what `visavoid score` prints)."""
    c = results["counts"]
    head = f"{results['policy']} model on {c['photos']} "
    if "table_one" in results:
        t = results["table_one"]
        name = list(t["rows"])[-1]
        avg = t["rows"][name]["average"]
        p, r = ((100 * v) if v is not None else math.nan for v in (avg["precision"], avg["recall"]))
        return (
            head + f"labelled images, {c['broken']} broken: {name} average precision "
            f"{p:.1f} %, recall {r:.1f} % over all images"
        )
    s = results["summary"]
    lo, hi = s["auc_interval"]
    soft = f" (soft {results['soft_summary']['auc']:.2f})" if "soft_summary" in results else ""
    majority = 100 * s["majority_accuracy"]["rate"]
    base = ", ".join(f"{k} {v:.2f}" for k, v in results["baselines"].items())
    return (
        head + f"photos ({c['blocked']} blocked, {c['free']} free), {c['broken']} broken: "
        f"ROC AUC {s['auc']:.2f} [{lo:.2f}-{hi:.2f}]{soft} (no model: {base}), accuracy at "
        f"its threshold {format_rate(s['accuracy'])} (majority class {majority:.0f} %)"
    )


# ---------------------------------------------------------------------------- outputs
def save_roc(path, summary: dict, *, title: str, soft: dict | None = None) -> Path:
    """Write a PNG of the ROC curve with the model's operating point (and the curve of the
    `soft` score's summary, if given)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from visavoid.evaluation.plots import _save

    fig, ax = plt.subplots(figsize=(4.2, 4.0), dpi=110)
    ax.plot([0, 1], [0, 1], ls="--", color="#9aa5b1", lw=1, label="chance")
    ax.plot(summary["roc"]["fpr"], summary["roc"]["tpr"], color="#3a6ea5",
            label=f"AUC {summary['auc']:.2f}")  # fmt: skip
    if soft is not None:
        ax.plot(soft["roc"]["fpr"], soft["roc"]["tpr"], color="#b08040", ls=":",
                label=f"soft share, AUC {soft['auc']:.2f}")  # fmt: skip
    op = summary["operating_point"]
    ax.plot([op["fpr"]], [op["tpr"]], "o", color="#c04040", label="its decision")
    ax.set_xlabel("free photos called blocked (false positive rate)")
    ax.set_ylabel("blocked photos called blocked (true positive rate)")
    ax.set_xlim(-0.02, 1.02)
    ax.set_ylim(-0.02, 1.02)
    ax.legend(fontsize=8, loc="lower right")
    ax.set_title(title, fontsize=9)
    return _save(fig, path)


def save_score_histogram(path, scores, labels, *, title: str) -> Path:
    """Write a PNG of the scores' histogram, blocked and free photos apart."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from visavoid.evaluation.plots import _save

    scores, labels = np.asarray(scores, float), np.asarray(labels)
    fig, ax = plt.subplots(figsize=(5.0, 3.4), dpi=110)
    bins = np.linspace(0.0, 1.0, 21)
    for label, name, colour in ((0, "free", "#3a7d2c"), (1, "blocked", "#c04040")):
        ax.hist(scores[labels == label], bins=bins, alpha=0.6, color=colour,
                label=f"{name} ({int((labels == label).sum())})")  # fmt: skip
    ax.set_xlabel("obstacle-ahead score")
    ax.set_ylabel("photos")
    ax.legend(fontsize=8)
    ax.set_title(title, fontsize=9)
    return _save(fig, path)


def _thumbnail(image: np.ndarray) -> str:
    """A JPEG data URI of `image` with its longest side `THUMB_PX`."""
    import base64

    import cv2

    h, w = image.shape[:2]
    s = THUMB_PX / max(h, w)
    small = cv2.resize(image, (max(1, round(w * s)), max(1, round(h * s))),
                       interpolation=cv2.INTER_AREA)  # fmt: skip
    _, buf = cv2.imencode(".jpg", cv2.cvtColor(small, cv2.COLOR_RGB2BGR))
    return "data:image/jpeg;base64," + base64.b64encode(buf.tobytes()).decode()


def write_outputs(results: dict, photos, out, *, command: str = "") -> list[Path]:
    """Write `out/results.json`, the figures and `out/report.html` for `results` (of
    `score_model` on `photos`); return the paths written."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    figures: list[tuple[str, Path]] = []
    title = f"{results['policy']} on {Path(results['photos_dir']).name}"
    if "summary" in results:
        figures.append(("ROC curve, blocked against free",
                        save_roc(out / "roc.png", results["summary"], title=title,
                                 soft=results.get("soft_summary"))))  # fmt: skip
        scores = [r["score"] for r in results["per_photo"]]
        figures.append(("scores by class", save_score_histogram(
            out / "scores.png", scores, photos.labels, title=title)))  # fmt: skip
    else:
        from visavoid.evaluation.plots import save_precision_recall

        t = results["table_one"]
        figures.append(("Table I over all images (n/a: undefined, nothing predicted or "
                        "nothing of the class)",
                        save_precision_recall(out / "table-one.png", t["rows"],
                                              [*t["classes"], "average", "any"],
                                              title=f"Table I: {title}")))  # fmt: skip
    results = {**results, "command": command, "figures": [str(p.name) for _, p in figures]}
    written = [p for _, p in figures]
    (out / "results.json").write_text(json.dumps(results, indent=1) + "\n")
    written.append(out / "results.json")
    written.append(_write_page(results, photos, figures, out / "report.html"))
    return written


def _write_page(results: dict, photos, figures, path: Path) -> Path:
    from visavoid.evaluation.report import cell

    esc = html.escape
    c = results["counts"]
    parts = [
        "<!doctype html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>visavoid score: {esc(results['policy'])} on real photos</title>",
        "<style>",
        "body{font-family:system-ui,sans-serif;margin:2em auto;max-width:78em;color:#222}",
        "table{border-collapse:collapse;margin:1em 0;font-size:0.92em}",
        "th,td{border:1px solid #bbb;padding:0.3em 0.6em;text-align:left;vertical-align:top}",
        "th{background:#eee}figure{display:inline-block;margin:0.5em;max-width:36em}",
        "figure img{max-width:100%;border:1px solid #ccc}code{background:#f4f4f4}",
        ".thumbs figure{max-width:10em;font-size:0.8em;word-break:break-all}",
        "</style></head><body>",
        f"<h1>{esc(results['policy'])} model on real photos</h1>",
        f"<p>Model <code>{esc(results['model'])}</code>, photos "
        f"<code>{esc(results['photos_dir'])}</code> ({esc(results['layout'])} layout): "
        f"{c['photos']} scored, {c['broken']} broken"
        + (
            f", {len(results['left_out'])} left out (the model was fine-tuned on them)"
            if results.get("left_out")
            else ""
        )
        + ". Command: "
        f"<code>{esc(results.get('command', ''))}</code></p>",
        f"<p>How it scores and decides: {esc(results['rule'])}.</p>",
    ]
    if "summary" in results:
        s = results["summary"]
        lo, hi = s["auc_interval"]
        conf = s["confusion"]
        figures_rows = [
            ("photos", f"{c['blocked']} blocked, {c['free']} free"),
            (
                "ROC AUC, blocked against free [≈95 % interval]",
                f"{s['auc']:.3f} [{lo:.2f}-{hi:.2f}]",
            ),
            *(
                (f"ROC AUC of no model: {name}", f"{auc:.3f}")
                for name, auc in results["baselines"].items()
            ),
            ("accuracy at its threshold", cell(s["accuracy"])),
            ("accuracy of always the larger class", cell(s["majority_accuracy"])),
            ("blocked photos", f"{conf['tp']} called blocked, {conf['fn']} called free"),
            ("free photos", f"{conf['fp']} called blocked, {conf['tn']} called free"),
        ]
        if "soft_summary" in results:
            soft = results["soft_summary"]
            slo, shi = soft["auc_interval"]
            figures_rows.insert(
                2, ("ROC AUC of the soft share", f"{soft['auc']:.3f} [{slo:.2f}-{shi:.2f}]")
            )
        parts.append("<table><tbody>")
        parts += [f"<tr><th>{esc(k)}</th><td>{esc(v)}</td></tr>" for k, v in figures_rows]
        parts.append("</tbody></table>")
    else:
        t = results["table_one"]
        cols = [*t["classes"], "average", "any"]
        parts.append(f"<h2>Table I over all {t['images']} images, percent</h2><table><thead>"
                     "<tr><th>algorithm</th>" + "".join(
                         f"<th>{esc(col)} P</th><th>{esc(col)} R</th>" for col in cols)
                     + "</tr></thead><tbody>")  # fmt: skip
        for name, row in t["rows"].items():
            cells = "".join(f"<td>{_pct(row[col].get(k))}</td>" for col in cols
                            for k in ("precision", "recall"))  # fmt: skip
            parts.append(f"<tr><td>{esc(name)}</td>{cells}</tr>")
        parts.append("</tbody></table>")
    for caption, file in figures:
        parts.append(
            f'<figure><img src="{esc(file.name)}" alt="{esc(caption)}">'
            f"<figcaption>{esc(caption)}</figcaption></figure>"
        )
    if "summary" in results:
        index = {n: i for i, n in enumerate(photos.names)}
        heads = {
            "free": "Free photos it scores highest (most wrongly blocked)",
            "blocked": "Blocked photos it scores lowest (most wrongly free)",
        }
        decided = {r["name"]: r["blocked"] for r in results["per_photo"]}
        for kind, heading in heads.items():
            parts.append(f'<h2>{esc(heading)}</h2><div class="thumbs">')
            for item in results["summary"]["most_wrong"][kind]:
                said = "blocked" if decided[item["name"]] else "free"
                parts.append(
                    f'<figure><img src="{_thumbnail(photos.images[index[item["name"]]])}" '
                    f'alt="{esc(item["name"])}"><figcaption>{esc(item["name"])}<br>score '
                    f"{item['score']:.3f}, called {said}</figcaption></figure>"
                )
            parts.append("</div>")
    if results["broken"]:
        parts.append(f"<h2>Broken files ({len(results['broken'])}, not scored)</h2><ul>")
        parts += [f"<li><code>{esc(b['file'])}</code>: {esc(b['reason'])}</li>"
                  for b in results["broken"]]  # fmt: skip
        parts.append("</ul>")
    parts.append("</body></html>")
    path.write_text("\n".join(parts) + "\n", encoding="utf-8")
    return path


def _pct(v) -> str:
    return "–" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{100 * v:.1f}"


__all__ = [
    "OUTPUTS",
    "SINGLE_IMAGE",
    "auc_interval",
    "blocked_free_summary",
    "image_baselines",
    "load_single_image_policy",
    "most_wrong",
    "score_model",
    "score_photos",
    "summary_line",
    "table_one",
    "write_outputs",
]
