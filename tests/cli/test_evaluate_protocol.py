"""`visavoid evaluate` under the benchmark's protocol: ground success against the VFF
expert, the hover trials' baselines, and a warning in the reserved test seeds."""

from __future__ import annotations

import json

from visavoid.cli import evaluate, main


def test_ground_trials_report_success_beside_collision_free(tmp_path, capsys):
    out = tmp_path / "ground"
    assert main([
        "evaluate", "--policies", "standstill,vff", "--world", "office", "--world-seed",
        "50000", "--trials", "1", "--seconds", "4", "--workers", "1", "--no-progress",
        "--maps", "0", "--out", str(out),
    ]) == 0  # fmt: skip
    printed = capsys.readouterr().out
    assert "half the VFF expert's distance" in printed
    summary = json.loads((out / "results.json").read_text())["summary"]
    assert summary["standstill"]["collision_free"] == 1.0
    assert summary["standstill"]["success"]["k"] == 0
    assert summary["vff"]["success"]["k"] == 1
    # the expert is one of the policies here: its own trial is the reference, not a rerun
    assert summary["vff"]["mean_reference_distance_m"] > 0.5

    out = tmp_path / "plain"
    assert main([
        "evaluate", "--policies", "standstill", "--world", "office", "--world-seed", "50000",
        "--trials", "1", "--seconds", "2", "--workers", "1", "--no-progress", "--maps", "0",
        "--no-reference", "--out", str(out),
    ]) == 0  # fmt: skip
    assert (
        json.loads((out / "results.json").read_text())["summary"]["standstill"]["success"] is None
    )


def test_hover_baselines_fly_without_a_model_and_reserved_seeds_are_warned_of(tmp_path, capsys):
    out = tmp_path / "hover"
    assert main([
        "evaluate", "--policies", "blind,truth", "--classes", "pole", "--trials", "1",
        "--placement", "random", "--flank", "--world-seed", "50000", "--workers", "1",
        "--no-progress", "--out", str(out),
    ]) == 0  # fmt: skip
    assert "reserved" not in capsys.readouterr().err
    evaluate._warn_reserved({90_001, 50_000})  # no development run should go there
    assert "world seeds 90001-90001 are in the benchmark's reserved" in capsys.readouterr().err
    results = json.loads((out / "results.json").read_text())
    assert set(results["table_two"]) == {"blind", "truth"}
    assert results["trials"][0]["placement"] == "random"
    assert results["table_two"]["truth"]["total"]["passed"] == 1.0  # the oracle passes it
    assert main(["evaluate", "--policies", "blind,cnn", "--task", "hover", "--out",
                 str(tmp_path / "x")]) == 2  # fmt: skip
    assert "not a trial kind of cnn" in capsys.readouterr().err
