"""`visavoid train mrf` and `visavoid evaluate --policy mrf`, through `main`."""

from __future__ import annotations

import json

import numpy as np
import pytest
from tests.cli.helpers import MRF_ARGS, recall_of

from visavoid.cli import main
from visavoid.mrf.region_mrf import RegionMRF


@pytest.mark.slow
def test_train_mrf_then_evaluate_the_aerial_trials(mrf_pole_fence, tmp_path, capsys):
    out, report, printed = mrf_pole_fence
    assert report["train_images"] + report["val_images"] + report["test_images"] == 16
    assert {"local only", "full MRF (bp)"} <= set(report["table"])
    local, full = report["table"]["local only"], report["table"]["full MRF (bp)"]
    for key in ("pole", "fence", "any"):
        # both rows score the same held-out pixels, and each recall is of its own counts
        assert local[key]["tp"] + local[key]["fn"] == full[key]["tp"] + full[key]["fn"] > 0
        for row in (local, full):
            assert row[key]["recall"] == pytest.approx(recall_of(row[key])), key
    for row in (local, full):  # both classes show in the test images: their mean
        mean = (row["pole"]["recall"] + row["fence"]["recall"]) / 2
        assert row["average"]["recall"] == pytest.approx(mean)
    assert report["max_nonzero"] <= 20
    curve = report["cell_pr"]["full MRF (bp)"]
    assert np.all(np.diff(curve["recall"]) <= 1e-12)  # recall never rises with the threshold
    model = RegionMRF.load(out)
    assert model.classes_ == ("pole", "fence")
    assert "full MRF (bp)" in printed

    ev = tmp_path / "eval"
    assert main([
        "evaluate", "--policy", "mrf", "--model", str(out), "--classes", "pole,fence",
        "--trials", "2", "--workers", "1", "--no-progress", "--maps", "1", "--out", str(ev),
    ]) == 0  # fmt: skip
    printed = capsys.readouterr().out
    results = json.loads((ev / "results.json").read_text())
    trials = results["trials"]
    assert [t["class"] for t in trials] == ["pole", "pole", "fence", "fence"]
    total = results["table_two"]["mrf"]["total"]
    assert total["trials"] == 4
    assert total["overall"] == pytest.approx(np.mean([t["success"] for t in trials]))
    assert (ev / "trials.png").stat().st_size > 5_000 and (ev / "table_two.md").is_file()
    assert "| mrf | total | 4 |" in printed


def test_a_prior_for_obstacles_is_reported_beside_the_local_labels_at_it(tmp_path):
    out = tmp_path / "mrf"
    assert main([*MRF_ARGS, "--prior-log-odds", "1.5", "--out", str(out)]) == 0
    report = json.loads((tmp_path / "mrf.report.json").read_text())
    table = report["table"]
    assert set(table) == {"chance", "local only", "local only, prior 1.5", "full MRF (bp)"}
    assert report["prior_log_odds"] == 1.5 and RegionMRF.load(out).prior_log_odds == 1.5
    # a prior for obstacles can only add cells to the local labels: recall never falls
    assert table["local only, prior 1.5"]["any"]["recall"] >= table["local only"]["any"]["recall"]
    assert table["full MRF (bp)"]["any"]["recall"] >= table["local only"]["any"]["recall"] - 0.02


def test_train_and_evaluate_name_their_bad_inputs(tmp_path, capsys):
    missing = tmp_path / "nowhere"
    assert main(["train", "mrf", "--labelled", str(missing), "--out", str(tmp_path / "m")]) == 2
    assert "is not a folder" in capsys.readouterr().err
    assert main(["train", "mrf", "--images", "3"]) == 2
    assert "--images must be at least 10" in capsys.readouterr().err
    assert main(["evaluate", "--policy", "mrf", "--no-progress"]) == 2
    assert "needs a trained region model" in capsys.readouterr().err
    bad = ["evaluate", "--policy", "mrf", "--model", "m", "--classes", "car"]
    assert main(bad) == 2
    assert "--classes takes classes of" in capsys.readouterr().err
    assert main(["evaluate", "--policies", "mrf,vff", "--model", "m"]) == 2
    assert "mixes policies of different trial kinds: mrf (hover/sequence), vff (ground/course)" in (
        capsys.readouterr().err
    )
    assert main(["evaluate", "--policy", "mrf", "--model", str(missing), "--trials", "1",
                 "--workers", "1", "--no-progress", "--out", str(tmp_path / "e")]) == 2  # fmt: skip
    assert "nowhere" in capsys.readouterr().err


def test_the_sequence_course_flies_fence_then_pole(mrf_pole_fence, tmp_path, capsys):
    out = mrf_pole_fence[0]
    ev = tmp_path / "seq"
    assert main([
        "evaluate", "--policy", "mrf", "--model", str(out), "--task", "sequence", "--trials", "2",
        "--no-progress", "--out", str(ev),
    ]) == 0  # fmt: skip
    results = json.loads((ev / "results.json").read_text())
    table = results["sequence"]
    assert set(table) == {"mrf", "truth", "forward"} and table["mrf"]["flights"] == 2
    assert table["truth"]["reached"] == 2  # over the fence, round the pole, to the goal
    assert table["forward"]["collided"] == 2  # straight into the fence
    truth = [f for f in results["flights"] if f["label"] == "truth"]
    assert all(f["chosen"][0] == "up" for f in truth)
    assert all(max(p[2] for p in f["path"]) > 4.0 for f in truth)  # it climbed over
    assert (ev / "sequence.png").stat().st_size > 10_000
    assert "| truth | 2 | 2 (100 %)" in capsys.readouterr().out
    assert main(["evaluate", "--policy", "vff", "--task", "sequence", "--out", str(ev)]) == 2
    assert "--task sequence: not a trial kind of vff (ground/course)" in capsys.readouterr().err
    assert main(["evaluate", "--policies", "vff,mrf", "--model", str(out), "--out", str(ev)]) == 2
    assert "mixes policies of different trial kinds" in capsys.readouterr().err
