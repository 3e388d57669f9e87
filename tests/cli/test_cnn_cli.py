"""The FumeBot pipeline on the command line: collect-keys, train cnn, evaluate --policy cnn."""

from __future__ import annotations

import json

import numpy as np
import pytest
from tests.cli.helpers import CNN_EPISODE_FRAMES as EPISODE
from tests.cli.helpers import key_test_samples

from visavoid.cli import collect_keys, evaluate, main, train


def _train_cnn(data, out, **options):
    """One epoch of `visavoid train cnn`: of the three episodes one trains, one validates,
    one tests."""
    return train.run(
        train.Config(model="cnn", data=data, out=out, epochs=1, test_fraction=0.34, **options)
    )


@pytest.mark.slow
def test_collect_train_and_evaluate_a_cnn(tiny_demo, tmp_path, capsys):
    """From the demo's key-driving data (the operator's drives, made once a session)."""
    data = tiny_demo[0] / "pilot" / "data" / "operator"
    summary = json.loads((data / "collect.json").read_text())
    assert summary["episodes"] == 3 and summary["frames"] == 3 * EPISODE
    assert sum(summary["keys"]) == summary["frames"]
    with pytest.raises(FileExistsError):
        collect_keys.run(collect_keys.Config(out=data, episodes=1, progress=False))

    model = tmp_path / "models" / "cnn"
    report = train.run(
        train.Config(model="cnn", data=data, out=model, epochs=2, test_fraction=0.34)
    )
    # one drive each: training, validation (which chose the epoch kept), test
    assert report["test_frames"] == report["val_frames"] == report["train_frames"] == EPISODE
    val = [h["val_accuracy"] for h in report["history"]]
    assert report["chosen_epoch"] == 1 + int(np.argmax(val))  # the first of the best
    before, after = report["class_counts"]["before"], report["class_counts"]["after"]
    present = [a for a, b in zip(after, before, strict=True) if b]
    assert set(present) == {min(b for b in before if b)}  # cut to the smallest class there
    assert len(report["history"]) == 2
    # the report's accuracy is that of the saved network on the episodes it held out
    net, test = key_test_samples(model, data)
    assert report["test_accuracy"] == pytest.approx(net.accuracy(test), abs=1e-4)
    confusion = np.array(report["confusion"])
    assert report["test_accuracy"] == pytest.approx(np.trace(confusion) / confusion.sum(), 1e-3)
    assert "test_accuracy_int8" in report
    assert abs(report["test_accuracy_int8"] - report["test_accuracy"]) <= 0.05
    if "test_accuracy_onnx_int8" in report:  # the onnx extra is installed
        assert abs(report["test_accuracy_onnx_int8"] - report["test_accuracy"]) <= 0.05
    assert np.sum(report["confusion"]) == EPISODE
    share, near = report["test_share_near_switches"], report["test_accuracy_near_switches"]
    away = report["test_accuracy_away_from_switches"]
    assert 0 < share < 1  # the operator switched keys in the test drives
    assert share * near + (1 - share) * away == pytest.approx(report["test_accuracy"], abs=1e-3)
    assert (tmp_path / "models" / "cnn.accuracy.png").is_file()
    paper = train.run(
        train.Config(
            model="cnn",
            data=data,
            out=tmp_path / "models" / "paper",
            epochs=1,
            split="frames",
            test_frames=30,
        )
    )
    assert paper["split"] == "frames" and paper["test_frames"] == 30
    # the paper's split: the whole set balanced first, then 30 frames held out
    whole = np.add(paper["class_counts"]["before"], paper["test_counts"])
    assert whole[0] == whole[1] == whole[2] and whole.sum() == paper["train_frames"] + 30
    with pytest.raises(ValueError, match="--test-frames"):
        train.run(
            train.Config(
                model="cnn", data=data, out=tmp_path / "x", split="frames", test_frames=10_000
            )
        )

    # action memory: a frame stack and the previous key; the reference is repeating it
    action = _train_cnn(
        data,
        tmp_path / "models" / "action",
        memory="stack",
        stack_offsets="0,1,3",
        prev_key=True,
        key_noise=0.3,
    )
    assert action["prev_key"] and 0 <= action["test_accuracy_repeat_previous_key"] <= 1
    back = json.loads((tmp_path / "models" / "action.json").read_text())["params"]
    assert back["stack_offsets"] == [0, 1, 3] and back["prev_key"] and back["key_noise"] == 0.3

    # a run stopped after 2 epochs goes on to 3 with --resume, on the same data only
    longer = train.run(
        train.Config(model="cnn", data=data, out=model, epochs=3, test_fraction=0.34, resume=True)
    )
    assert longer["history"][:2] == report["history"] and len(longer["history"]) == 3
    with pytest.raises(ValueError, match="other data"):
        train.run(
            train.Config(model="cnn", data=data, out=model, epochs=4, val_fraction=0.0, resume=True)
        )

    # a memory model with the side clearance and ray range heads, their targets from the
    # recorded poses (the rays with a column map of their own), trained on
    # mirrored samples too, with a moving average of its weights
    side = _train_cnn(
        data,
        tmp_path / "models" / "side",
        memory="stack",
        stack_offsets="0,10",
        side_weight=2.0,
        ray_weight=1.0,
        ray_columns=True,
        mirror=True,
        average=0.99,
    )
    assert all("val_accuracy_raw" in h for h in side["history"])
    assert side["test_frames"] == EPISODE
    # each head's held-out error beside its best constant's (the median's), recomputed from
    # the saved network and the held-out episodes' targets
    back, test = key_test_samples(tmp_path / "models" / "side", data, side=True, rays=True)
    idx = np.arange(len(test))
    for head, estimate, target in (
        ("side", back.side(test, idx), test.side),
        ("rays", back.rays(test, idx), test.rays),
    ):
        mae = np.abs(estimate - target).mean()
        constant = np.abs(target - np.median(target, axis=0)).mean()
        assert side[f"test_{head}_mae"] == pytest.approx(mae, abs=1e-4), head
        assert side[f"test_{head}_mae_constant"] == pytest.approx(constant, abs=1e-4), head
    assert back.side_weight == 2.0 and back.ray_weight == 1.0 and back.mirror
    assert back.average == 0.99 and back.ray_columns

    # DAgger: the network drives, the operator labels; the next model trains on both. The
    # round is driven by the ray-memory pilot with its options, which are checked before
    # any driving and recorded with the episodes
    from visavoid.data import Dataset

    dagger = tmp_path / "keys-dagger"
    ray_driver = dict(
        courses="gate:standing",
        episodes=1,
        seconds=4.0,
        raw_size="64x48",
        workers=1,
        driver=tmp_path / "models" / "side",
        progress=False,
    )
    with pytest.raises(TypeError, match=r"no option `guard\.veto`\. Did you mean: `guard\.veto_m`"):
        collect_keys.run(
            collect_keys.Config(
                out=tmp_path / "r0", driver_options={"driver.guard.veto": "0.2"}, **ray_driver
            )
        )
    ray_memory = {"driver.memory.hold_s": "3", "driver.guard.veto_m": "0.2"}
    collect_keys.run(collect_keys.Config(out=dagger, driver_options=ray_memory, **ray_driver))
    with Dataset(dagger).episode(0) as ep:
        assert ep.attrs["driver"] == str(tmp_path / "models" / "side")
        assert json.loads(ep.attrs["driver_options"]) == {
            "memory.hold_s": 3,
            "guard.veto_m": 0.2,
            "threshold": 0.0,
        }
        driven, labels = ep["extra/driven"][:], ep["extra/key"][:]
    assert (driven != labels).any()  # the network's keys are executed, the operator's stored
    both = train.run(
        train.Config(
            model="cnn",
            data=data,
            extra=str(dagger),
            out=tmp_path / "b",
            epochs=1,
            test_fraction=0.34,
        )
    )
    assert both["train_frames"] == EPISODE + len(labels)
    assert both["test_frames"] == EPISODE  # the test set stays the operator's own episodes
    with pytest.raises(ValueError, match="cannot spare one for validation"):
        _train_cnn(data, tmp_path / "c", extra=str(dagger), extra_val=True)

    # --extra-val: a round's drives validate too (the demo's round: 3 drives, 1 held out)
    round1 = tiny_demo[0] / "pilot" / "data" / "round1"
    held = _train_cnn(data, tmp_path / "h", extra=str(round1), extra_val=True)
    meta = json.loads((tmp_path / "h.json").read_text())["meta"]
    assert list(meta["extra_val_episodes"]) == [str(round1)]
    (out_eps,) = meta["extra_val_episodes"].values()
    frames = {e.index: e.n_frames for e in Dataset(round1).episodes}
    assert len(frames) == 3 and len(out_eps) == 1
    assert held["val_frames"] == EPISODE + frames[out_eps[0]]  # the operator's and the round's
    assert held["train_frames"] == EPISODE + sum(frames.values()) - frames[out_eps[0]]

    # --goal: the network also reads where the goal lies (from the recorded poses)
    from visavoid.fumebot.cnn import CNNPilot

    goal = _train_cnn(data, tmp_path / "g", goal=True, memory="stack", stack_offsets="0,1")
    assert goal["goal"] and CNNPilot.load(tmp_path / "g").in_channels == 2 + 4
    assert held["test_frames"] == EPISODE

    out = tmp_path / "eval"
    table = evaluate.run(
        evaluate.Config(
            policies=f"cnn,mem={tmp_path / 'models' / 'side'},course-operator",
            model=model,
            overrides={"mem.memory.hold_s": "3", "mem.guard.veto_m": "0.2"},
            tests="gate,wall90",
            trials=1,
            seconds=4.0,
            workers=1,
            out=out,
            progress=False,
        )
    )
    assert set(table) == {"cnn", "mem", "course-operator"}
    assert table["cnn"]["all"]["trials"] == 2
    results = json.loads((out / "results.json").read_text())
    assert len(results["trials"]) == 6
    assert (out / "paths_gate.png").is_file() and (out / "courses.md").is_file()
    assert (out / "pilots.png").stat().st_size > 5000  # every pilot side by side
    assert "| gate |" in capsys.readouterr().out


def test_bad_arguments_name_the_problem(tmp_path, capsys):
    assert main(["collect-keys", "--out", str(tmp_path / "k"), "--courses", "office"]) == 2
    assert "not a FumeBot course" in capsys.readouterr().err
    assert main(["collect-keys", "--out", str(tmp_path / "k"), "--raw-size", "big"]) == 2
    assert "WIDTHxHEIGHT" in capsys.readouterr().err
    for flags, message in (
        (["--drivers.threshold", "1"], "unrecognized argument --drivers.threshold"),
        (["--driver.threshold", "0.5"], "the threshold is --driver-threshold"),
        (["--driver.memory.hold_s"], "--driver.memory.hold_s needs a value"),
        (["--bogus"], "unrecognized argument '--bogus'"),
    ):
        args = ["collect-keys", "--out", str(tmp_path / "k"), *flags]
        assert main([*args, "--driver", str(tmp_path / "m")]) == 2
        assert message in capsys.readouterr().err
    args = ["collect-keys", "--out", str(tmp_path / "k"), "--driver.guard.veto_m", "0.2"]
    assert main(args) == 2
    assert "it needs --driver" in capsys.readouterr().err
    assert main(["evaluate", "--policy", "cnn", "--tests", "gate"]) == 2
    assert "needs a trained model" in capsys.readouterr().err
    assert main(["evaluate", "--policy", "course-operator", "--tests", "gates"]) == 2
    assert "gate" in capsys.readouterr().err
    assert main(["train", "cnn", "--data", str(tmp_path / "nothing")]) == 2
    assert "nothing" in capsys.readouterr().err
    assert main(["train", "cnn", "--memory", "stack", "--stack-offsets", "0,one"]) == 2
    assert "--stack-offsets takes frame counts" in capsys.readouterr().err
    assert main(["train", "cnn", "--memory", "recurrent", "--prev-key"]) == 2
    assert "prev_key works with memory none, concat or stack" in capsys.readouterr().err


def test_course_table_gives_how_long_the_unseen_hits_had_been_out_of_view():
    row = {"completed": 0.5, "collisions": 3, "unseen_collisions": 2, "switch_rate_hz": 1.0}
    table = {
        "stack": {"all": {**row, "unseen_for_median_s": 1.5}},
        "operator": {"all": {**row, "unseen_collisions": 0, "unseen_for_median_s": None}},
    }
    text = evaluate.courses_markdown(table)
    assert "2 unseen, out of view 1.5 s" in text
    assert "0 unseen)" in text  # nothing to say without out-of-view hits


def test_course_tests_check_a_model_before_any_trial(tmp_path, capsys, monkeypatch):
    """The operator first and a missing model second: refused before the operator drives."""
    import visavoid.evaluation.course_trials as course_trials

    ran = []
    monkeypatch.setattr(course_trials, "run_course_trials", lambda specs, **kw: ran.append(1))
    args = ["evaluate", "--policies", "course-operator,cnn", "--tests", "gate",
            "--model", str(tmp_path / "nomodel"), "--out", str(tmp_path / "e")]  # fmt: skip
    assert main(args) == 2
    assert "nomodel.json not found" in capsys.readouterr().err
    assert not ran
