"""`visavoid demo`: the whole pipeline at a tiny scale, and its options."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import pytest
from tests.cli.helpers import TINY, nnoa_within_5

from visavoid.cli import demo, main
from visavoid.data import Dataset
from visavoid.evaluation.benchmark import GROUND_BASELINES, SEED_OFFSETS
from visavoid.evaluation.protocol import TEST_SEEDS, VALIDATION_SEEDS


def _image(path):
    img = cv2.imread(str(path))
    assert img is not None, f"{path} is not a readable image"
    return img


@pytest.mark.slow
def test_demo_end_to_end(tiny_demo):
    """The scripted drive of the foundation demo: recorded, read back, drawn."""
    out, summary = tiny_demo
    assert summary["steps"] == 120 and summary["collisions"] == 0
    assert 1.5 < summary["distance_m"] < 0.2 * 12.0 + 0.1
    assert json.loads((out / "summary.json").read_text()) == summary
    _image(out / "demo.png")
    assert len(Dataset(out / "dataset")) == 1
    with pytest.raises(FileExistsError, match="already exists"):
        demo.run(demo.Config(out=out, steps=10, progress=False))


@pytest.mark.slow
def test_demo_writes_every_stage_and_the_summary_holds_its_numbers(tiny_demo):
    out, s = tiny_demo
    # samples
    collected = json.loads((out / "flow" / "collect.json").read_text())
    for part in ("train", "test"):
        assert s["flow"][part] == collected[part]
        assert s["flow"][part]["usable_mirrored"] >= TINY[f"{part}_samples"]
        assert len(Dataset(out / "flow" / part)) == s["flow"][part]["episodes"]
    # both networks, their reports as the summary says
    assert set(s["models"]) == {"nnoa", "nnoa-recovery"}
    for m in s["models"].values():
        report = json.loads(Path(m["model"] + ".report.json").read_text())
        assert {k: m[k] for k in report} == report
        # the summary's figures are those of the saved network on the saved test set
        within_5, epochs = nnoa_within_5(m["model"], out / "flow")
        assert m["test_within_5"] == pytest.approx(within_5, abs=1e-4)
        assert m["epochs"] == epochs <= TINY["max_epochs"]
        for ext in (".json", ".npz", ".flow.json"):
            assert Path(m["model"] + ext).exists()
        for figure in m["figures"]:
            _image(figure)
    assert "test_recovery_accuracy" in s["models"]["nnoa-recovery"]
    # trials: every policy from the same starts in both worlds, results and maps
    assert set(s["trials"]) == {"office", "lab"}
    policies = {"nnoa", "nnoa-recovery", *GROUND_BASELINES}
    for world, t in s["trials"].items():
        assert set(t["summary"]) == policies  # the networks beside every ground baseline
        saved = json.loads(Path(t["results"]).read_text())
        assert saved["summary"] == t["summary"] and len(saved["results"]) == len(policies)
        assert len({str(r["start"]) for r in saved["results"]}) == 1  # like for like
        test_seed = TEST_SEEDS.start + SEED_OFFSETS[world]  # the benchmark's reserved seeds
        assert all(r["world"] == world and r["world_seed"] == test_seed for r in saved["results"])
        assert all(r["success"] is not None for r in saved["results"])  # scored against vff
        assert t["summary"]["standstill"]["success"]["k"] == 0
        assert set(t["modes"]) == set(t["summary"])  # the share of steps per policy mode
        assert sum(t["modes"]["vff (expert)"].values()) == pytest.approx(1.0, abs=1e-3)
        assert [r["figure"].split(" success")[0] for r in t["rows"]] == [
            "nnoa (faithful)", "nnoa-recovery"
        ]  # fmt: skip
        assert len(t["maps"]) == 1
        _image(t["maps"][0])
    # weights analysis
    neurons = json.loads((out / "analysis" / "neurons.json").read_text())
    assert neurons["table1"] == s["analysis"]["table1"] and sum(neurons["table1"].values()) == 8
    assert len(s["analysis"]["figures"]) == 9  # eight Hinton diagrams and the contours
    # the video of a lab run of the recovery network
    v = s["video"]
    assert v["video"] == str(out / "demo-lab.mp4") and v["policy"] == "nnoa-recovery"
    assert v["world"] == "lab" and v["steps"] <= 30
    cap = cv2.VideoCapture(v["video"])
    assert cap.isOpened()
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == v["frames"] == v["steps"] + 1 + 10
    assert (cap.get(cv2.CAP_PROP_FRAME_WIDTH), cap.get(cv2.CAP_PROP_FRAME_HEIGHT)) == tuple(
        v["size_px"]
    )
    # the same start as the lab trial it replays
    lab = json.loads(Path(s["trials"]["lab"]["results"]).read_text())["results"]
    replayed = [r for r in lab if r["policy"] == "nnoa-recovery"][v["trial_index"]]
    assert list(replayed["start"]) == list(v["start"])
    # the readable summary names every number and file
    md = (out / "summary.md").read_text()
    assert set(s["stage_seconds"]) == {
        "record", "collect", "train", "trials", "analysis", "video", "mrf", "cnn"
    }  # fmt: skip
    for text in [
        s["picture"],
        v["video"],
        s["trials"]["lab"]["maps"][0],
        f"{100 * s['models']['nnoa']['test_within_5']:.1f} %",
        str(s["flow"]["train"]["usable_mirrored"]),
        str(s["analysis"]["direction_to_magnitude_weight_ratio"]),
        *s["models"]["nnoa"]["figures"],
        *s["mrf"]["report"]["figures"],
        s["report"],
    ]:
        assert text in md, text
    assert "## Results at a glance" in md and md.count("| flow |") == len(
        [r for r in s["rows"] if r["system"] == "flow"]
    )


@pytest.mark.slow
def test_demo_runs_the_single_image_mrf_pipeline(tiny_demo):
    out, s = tiny_demo
    m = s["mrf"]
    report = json.loads(Path(m["model"] + ".report.json").read_text())
    assert (
        report["train_images"] + report["val_images"] + report["test_images"] == TINY["mrf_images"]
    )
    assert m["report"]["table"] == report["table"]
    assert set(m["trials"]) == {"aerial", "aerial-hard"}
    for name, t in m["trials"].items():
        saved = json.loads(Path(t["results"]).read_text())
        assert saved["table"] == t["table"]
        assert set(t["table"]) == {"blind", "random", "truth", "mrf"}
        trials = saved["trials"]
        assert len(trials) == 4 * 3 * TINY["aerial_trials"]  # four policies, three classes
        # every policy faces the same hovers
        by_policy = {}
        for r in trials:
            by_policy.setdefault(r["policy"], []).append((r["class"], r["world_seed"], r["start"]))
        assert len({tuple(v) for v in by_policy.values()}) == 1
        assert all(w >= TEST_SEEDS.start for _, w, _ in by_policy["mrf"])
        assert {r["placement"] for r in trials} == {"random" if name == "aerial-hard" else "paper"}
    rows = [r for r in s["rows"] if r["system"] == "mrf"]
    assert any("harder protocol" in r["figure"] and set(r["baselines"]) == {
        "blind", "random", "truth"} for r in rows)  # fmt: skip
    assert any("over all test images" in r["figure"] and "chance" in r["baselines"] for r in rows)
    assert "## 7. Single-image MRF" in (out / "summary.md").read_text()


@pytest.mark.slow
def test_demo_runs_the_fumebot_cnn_pipeline(tiny_demo):
    out, s = tiny_demo
    c = s["cnn"]
    root = out / "pilot"
    # the recipe: the operator's drives, the round the first network drove, as recorded
    assert set(c["data"]) == {"operator", "round 1"}
    assert set(c["models"]) == {"cnn", "cnn-r1", "pilot"}
    for name, folder in (("operator", "operator"), ("round 1", "round1")):
        collected = json.loads((root / "data" / folder / "collect.json").read_text())
        d = c["data"][name]
        assert d["episodes"] == collected["episodes"] == TINY["cnn_episodes"]
        assert len(Dataset(root / "data" / folder)) == TINY["cnn_episodes"]
        assert d["frames"] == collected["frames"] == sum(d["keys"])
    assert c["data"]["round 1"]["driver"] == c["models"]["cnn"]["model"]
    # the networks, tested on the operator's whole held-out drives; the round trains too
    first, second = c["models"]["cnn"], c["models"]["cnn-r1"]
    for m in (first, second):
        report = json.loads(Path(m["model"] + ".report.json").read_text())
        assert {k: report[k] for k in m if k != "model"} == {
            k: v for k, v in m.items() if k != "model"
        }
        assert report["split"] == "episodes" and report["epochs"] == TINY["cnn_epochs"]
        assert m["test_frames"] == first["test_frames"]
    held_out = first["val_frames"] + first["test_frames"]
    assert first["train_frames"] + held_out == c["data"]["operator"]["frames"]
    assert second["train_frames"] == first["train_frames"] + c["data"]["round 1"]["frames"]
    # the pilot is the stage the recipe kept on validation seeds
    r = c["recipe"]
    assert set(r["validation"]) == {"r0", "r1"}
    assert r["chosen"] == max(["r0", "r1"], key=lambda n: (r["validation"][n]["completed"],
                                                          n == "r0"))  # fmt: skip
    assert c["models"]["pilot"]["stage"] == ("cnn" if r["chosen"] == "r0" else "cnn-r1")
    assert all(VALIDATION_SEEDS.start <= w < VALIDATION_SEEDS.stop for w in r["validation_seeds"])
    # the key hysteresis tried on the kept pilot, on the same validation trials
    margins = json.loads((root / "recipe.json").read_text())["stages"]["margins"]
    assert set(margins["scores"]) == {"0", "0.1", "0.2", "0.3", "0.5"}
    assert r["switch_margin"] == margins["chosen"]
    from visavoid.fumebot.policy import CNNPolicy
    from visavoid.robot.fumebot_keys import fumebot_config

    pilot = CNNPolicy(fumebot_config(), c["models"]["pilot"]["model"])
    assert pilot.config.switch_margin == r["switch_margin"] and pilot.threshold == 0
    # the corridor tests: every pilot on the same unseen world seeds
    saved = json.loads(Path(c["results"]).read_text())
    assert saved["courses"] == c["courses"]
    assert set(c["courses"]) == {"cnn", "pilot", "operator", "always W"}
    trials = saved["trials"]
    assert len(trials) == 4 * 3 * TINY["cnn_trials"]
    seeds = {p: sorted((t["test"], t["world_seed"]) for t in trials if t["policy"] == p)
             for p in c["courses"]}  # fmt: skip
    assert seeds["cnn"] == seeds["pilot"] == seeds["operator"] == seeds["always W"]
    assert {t for t, _ in seeds["cnn"]} == {"corridor-a", "corridor-b", "corridor-c"}
    assert all(w >= TEST_SEEDS.start for _, w in seeds["cnn"])  # never a recording's seed
    rows = [r for r in s["rows"] if r["system"] == "fumebot"]
    assert [r["figure"].split(":")[0] for r in rows] == ["cnn", "pilot", "cnn", "pilot"]
    assert set(rows[0]["baselines"]) == {"operator", "always W"}
    assert set(rows[2]["baselines"]) == {"repeat the previous key", "always W"}
    for figure in [c["pilots"], *c["maps"]]:
        _image(figure)
    md = (out / "summary.md").read_text()
    assert "## 8. FumeBot CNN" in md and "`visavoid train-pilot`" in md
    for text in (c["pilots"], c["results"], f"{100 * second['test_accuracy']:.1f} %"):
        assert text in md, text


def test_quick_shrinks_only_the_options_left_at_their_defaults():
    cfg = demo._apply_quick(demo.Config(quick=True, trials=3))
    assert cfg.trials == 3 and cfg.train_samples == demo.QUICK["train_samples"]
    assert cfg.video_seconds == demo.QUICK["video_seconds"]
    assert demo._apply_quick(demo.Config()) == demo.Config()


def test_demo_rejects_bad_sizes_and_an_existing_demo(tmp_path, capsys):
    with pytest.raises(ValueError, match=r"--trials must be at least 1\. Got 0"):
        demo.run(demo.Config(out=tmp_path, trials=0))
    with pytest.raises(ValueError, match="--video-seconds must be above 0 s"):
        demo.run(demo.Config(out=tmp_path, video_seconds=0.0))
    with pytest.raises(ValueError, match=r"--cnn-episodes must be at least 3 \(whole drives"):
        demo.run(demo.Config(out=tmp_path, cnn_episodes=1))
    (tmp_path / "models").mkdir()
    with pytest.raises(FileExistsError, match=r"models already exists; pass another --out"):
        demo.run(demo.Config(out=tmp_path))
    assert main(["demo", "--out", str(tmp_path), "--quick"]) == 2
    assert "already exists" in capsys.readouterr().err
