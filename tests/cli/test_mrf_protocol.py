"""`visavoid train mrf`'s protocol: settings chosen on validation images, test images read
once afterwards, Table I over all test images beside the paper's count."""

from __future__ import annotations

import hashlib
import json
import warnings

import numpy as np
import pytest

from visavoid.cli import main, train, train_mrf
from visavoid.mrf.images import LabelledImages
from visavoid.mrf.metrics import class_scores, held_out_maps, mean_f1
from visavoid.mrf.region_mrf import RegionMRF
from visavoid.sim.worlds.base import ObstacleClass


# ------------------------------------------------------------------ the choice itself
def _cells(n: int, shift: float, noise: float, seed: int):
    """(features (n, 6, 8, 3), truth (n, 1, 6, 8)): a 2-column pole, its feature 0 raised
    by `shift`, plus `noise` on feature 0 everywhere."""
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(n, 6, 8, 3))
    truth = np.zeros((n, 1, 6, 8), bool)
    for i in range(n):
        c = rng.integers(0, 6)
        truth[i, 0, :, c : c + 2] = True
    X[..., 0] += shift * truth[:, 0] + noise * rng.normal(size=(n, 6, 8))
    return X, truth


COUPLINGS, PRIORS = (0.0, 0.5), (-1.0, 0.0, 1.0, 2.0)


def _mean_f1_by_predict(model, X, truth, coupling, prior) -> float:
    """The mean F1 of one setting, recomputed through `predict` (not the chooser's path)."""
    model.set_params(coupling=coupling, prior_log_odds=prior)
    held = held_out_maps(model, list(X), prior)
    row = class_scores(held.smoothed, truth, ["pole"], only_images_with_class=False)
    return mean_f1(row, ["pole"])


def test_the_chosen_setting_is_the_best_on_validation_not_on_test():
    X, y = _cells(30, 2.0, 0.0, seed=0)
    model = RegionMRF(["pole"], coupling=0.0).fit(X, y)
    X_val, y_val = _cells(12, 0.8, 0.0, seed=1)  # weak evidence: a prior for poles helps
    X_test, y_test = _cells(12, 3.0, 1.5, seed=2)  # noisy background: a prior against helps
    grid = [(c, p) for c in COUPLINGS for p in PRIORS]
    val = {g: _mean_f1_by_predict(model, X_val, y_val, *g) for g in grid}
    test = {g: _mean_f1_by_predict(model, X_test, y_test, *g) for g in grid}
    best_val, best_test = max(grid, key=val.get), max(grid, key=test.get)
    assert best_val != best_test and best_val != grid[0]  # a case where a wrong pick shows

    record = train_mrf.choose_on_validation(
        model, list(X_val), y_val, COUPLINGS, PRIORS, cell_px=1, shape=(6, 8)
    )
    chosen = record["chosen"]
    assert (chosen["coupling"], chosen["prior_log_odds"]) == best_val
    assert (model.coupling, model.prior_log_odds) == best_val  # the model runs with it
    assert chosen["mean_f1"] == pytest.approx(val[best_val])
    assert [(c["coupling"], c["prior_log_odds"]) for c in record["candidates"]] == grid


# ------------------------------------------------------------ the command, end to end
WORLD_CLASS = {"trees": ObstacleClass.TREE, "poles": ObstacleClass.POLE}


def _fake_render(n, worlds, *, seed, size, per_world, **_):
    """Labelled images named as rendered ones: 2 worlds x 5 instances x 2 renders, a bright
    block of the world's class on a noise texture (no simulator: the test is about the
    protocol, not the renders)."""
    rng = np.random.default_rng(seed)
    h, w = size
    images, labels, names, groups = [], [], [], []
    for world, klass in WORLD_CLASS.items():
        made = 0
        for instance in range(5):
            world_seed = 100 * instance + (7 if world == "trees" else 3)
            for _ in range(2):
                image = rng.integers(0, 90, (h, w, 3), dtype=np.uint8)
                label = np.zeros((h, w), np.uint8)
                x0 = 4 * made  # every label of a world differs (the test tells them apart)
                width = 16 if klass == ObstacleClass.TREE else 8
                image[:, x0 : x0 + width] = (40, 200, 40) if width == 16 else (220, 220, 220)
                label[:, x0 : x0 + width] = klass
                images.append(image)
                labels.append(label)
                names.append(f"{world}-{world_seed}-{made:04d}.png")
                groups.append(world)
                made += 1
    return LabelledImages(np.stack(images), np.stack(labels), tuple(names), tuple(groups))


def _digest(a) -> str:
    return hashlib.sha1(np.ascontiguousarray(a).tobytes()).hexdigest()


def test_train_mrf_chooses_on_validation_before_it_reads_a_test_image(tmp_path, monkeypatch):
    from visavoid.mrf import filter_bank, images, metrics

    data = _fake_render(20, (), seed=1, size=(48, 64), per_world=1)  # what run() renders
    name_of = {_digest(im): n for im, n in zip(data.images, data.names, strict=True)}
    name_of |= {_digest(lb): n for lb, n in zip(data.labels, data.names, strict=True)}
    events: list[tuple[str, set]] = []

    def record(kind, batch):
        events.append((kind, {name_of.get(_digest(a), "?") for a in batch}))

    transform, masks = filter_bank.FilterBank.transform, metrics.class_masks
    choose = train_mrf.choose_on_validation

    def spy_transform(self, imgs):
        record("features", imgs if np.ndim(imgs) == 4 else [imgs])
        return transform(self, imgs)

    def spy_masks(labels, classes):
        record("truth", labels)
        return masks(labels, classes)

    def spy_choose(*args, **kwargs):
        events.append(("choice", set()))
        return choose(*args, **kwargs)

    monkeypatch.setattr(images, "render_labelled_images", _fake_render)
    monkeypatch.setattr(filter_bank.FilterBank, "transform", spy_transform)
    monkeypatch.setattr(metrics, "class_masks", spy_masks)
    monkeypatch.setattr(train_mrf, "choose_on_validation", spy_choose)
    cfg = train.Config(
        model="mrf", out=tmp_path / "mrf", images=20, image_height=48, classes="tree,pole",
        bands=1, max_samples=600, coupling="0,0.6", prior_log_odds="0,0.8", seed=1,
    )  # fmt: skip
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        report = train.run(cfg)

    splits = report["splits"]
    part_names = {}
    for part in ("train", "validation", "test"):
        inst = set(splits[part]["instances"])
        part_names[part] = {n for n in data.names if n.rsplit("-", 1)[0] in inst}
        assert len(part_names[part]) == splits[part]["images"] > 0
        assert {n.split("-")[0] for n in part_names[part]} == {"trees", "poles"}  # each world
    assert sum(len(v) for v in part_names.values()) == len(data)  # disjoint and covering
    assert (report["train_images"], report["val_images"], report["test_images"]) == (12, 4, 4)

    test_names = part_names["test"]
    at = [kind for kind, _ in events].index("choice")
    assert not any(names & test_names for _, names in events[:at])  # nothing of test before
    assert any(names == part_names["validation"] for _, names in events[:at])
    assert any(names == test_names for _, names in events[at + 1 :])  # then read, once
    assert sum(1 for kind, names in events if kind == "features" and names & test_names) == 1

    chosen = report["validation"]["chosen"]
    assert len(report["validation"]["candidates"]) == 4
    assert chosen["mean_f1"] == max(c["mean_f1"] for c in report["validation"]["candidates"])
    model = RegionMRF.load(tmp_path / "mrf")  # the chosen settings are saved with the model
    assert (model.coupling, model.prior_log_odds) == (chosen["coupling"], chosen["prior_log_odds"])
    assert (report["coupling"], report["prior_log_odds"]) == (model.coupling, model.prior_log_odds)
    saved = json.loads((tmp_path / "mrf.report.json").read_text())
    assert saved["table"] == report["table"]

    # the headline counts every test image, the paper's count only those with the class
    for name in ("chance", "local only", "full MRF (bp)"):
        every, shown = report["table"][name], report["table_with_class"][name]
        for c in ("tree", "pole"):
            assert every[c]["recall"] == pytest.approx(shown[c]["recall"])
            if every[c]["precision"] is not None:
                assert every[c]["precision"] <= shown[c]["precision"] + 1e-12
    # trees and poles each show in half the test images: chance precision halves
    chance, chance_with = report["table"]["chance"], report["table_with_class"]["chance"]
    assert chance["tree"]["precision"] == pytest.approx(chance_with["tree"]["precision"] / 2)
    assert "paper: full MRF, one model" in report["paper"]


@pytest.mark.parametrize(
    ("flags", "message"),
    [
        (["--val-fraction", "0"], "--val-fraction must be in (0, 1)"),
        (["--val-fraction", "0.5", "--test-fraction", "0.5"], "their sum must be below 1"),
        (["--coupling", "0.2,strong"], "--coupling takes a number or comma-separated numbers"),
        (["--prior-log-odds", "0,0"], "--prior-log-odds lists a value twice"),
        (["--coupling", "-0.1"], "--coupling must be at least 0"),
    ],
)
def test_bad_protocol_flags_are_named(flags, message, tmp_path, capsys):
    assert main(["train", "mrf", *flags, "--out", str(tmp_path / "m")]) == 2
    assert message in capsys.readouterr().err


def test_a_labelled_folder_validates_on_blocks_of_its_train_split(tmp_path, monkeypatch):
    data = _fake_render(20, (), seed=2, size=(48, 64), per_world=1)
    data.subset(range(0, 20, 2)).write_folder(tmp_path / "set", "val")  # 10 test images
    data.subset(range(1, 20, 2)).write_folder(tmp_path / "set", "train")  # 10 to split
    read = []
    from visavoid.mrf import images

    load = images.load_labelled_folder
    monkeypatch.setattr(images, "load_labelled_folder", lambda root, split: read.append(split)
                        or load(root, split))  # fmt: skip
    choose = train_mrf.choose_on_validation
    monkeypatch.setattr(train_mrf, "choose_on_validation",
                        lambda *a, **k: read.append("choice") or choose(*a, **k))  # fmt: skip
    cfg = train.Config(
        model="mrf", out=tmp_path / "mrf", labelled=tmp_path / "set", classes="tree,pole",
        bands=1, max_samples=600, coupling="0.4", prior_log_odds="0", val_fraction=0.3,
    )  # fmt: skip
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        report = train.run(cfg)
    assert read == ["train", "choice", "val"]  # the test folder is read after the choice
    # 10 files in blocks of 8: block-0 (8 files) and block-1 (2); round(0.3 * 2) = 1 block
    assert report["val_images"] in (2, 8) and report["train_images"] == 10 - report["val_images"]
    assert report["test_images"] == report["splits"]["test"]["images"] == 10
    assert report["coupling"] == 0.4 and len(report["validation"]["candidates"]) == 1
