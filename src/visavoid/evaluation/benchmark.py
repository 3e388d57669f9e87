"""The benchmark's test stages: trained models in, the figures of the page out.

Each stage runs one system's closed-loop trials on test world seeds with its baselines in
the same run, and returns `{"rows", "figures", ...}`: the rows of the page
(`visavoid.evaluation.report.row`: value, baselines, paper, target, met) and the pictures
as (caption, file). `visavoid benchmark` trains the models and calls them; `visavoid demo`
calls them on its own models, so that its summary is a benchmark run too.

- `ground_test`: the NNOA networks in `office` (unseen layouts) and the unseen `lab`,
  beside standstill, spin, forward, flow-balance and the VFF expert; success is
  collision-free and at least half the expert's distance from the same start.
- `aerial_test`: the region MRF on the paper's protocol and the harder one (random hover, a
  flanking obstacle), beside blind, random and the true labels' choice.
- `course_test`: the CNN pilots on FumeBot's course tests beside the operator and always W.
- `nnoa_rows`, `table_one_rows`, `cnn_rows`: the offline figures of the training reports.
- `real_test`: the single-image models, trained in the simulator only, on real photos: ROC
  AUC of blocked against free on the JetBot photos (the CNN and the region model), and the
  region model's any-obstacle pixels on CamVid's val images.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from visavoid.evaluation.protocol import rate
from visavoid.evaluation.report import row

#: the recovery NNOA's frozen setting (chosen on development seeds in the notes)
RECOVERY_OPTIONS = {"recovery_votes": 3}
#: the ground trials' worlds: the collection's world (unseen layouts) and the unseen world
GROUND_WORLDS = ("office", "lab")
#: ground baselines beside the networks, label -> (policy, options)
GROUND_BASELINES = {
    "standstill": ("standstill", {}),
    "spin": ("spin", {}),
    "forward": ("forward", {}),
    "flow-balance": ("flow-balance", {}),
    "vff (expert)": ("vff", {}),
}
#: the course tests' baselines, label -> (policy, options)
COURSE_BASELINES = {"operator": ("course-operator", {}), "always W": ("forward", {})}
#: the aerial trials' classes, each faced in its world
AERIAL_CLASSES = ("tree", "fence", "pole")
#: test world seeds are spread so that the systems and worlds never share one
SEED_OFFSETS = {"office": 0, "lab": 1000, "aerial": 2000, "aerial-hard": 3000, "course": 4000}


@dataclass(frozen=True)
class TestRun:
    """Where and how a test stage runs: the first test world seed, the seed of every other
    draw (starts, noise), worker processes and progress bars."""

    test_seed: int
    seed: int = 0
    workers: int = 2
    progress: bool = True

    def world_seed(self, part: str) -> int:
        """The first world seed of `part` (a key of `SEED_OFFSETS`)."""
        return self.test_seed + SEED_OFFSETS[part]


def _pct(x: float) -> str:
    return f"{100 * x:.1f} %"


# ---------------------------------------------------------------- ground: the NNOA networks
def ground_entries(models: dict[str, str]) -> dict[str, tuple[str, dict]]:
    """label -> (policy, options): the networks of `models` (label -> NNOA model path; a
    label starting "nnoa-recovery" drives with `RECOVERY_OPTIONS`), then the baselines."""
    entries = {
        label: ("nnoa", {"model": str(path),
                         **(RECOVERY_OPTIONS if label.startswith("nnoa-recovery") else {})})
        for label, path in models.items()
    }  # fmt: skip
    return entries | GROUND_BASELINES


def ground_specs(
    entries: dict[str, tuple[str, dict]],
    *,
    world: str,
    trials: int,
    seconds: float,
    run: TestRun,
    per_world: int = 2,
) -> list:
    """The trials of every entry from the same starts in `world`: `trials` per policy,
    `per_world` starts a layout from the world's first test seed, grouped by start."""
    from visavoid.evaluation.trials import TrialSpec, random_starts

    specs = []
    for i in range(trials):
        w_seed = run.world_seed(world) + i // per_world
        start = random_starts(world, per_world, seed=run.seed + w_seed, world_seed=w_seed)
        for label, (policy, options) in entries.items():
            specs.append(
                TrialSpec(policy=policy, world=world, world_seed=w_seed,
                          start=start[i % per_world], duration_s=seconds, seed=run.seed + i,
                          policy_options=options, label=label)
            )  # fmt: skip
    return specs


def ground_rows(world: str, table: dict, networks) -> list[dict]:
    """The rows of one world's trials (`trials.summarize` of results scored against the
    reference): each network's success beside every baseline's, with its target."""
    seen = "layouts never collected in" if world == "office" else "a world never seen"
    baselines = {label: table[label]["success"] for label in GROUND_BASELINES}
    balance = table["flow-balance"]["success"]
    rows = []
    for label in networks:
        mine = table[label]["success"]
        if label.startswith("nnoa-recovery"):
            rows.append(row("flow", f"{label} success, {world} ({seen})", mine,
                            baselines=baselines, target="≥ 85 %", met=mine["rate"] >= 0.85,
                            note=_distances(table, (label, "vff (expert)"))))  # fmt: skip
        else:
            rows.append(row("flow", f"{label} (faithful) success, {world} ({seen})", mine,
                            baselines=baselines, target="above the flow-balance baseline",
                            met=mine["k"] > balance["k"],
                            note=_distances(table, (label, "flow-balance"))))  # fmt: skip
    return rows


def ground_test(
    out: Path,
    models: dict[str, str],
    *,
    trials: int,
    seconds: float,
    run: TestRun,
    maps: int = 1,
) -> dict:
    """The networks of `models` (label -> NNOA model path) and the ground baselines from the
    same starts in `GROUND_WORLDS`, scored against the VFF expert; a bar chart in `out` and,
    in `out/WORLD`, a map of every policy's path from each of the first `maps` starts.

    Returns:
        {"rows": the rows of both worlds, "world_rows": world -> its rows, "figures",
        "tables": world -> `summarize` table, "maps": world -> map files, "results":
        world -> its `TrialResult`s, grouped by start}.
    """
    from visavoid.evaluation.plots import save_paths
    from visavoid.evaluation.trials import run_trials, summarize
    from visavoid.sim.worlds import make_world

    entries = ground_entries(models)
    specs = {w: ground_specs(entries, world=w, trials=trials, seconds=seconds, run=run)
             for w in GROUND_WORLDS}  # fmt: skip
    flat = [s for w in GROUND_WORLDS for s in specs[w]]
    results = run_trials(flat, workers=run.workers, progress=run.progress, reference=True)
    done = {"rows": [], "world_rows": {}, "figures": [], "tables": {}, "maps": {},
            "results": {}}  # fmt: skip
    for world in GROUND_WORLDS:
        done["results"][world] = rs = [r for r in results if r.spec.world == world]
        done["tables"][world] = table = summarize(rs)
        done["world_rows"][world] = ground_rows(world, table, models)
        done["rows"] += done["world_rows"][world]
        done["maps"][world] = []
        for k in range(min(maps, trials)):
            group = rs[k * len(entries) : (k + 1) * len(entries)]
            w_seed = group[0].spec.world_seed
            ends = ", ".join(f"{r.spec.name} {'hit' if r.collided else 'clear'}" for r in group)
            picture = save_paths(
                out / world / f"paths_{k:02d}.png",
                make_world(world, w_seed),
                {r.spec.name: r.path for r in group},
                collisions={r.spec.name: r.collided for r in group},
                title=f"{world} (test seed {w_seed}), trial {k}: {ends}",
            )
            done["maps"][world].append(str(picture))
        done["figures"].append((f"{world}: the first test start, every policy's path",
                                done["maps"][world][0]))  # fmt: skip
    bars = save_success(out / "success.png", done["tables"], models)
    done["figures"].insert(0, ("ground trials: success per policy (the networks in colour)",
                               str(bars)))  # fmt: skip
    return done


def save_success(path: Path, tables: dict[str, dict], networks) -> Path:
    """The bar chart of every policy's success per world (world -> `summarize` table)."""
    from visavoid.evaluation.plots import save_rates

    return save_rates(
        path,
        {world: {label: r["success"] for label, r in table.items()}
         for world, table in tables.items()},
        title="ground trials on test seeds: collision-free and ≥ half the expert's distance",
        target=0.85,
        highlight=tuple(networks),
    )  # fmt: skip


def _distances(table: dict, labels) -> str:
    """ "mean distance / area: nnoa 6.1 m / 3.5 m²; ...": beside a success rate."""
    return "mean distance / area: " + "; ".join(
        f"{label} {table[label]['mean_distance_m']:.1f} m / {table[label]['mean_area_m2']:.1f} m²"
        for label in labels
    )


def nnoa_rows(reports: dict[str, dict]) -> list[dict]:
    """Offline: each network's test samples within ±5 °/s of the expert (the paper's
    figure), from `visavoid train nnoa` reports (label -> report)."""
    return [
        row("flow", f"{label}: test samples within ±5 °/s of the expert",
            {"share": rep["test_within_5"]}, paper="79.6 %",
            note=f"{rep['test_samples']} test samples (their own world seeds), {rep['epochs']} "
                 "epochs (early stopping on the validation part of the training drives)")
        for label, rep in reports.items()
    ]  # fmt: skip


# ---------------------------------------------------------------- aerial: the region MRF
def aerial_test(out: Path, model: str, *, trials: int, run: TestRun) -> dict:
    """The region MRF of `model` and the aerial baselines on the same hovers: `trials` per
    class and protocol, the paper's protocol and the harder one; a bar chart in `out`."""
    from visavoid.evaluation.aerial_trials import HARDER, aerial_comparison
    from visavoid.evaluation.plots import save_rates

    rows, tables, groups = [], {}, {}
    for name, protocol in (("aerial", {}), ("aerial-hard", HARDER)):
        tables[name] = done = aerial_comparison(
            str(model), AERIAL_CLASSES, trials, world_seed=run.world_seed(name),
            seed=run.seed, workers=run.workers, progress=run.progress, **protocol,
        )  # fmt: skip
        total = {label: t["total"] for label, t in done["table"].items()}
        others = [label for label in total if label != "mrf"]
        key = "passed" if protocol else "overall"
        groups[name] = {label: total[label][key] for label in ["mrf", *others]}
        if protocol:
            mrf, blind = total["mrf"]["passed"], total["blind"]["passed"]
            rows.append(row("mrf", "aerial trials passed, harder protocol (random hover, a "
                            "flanking obstacle)", mrf,
                            baselines={k: total[k]["passed"] for k in others},
                            target="≥ 95 % with blind ≤ 55 %",
                            met=mrf["rate"] >= 0.95 and blind["rate"] <= 0.55,
                            note="passed: flown clear and ended past the obstacle"))  # fmt: skip
        else:
            rows.append(row("mrf", "aerial trials avoided, the paper's protocol (Table II)",
                            total["mrf"]["overall"],
                            baselines={k: total[k]["overall"] for k in others},
                            paper="96.2 %", note="avoided: the flown manoeuvre touched "
                            "nothing; a blind diagonal clears most of these"))  # fmt: skip
    bars = save_rates(out / "aerial.png",
                      {"paper's protocol: avoided": groups["aerial"],
                       "harder protocol: passed": groups["aerial-hard"]},
                      title="aerial trials on test seeds", target=0.95,
                      highlight=("mrf",))  # fmt: skip
    return {"rows": rows, "figures": [("aerial trials: the region MRF beside its baselines",
                                       str(bars))], "tables": tables}  # fmt: skip


def _pr(cell: dict) -> str:
    """ "66.7 / 80.3 %": a Table I row's average precision and recall."""
    return f"{100 * cell['precision']:.1f} / {100 * cell['recall']:.1f} %"


def save_table_one(path: Path, report: dict) -> Path:
    """Table I over all test images as bars: the full MRF beside local-only and chance."""
    from visavoid.evaluation.plots import save_precision_recall

    table = {k: report["table"][k] for k in ("full MRF (bp)", "local only", "chance")
             if k in report["table"]}  # fmt: skip
    return save_precision_recall(
        path, table, [*report["classes"], "average", "any"],
        title=f"Table I over all {report['test_images']} test images (instances never "
              "trained or chosen on)",
    )  # fmt: skip


def table_one_rows(report: dict) -> list[dict]:
    """Table I (the region model's test images, from `visavoid train mrf`'s report):
    precision / recall over all test images, the headline, beside local-only and chance;
    and the paper's count (over the images that hold each class)."""
    table, with_class = report["table"], report["table_with_class"]
    mrf, paper = table["full MRF (bp)"]["average"], (0.819, 0.936)
    met = mrf["precision"] >= paper[0] and mrf["recall"] >= paper[1]
    n = (f"{report['test_images']} test images; validation chose coupling "
         f"{report.get('coupling')}, prior {report.get('prior_log_odds')}")  # fmt: skip
    return [
        row("mrf", "Table I precision / recall, full MRF, over all test images",
            _pr(mrf), baselines={k: _pr(table[k]["average"]) for k in ("local only", "chance")
                                 if k in table},
            paper="81.9 / 93.6 % (images with the class)", target="≥ the paper's", met=met,
            note=n),
        row("mrf", "Table I precision / recall, full MRF, over the images with the class",
            _pr(with_class["full MRF (bp)"]["average"]),
            baselines={"local only": _pr(with_class["local only"]["average"])},
            paper="81.9 / 93.6 %", note="the paper's count"),
    ]  # fmt: skip


# ---------------------------------------------------------------- fumebot: the CNN pilots
def course_test(
    out: Path,
    models: dict[str, str],
    *,
    tests: list[str],
    trials: int,
    seconds: float,
    run: TestRun,
) -> dict:
    """The CNN pilots of `models` (label -> model path, run as configured) and the course
    baselines on `tests`, `trials` world seeds each from the same starts; pictures in
    `out`. The first label is the headline."""
    from visavoid.evaluation.course_trials import (
        CourseTrialSpec,
        run_course_trials,
        save_course_paths,
        save_course_summary,
        summarize_courses,
    )
    from visavoid.evaluation.plots import save_rates

    entries = {label: ("cnn", {"model": str(path)}) for label, path in models.items()}
    entries |= COURSE_BASELINES
    specs = [
        CourseTrialSpec(policy=policy, test=test, world_seed=run.world_seed("course") + i,
                        seed=run.seed + i, seconds=seconds, policy_options=options,
                        label=label)
        for test in tests
        for i in range(trials)
        for label, (policy, options) in entries.items()
    ]  # fmt: skip
    results = run_course_trials(specs, workers=run.workers, progress=run.progress)
    table = summarize_courses(results)
    done = {
        label: rate(sum(r.completed for r in results if r.spec.name == label),
                    sum(r.spec.name == label for r in results))
        for label in entries
    }  # fmt: skip
    rows = []
    for label in models:
        switches = table[label]["all"]["switch_rate_hz"]
        rows.append(
            row("fumebot", f"{label}: courses completed without contact ({len(tests)} tests)",
                done[label], baselines={k: done[k] for k in COURSE_BASELINES},
                target="≥ 90 %, ≤ 2 key switches/s",
                met=done[label]["rate"] >= 0.9 and switches <= 2,
                note=f"{switches:.2f} key switches/s")
        )  # fmt: skip
    maps = []
    for test in tests:  # each test's first world seed: every pilot's path on one map
        first = min(r.spec.world_seed for r in results if r.spec.test == test)
        group = [r for r in results if r.spec.test == test and r.spec.world_seed == first]
        maps.append(str(save_course_paths(out / f"paths_{test}.png", group)))
    pilots = save_course_summary(out / "pilots.png", table, results)
    bars = save_rates(out / "completed.png", {"course tests": done},
                      title="course tests on test seeds: completed without contact",
                      ylabel="completed", target=0.9, highlight=tuple(models))  # fmt: skip
    return {
        "rows": rows,
        "figures": [("courses completed per pilot", str(bars)),
                    ("how the course trials ended, per pilot", str(pilots))],
        "courses": table,
        "maps": maps,
        "trials": [r.summary() for r in results],
    }  # fmt: skip


def cnn_rows(reports: dict[str, dict]) -> list[dict]:
    """Offline: each CNN's accuracy on the held-out test drives beside always W and
    pressing the previous key again on the same frames, and on the key-switch frames
    (`visavoid train cnn` reports, label -> report)."""
    out = []
    for label, rep in reports.items():
        baselines = {"repeat the previous key": {"share": rep["test_accuracy_repeat_previous_key"]}}
        if rep.get("test_accuracy_always_w") is not None:
            baselines["always W"] = {"share": rep["test_accuracy_always_w"]}
        switch = rep.get("test_accuracy_key_switches")
        note = f"{rep['test_frames']} test frames"
        if rep.get("chosen_epoch") is not None:
            note += f", epoch {rep['chosen_epoch']} kept on validation"
        if switch is not None:
            always = rep.get("test_accuracy_key_switches_always_w")
            n = rep.get("test_key_switch_frames")
            note += (f"; on the {n if n is not None else ''} key-switch frames "
                     f"{_pct(switch)} (always W {_pct(always) if always is not None else '–'}, "
                     "repeating the previous key 0 % by construction)")  # fmt: skip
        out.append(row("fumebot", f"{label}: key accuracy on held-out drives",
                       {"share": rep["test_accuracy"]}, baselines=baselines, target="≥ 95 %",
                       met=rep["test_accuracy"] >= 0.95, note=note))  # fmt: skip
    return out


__all__ = [
    "AERIAL_CLASSES",
    "COURSE_BASELINES",
    "GROUND_BASELINES",
    "GROUND_WORLDS",
    "RECOVERY_OPTIONS",
    "SEED_OFFSETS",
    "TestRun",
    "aerial_test",
    "cnn_rows",
    "course_test",
    "ground_entries",
    "ground_rows",
    "ground_specs",
    "ground_test",
    "nnoa_rows",
    "save_success",
    "save_table_one",
    "table_one_rows",
]


# ---------------------------------------------------------------- real images
#: the real data sets the real-images stage reads under its folder (`../shared/data` here)
JETBOT_DIR, CAMVID_VAL_DIR = "jetbot-blocked-free", "camvid-160x120/val"
#: what each model is called on the page
REAL_NAMES = {"cnn": "FumeBot CNN", "mrf": "region model"}


def real_test(out: Path, models: dict[str, str], root: Path) -> dict:
    """Score the simulator-trained single-image `models` ({"cnn": path, "mrf": path}, either
    or both) on the real data sets under `root` (`JETBOT_DIR`, `CAMVID_VAL_DIR`; a set that
    is missing is skipped and said so), writing each scoring's `visavoid score` outputs
    under `out`.

    Returns:
        {"rows", "figures", "scores": {"cnn-jetbot": summary, ...}, "skipped": [why]}.
    """
    from visavoid.data.photos import read_photos
    from visavoid.evaluation.real_images import score_model, write_outputs

    root = Path(root)
    rows, figures, scores = [], [], {}
    sets = {"jetbot": root / JETBOT_DIR, "camvid": root / CAMVID_VAL_DIR}
    skipped = [f"{f} not found: its rows are left out" for f in sets.values() if not f.is_dir()]
    photos = {key: read_photos(folder) for key, folder in sets.items() if folder.is_dir()}

    def scored(name: str, model: str, key: str) -> tuple[dict, Path]:
        """`visavoid score` of `model` on set `key`: its results, and its folder."""
        res = score_model(model, photos[key], source=sets[key])
        folder = out / f"{name}-{key}"
        write_outputs(res, photos[key], folder, command=f"visavoid score --model {model} "
                      f"--photos {sets[key]} --out {folder}")  # fmt: skip
        return res, folder

    for name, model in models.items():
        label = REAL_NAMES[name]
        if "jetbot" in photos:
            res, folder = scored(name, model, "jetbot")
            s = res["summary"]
            scores[f"{name}-jetbot"] = {k: s[k] for k in ("auc", "auc_interval", "accuracy")}
            c = res["counts"]
            lo, hi = s["auc_interval"]
            rows += [
                row("real", f"{label}: ROC AUC, blocked against free, {c['photos']} real "
                    "JetBot photos (trained in the simulator only)", round(s["auc"], 3),
                    baselines={"chance": 0.5, **{f"no model: {k}": v for k, v in
                                                 res["baselines"].items()}},
                    target="≥ 0.90", met=s["auc"] >= 0.90,
                    note=f"≈95 % interval {lo:.2f}-{hi:.2f}; {c['blocked']} blocked, "
                         f"{c['free']} free, {c['broken']} broken files; "
                         f"{res['rule']}"),
                row("real", f"{label}: accuracy of its own decision on those photos",
                    s["accuracy"], baselines={"always the larger class": s["majority_accuracy"]}),
            ]  # fmt: skip
            figures.append((f"{label}: ROC on the real JetBot photos", str(folder / "roc.png")))
        if name == "mrf" and "camvid" in photos:
            res, folder = scored(name, model, "camvid")
            t = res["table_one"]
            best = t["rows"][list(t["rows"])[-1]]["any"]
            # calling every pixel an obstacle: its precision is the obstacle pixels' share
            share = (best["tp"] + best["fn"]) / (best["tp"] + best["fp"] + best["fn"] + best["tn"])
            p, r = best["precision"], best["recall"]
            scores[f"{name}-camvid"] = {"precision": p, "recall": r, "obstacle_share": share}
            rows.append(
                row("real", f"{label}: any-obstacle pixels on {t['images']} CamVid val images "
                    "(trained in the simulator only), precision / recall",
                    _pr({"precision": p or 0.0, "recall": r or 0.0}),
                    baselines={"every pixel obstacle": _pr({"precision": share, "recall": 1.0})},
                    paper="a CamVid-trained model: 73.8 / 98.3 %",
                    target="precision ≥ 60 % at recall ≥ 90 %",
                    met=bool(p is not None and r is not None and p >= 0.6 and r >= 0.9),
                    note=f"classes {', '.join(t['classes'])}")
            )  # fmt: skip
            figures.append((f"{label}: Table I on CamVid val", str(folder / "table-one.png")))
    return {"rows": rows, "figures": figures, "scores": scores, "skipped": skipped}
