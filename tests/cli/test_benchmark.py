"""`visavoid benchmark`: the protocol runs end to end on reserved test seeds, every headline
has its baselines from the same run, standing still never succeeds, and the report renders
in a browser."""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path

import pytest
from tests.cli.helpers import TINY

from visavoid.cli import benchmark, main
from visavoid.evaluation.protocol import TEST_SEEDS

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


@pytest.mark.slow
def test_the_benchmark_stage_reproduces_the_demos_rows_from_the_same_seeds(tiny_demo, tmp_path):
    """`visavoid demo` runs the benchmark's ground protocol on its own models; the
    benchmark's stage, run again from the same seeds on those models, gives the same rows
    (and every headline has its baselines, on the reserved test seeds)."""
    from visavoid.cli import demo
    from visavoid.evaluation.benchmark import TestRun, ground_test

    _, s = tiny_demo
    models = {name: m["model"] for name, m in s["models"].items() if "model" in m}
    run = TestRun(TEST_SEEDS.start, seed=0, workers=2, progress=False)
    again = ground_test(tmp_path, models, trials=TINY["trials"], seconds=TINY["trial_seconds"],
                        run=run)  # fmt: skip
    demo_rows = [r for world in demo.TRIAL_WORLDS for r in s["trials"][world]["rows"]]
    assert json.loads(json.dumps(again["rows"])) == demo_rows
    for r in demo_rows:
        assert set(r["baselines"]) == {"standstill", "spin", "forward", "flow-balance",
                                       "vff (expert)"}  # fmt: skip
        assert r["baselines"]["standstill"]["k"] == 0 and r["baselines"]["spin"]["k"] == 0
        assert r["value"]["low"] <= r["value"]["rate"] <= r["value"]["high"]
    assert all(r.spec.world_seed in TEST_SEEDS for rs in again["results"].values() for r in rs)
    assert (tmp_path / "success.png").stat().st_size > 10_000


@pytest.mark.slow
@pytest.mark.skipif(CHROMIUM is None, reason="Debian's chromium is not installed (./setup.sh)")
def test_the_report_renders_its_tables_and_pictures_in_a_browser(tiny_demo):
    from playwright.sync_api import sync_playwright

    out, s = tiny_demo
    with sync_playwright() as p:
        browser = p.chromium.launch(
            executable_path=CHROMIUM,
            args=["--no-sandbox", "--disable-gpu", "--disable-background-networking",
                  "--disable-component-update", "--disable-sync", "--no-first-run"],
        )  # fmt: skip
        try:
            page = browser.new_page()
            page.goto((out / "report.html").as_uri())
            rows = page.eval_on_selector_all("table.figures tbody tr", "rs => rs.length")
            assert rows == len(s["rows"])
            tables = page.eval_on_selector_all("table.figures", "ts => ts.length")
            assert tables == 3  # flow, mrf, fumebot
            cells = page.eval_on_selector_all(
                "table.figures tbody tr td:nth-child(6)", "cs => cs.map(c => c.textContent)"
            )
            assert set(cells) <= {"met", "not met", "–"} and "not met" in cells
            page.wait_for_function("[...document.images].every(i => i.complete)", timeout=10_000)
            widths = page.eval_on_selector_all("img", "is => is.map(i => i.naturalWidth)")
            n_pictures = sum(len(f) for f in s["figures"].values())
            assert len(widths) == n_pictures >= 5 and all(w > 100 for w in widths)
        finally:
            browser.close()


def test_every_stage_trains_on_development_seeds_and_tests_on_test_seeds(tmp_path, monkeypatch):
    """The command's wiring (its test stages run for real in `visavoid demo`'s tests, above):
    what is collected and trained where, and which test stage gets which model."""
    from visavoid.cli import collect, collect_keys, train

    calls = []
    monkeypatch.setattr(collect, "run", lambda cfg: calls.append(("collect", cfg)))
    monkeypatch.setattr(collect_keys, "run", lambda cfg: calls.append(("keys", cfg)) or {
        "episodes": 5, "frames": 1, "keys": [0, 1, 0], "outcomes": {}})  # fmt: skip
    reports = {"nnoa": {"test_within_5": 0.9, "test_samples": 10, "epochs": 3}, "mrf": {},
               "cnn": {"test_accuracy": 0.9, "test_accuracy_repeat_previous_key": 0.95,
                       "test_accuracy_always_w": 0.8, "test_frames": 100}}  # fmt: skip
    monkeypatch.setattr(train, "run", lambda cfg: calls.append(("train", cfg)) or reports[
        cfg.model])  # fmt: skip
    seen = {}

    def stage(name):
        def fake(out, models, **kw):
            seen[name] = (models, kw)
            return {"rows": [], "figures": [], "results": {}}

        return fake

    monkeypatch.setattr(benchmark, "ground_test", stage("ground"))
    monkeypatch.setattr(benchmark, "course_test", stage("course"))
    monkeypatch.setattr(benchmark, "aerial_test", stage("aerial"))
    monkeypatch.setattr(benchmark, "real_test", stage("real"))
    monkeypatch.setattr(benchmark, "table_one_rows", lambda report: [])
    monkeypatch.setattr(benchmark, "save_table_one", lambda path, report: path)
    (tmp_path / "real").mkdir()
    cfg = benchmark.Config(systems="flow,mrf,fumebot", out=tmp_path / "b", test_seed=91_000,
                           real=str(tmp_path / "real"), progress=False)  # fmt: skip
    scale = dataclasses.replace(benchmark.SCALES["smoke"], flow_rounds=2, flow_round_samples=50)
    results = benchmark.run(cfg, scale=scale)
    kinds = [k for k, _ in calls]
    assert kinds == ["collect", "train", "train",  # the expert's samples, both networks
                     "collect", "train", "train",  # round 1: faithful drives, both retrain
                     "collect", "train",  # round 2: the recovery network drives, it retrains
                     "train", "keys", "train"]  # fmt: skip
    rounds = [c for k, c in calls if k == "collect"][1:]
    assert [str(c.driver).rsplit("/", 1)[-1] for c in rounds] == ["nnoa", "nnoa-recovery-r1"]
    assert rounds[1].driver_options == {"driver.recovery_votes": "3"}
    assert all(c.test_samples == 0 and c.train_samples == 50 for c in rounds)
    final = [c for k, c in calls if k == "train" and c.model == "nnoa"][-1]
    assert final.recovery and final.extra.count(",") == 1 and final.extra_weight == 4.5
    assert calls[9][1].world_seed == 0  # the operator drives development seeds
    assert calls[8][1].model == "mrf" and seen["aerial"][1]["run"].test_seed == 91_000
    assert [c.recovery for k, c in calls if k == "train" and c.model == "nnoa"] == [
        False, True, False, True, True]  # fmt: skip
    models, kw = seen["ground"]
    assert set(models) == {"nnoa", "nnoa-recovery"} and kw["run"].test_seed == 91_000
    assert models["nnoa-recovery"].endswith("nnoa-recovery-r2")  # the last round's network
    models, kw = seen["course"]
    assert set(models) == {"cnn"} and kw["tests"] == ["corridor-a", "corridor-b", "corridor-c"]
    # the real photos are scored by the simulator-trained single-image models, once trained
    models, kw = seen["real"]
    assert models == {"cnn": str(tmp_path / "b/fumebot/models/cnn"),
                      "mrf": str(tmp_path / "b/mrf/models/mrf")}  # fmt: skip
    assert kw["root"] == tmp_path / "real" and "--real" in results["command"]
    figures = [r["figure"] for r in results["rows"]]
    assert figures == ["nnoa: test samples within ±5 °/s of the expert",
                       "nnoa-recovery: test samples within ±5 °/s of the expert",
                       "cnn: key accuracy on held-out drives"]  # fmt: skip


def test_bad_options_fail_before_anything_runs(tmp_path, capsys):
    assert main(["benchmark", "--test-seed", "500", "--out", str(tmp_path / "a")]) == 2
    assert "development or validation seed" in capsys.readouterr().err
    assert main(["benchmark", "--systems", "flow,nope", "--out", str(tmp_path / "b")]) == 2
    assert "--systems takes some of flow, mrf, fumebot" in capsys.readouterr().err
    assert main(["benchmark", "--real", str(tmp_path / "nope"), "--out", str(tmp_path / "d")]) == 2
    assert "is not a folder" in capsys.readouterr().err
    (tmp_path / "c").mkdir()
    (tmp_path / "c" / "results.json").write_text("{}")
    assert main(["benchmark", "--out", str(tmp_path / "c")]) == 2
    assert "already exists" in capsys.readouterr().err
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


def test_the_real_images_stage_scores_the_simulator_models(tmp_path):
    """The benchmark's real-images section on a CNN and a region model (tiny stand-ins for
    the simulator-trained ones), on a few of the shared real photos (the JetBot and CamVid
    layouts)."""
    from tests.cli.test_mrf_fine_tune_cli import striped_pole_model
    from tests.conftest import SHARED_DATA
    from tests.fumebot.test_cnn import _learnable

    from visavoid.evaluation.benchmark import CAMVID_VAL_DIR, JETBOT_DIR, real_test
    from visavoid.fumebot.cnn import CNNPilot

    jetbot, camvid = SHARED_DATA / JETBOT_DIR, SHARED_DATA / CAMVID_VAL_DIR
    if not (jetbot.is_dir() and camvid.is_dir()):
        pytest.skip(f"real photos not found at {SHARED_DATA} (see ../shared/data/README.md)")
    root = tmp_path / "real"
    for label in ("blocked", "free"):  # 3 photos of each: a fast, real check
        (root / JETBOT_DIR / label).mkdir(parents=True)
        for f in sorted(p for p in (jetbot / label).iterdir() if p.is_file())[:3]:
            shutil.copy(f, root / JETBOT_DIR / label / f.name)
    (root / JETBOT_DIR / "free" / "empty.jpg").write_bytes(b"")  # counted, not scored
    images = root / CAMVID_VAL_DIR
    images.mkdir(parents=True)
    images.with_name("valannot").mkdir()
    for f in sorted(p for p in camvid.iterdir() if p.is_file())[:2]:
        shutil.copy(f, images / f.name)
        shutil.copy(camvid.with_name("valannot") / f.name, images.with_name("valannot") / f.name)
    CNNPilot("small", epochs=1).fit(_learnable(n_episodes=2, n=20)).save(tmp_path / "cnn")
    models = {"cnn": str(tmp_path / "cnn"), "mrf": str(striped_pole_model(tmp_path / "mrf"))}
    part = real_test(tmp_path / "out", models, root=root)
    assert not part["skipped"] and set(part["scores"]) == {"cnn-jetbot", "mrf-jetbot",
                                                             "mrf-camvid"}  # fmt: skip
    figures = [r["figure"] for r in part["rows"]]
    assert sum("ROC AUC" in f for f in figures) == 2 and sum("CamVid" in f for f in figures) == 1
    for r in part["rows"]:
        if "ROC AUC" in r["figure"]:
            assert 0 <= r["value"] <= 1 and r["baselines"]["chance"] == 0.5
            assert set(r["baselines"]) == {"chance", "no model: darker photo",
                                           "no model: darker lower half"}  # fmt: skip
            assert r["met"] == (r["value"] >= 0.9) and "1 broken" in r["note"]
        if "accuracy" in r["figure"]:
            assert r["value"]["n"] == 6 and r["baselines"]["always the larger class"]["k"] == 3
    share = part["scores"]["mrf-camvid"]["obstacle_share"]
    assert 0 < share < 1
    for _, file in part["figures"]:
        assert Path(file).stat().st_size > 1000
    assert (tmp_path / "out" / "cnn-jetbot" / "report.html").exists()
    # a missing set is skipped, and said so
    shutil.rmtree(images)
    part = real_test(tmp_path / "out2", {"mrf": models["mrf"]}, root=root)
    assert len(part["skipped"]) == 1 and "not found" in part["skipped"][0]
    assert not any("CamVid" in r["figure"] for r in part["rows"])
