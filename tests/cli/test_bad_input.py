"""Careless and hostile input on the command line: one-line errors, absurd values refused,
models never overwritten by accident, failed collections rerunnable (issue 27, items 6, 9)."""

from __future__ import annotations

import hashlib

import pytest

from visavoid.cli import collect, collect_keys, main, train
from visavoid.data import Dataset, Recorder
from visavoid.fumebot.driving import fumebot_config, key_meta


def _error(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err and len(err.splitlines()) == 1, err
    return err


ABSURD = {
    "evaluate-seconds-inf": (["evaluate", "--seconds", "inf"],
                             "--seconds must be above 0 s and at most 3600 s per trial"),
    "evaluate-seconds-1e9": (["evaluate", "--seconds", "1e9"],
                             "at most 3600 s per trial. Got 1000000000.0"),
    "evaluate-seconds-nan": (["evaluate", "--seconds", "nan"], "--seconds must be above 0 s"),
    "collect-seconds-inf": (["collect", "--seconds", "inf"], "at most 3600 s per episode. Got inf"),
    "collect-keys-seconds-neg": (["collect-keys", "--seconds", "-1"],
                                 "--seconds must be above 0 s"),
    "evaluate-workers-huge": (["evaluate", "--workers", "100000"],
                              r"--workers must be a whole number in 1\.\.64"),
    "collect-workers-0": (["collect", "--workers", "0"],
                          r"--workers must be a whole number in 1\.\.64"),
    "collect-keys-workers-huge": (["collect-keys", "--workers", "5000"],
                                  r"in 1\.\.64 \(worker processes\)"),
    "evaluate-unknown-option": (["evaluate", "--policy", "vff", "--vff.gian", "2"],
                                "The vff policy has no option `gian`. Did you mean: `gain`"),
}  # fmt: skip


@pytest.mark.parametrize(("argv", "match"), ABSURD.values(), ids=ABSURD)
def test_absurd_values_are_refused_in_one_line(tmp_path, capsys, argv, match):
    assert main([*argv, "--out", str(tmp_path / "out")]) == 2
    err = _error(capsys)
    assert pytest.importorskip("re").search(match, err), err
    assert not (tmp_path / "out").exists()  # refused before anything was written


def test_evaluate_into_a_file_is_refused_before_any_trial(tmp_path, capsys):
    out = tmp_path / "results"
    out.write_text("mine")
    assert main(["evaluate", "--trials", "1", "--no-progress", "--out", str(out)]) == 2
    assert "is a file, not a folder" in _error(capsys)
    assert out.read_text() == "mine"


def test_drive_into_a_file_is_refused_in_one_line(tmp_path, capsys):
    out = tmp_path / "data"
    out.write_text("mine")
    assert (
        main(["drive", "--episodes", "1", "--steps", "2", "--no-progress", "--out", str(out)]) == 2
    )
    assert "is a file, not a folder" in _error(capsys)
    assert out.read_text() == "mine"


def test_analyze_into_a_file_is_refused_in_one_line(tmp_path, capsys):
    out = tmp_path / "analysis"
    out.write_text("mine")
    assert main(["analyze", "courses", "--runs", "a=b", "--out", str(out)]) == 2
    assert "is a file, not a folder" in _error(capsys)


@pytest.mark.parametrize("kind", ["nnoa", "mrf", "cnn"])
def test_train_refuses_an_existing_model_without_overwrite(tmp_path, capsys, kind):
    out = tmp_path / "models" / kind
    out.parent.mkdir()
    old = out.with_name(f"{kind}.json")
    old.write_text("{}")  # any model at OUT: refused before any data is read
    assert main(["train", kind, "--data", str(tmp_path / "none"), "--out", str(out)]) == 2
    err = _error(capsys)
    assert f"{old} already exists; pass --overwrite to replace the model" in err
    assert old.read_text() == "{}"


def _collect(root, episodes=3):
    return collect_keys.run(
        collect_keys.Config(
            out=root,
            courses="gate:standing",
            episodes=episodes,
            seconds=1.0,
            raw_size="64x48",
            workers=1,
            progress=False,
        )
    )


def _digest(*paths) -> str:
    return hashlib.sha256(b"".join(p.read_bytes() for p in paths)).hexdigest()


def test_an_interrupted_cnn_run_keeps_the_old_model_and_resumes(tmp_path, monkeypatch):
    from visavoid.fumebot.cnn import CNNPilot

    data = _collect(tmp_path / "keys") and tmp_path / "keys"
    out = tmp_path / "models" / "cnn"
    options = dict(model="cnn", data=data, out=out, test_fraction=0.34, seed=0)
    train.run(train.Config(epochs=1, **options))
    files = (out.with_name("cnn.json"), out.with_name("cnn.npz"))
    before = _digest(*files)
    with pytest.raises(FileExistsError, match="pass --overwrite"):
        train.run(train.Config(epochs=2, **options))

    real = CNNPilot.save_training_state

    def killed_after_epoch_1(self, path):
        real(self, path)
        raise KeyboardInterrupt  # the run is stopped after its first epoch is saved

    monkeypatch.setattr(CNNPilot, "save_training_state", killed_after_epoch_1)
    with pytest.raises(KeyboardInterrupt):
        train.run(train.Config(epochs=2, overwrite=True, **options))
    assert _digest(*files) == before  # the old model is whole and untouched
    assert out.with_name("cnn.partial.json").is_file()  # epoch 1 of the new run
    monkeypatch.setattr(CNNPilot, "save_training_state", real)
    with pytest.raises(FileExistsError, match="pass --overwrite"):
        train.run(train.Config(epochs=2, **options))
    report = train.run(train.Config(epochs=2, resume=True, **options))
    assert len(report["history"]) == 2 and _digest(*files) != before
    assert not out.with_name("cnn.partial.json").exists()
    CNNPilot.load(out)


def test_a_failed_collection_folder_is_reused(tmp_path, capsys):
    root = tmp_path / "keys"
    # what a collection that failed before its first episode leaves: meta.json, a .partial
    Recorder(root, key_meta(fumebot_config(20.0, (64, 48)))).close()
    (root / "episode_000000.h5.partial").write_bytes(b"killed while recording")
    assert (root / "meta.json").is_file() and (root / "episode_000000.h5.partial").is_file()
    summary = _collect(root, episodes=1)
    assert "holds no finished episode (a collection that failed); reusing it" in (
        capsys.readouterr().out
    )
    assert summary["episodes"] == 1 and Dataset(root).episode_ids == [0]
    assert not Dataset(root).dropped
    with pytest.raises(FileExistsError, match="already exists and holds a finished collection"):
        _collect(root, episodes=1)
    (root / "collect.json").unlink()  # finished episodes, but the run did not finish
    with pytest.raises(FileExistsError, match=r"holds 1 finished episode\(s\) of a collection"):
        _collect(root, episodes=1)


def _episodes(root) -> dict:
    out = {}
    for ep in Dataset(root):
        out[(ep.attrs["world_seed"], ep.attrs["seed"])] = ep["extra/key"][:].tolist()
    return out


def test_a_stopped_collection_resumes_to_what_an_unbroken_run_records(tmp_path, monkeypatch):
    import visavoid.fumebot.driving as key_driving

    whole = _collect(tmp_path / "whole")
    real, calls = key_driving.write_key_episode, []

    def dies_on_the_second(rec, spec, frames):
        calls.append(spec)
        if len(calls) == 2:
            raise RuntimeError("worker died")
        return real(rec, spec, frames)

    monkeypatch.setattr(key_driving, "write_key_episode", dies_on_the_second)
    root = tmp_path / "stopped"
    with pytest.raises(RuntimeError, match="worker died"):
        _collect(root)
    monkeypatch.setattr(key_driving, "write_key_episode", real)
    assert [e.index for e in Dataset(root).episodes] == [0]
    assert not (root / "collect.json").exists()
    with pytest.raises(FileExistsError, match=r"holds 1 finished episode.*pass --resume to go on"):
        _collect(root)
    with pytest.raises(ValueError, match=r"ran with other options: --episodes 3 \(now 4\)"):
        collect_keys.run(
            collect_keys.Config(
                out=root, courses="gate:standing", episodes=4, seconds=1.0, raw_size="64x48",
                workers=1, progress=False, resume=True,
            )
        )  # fmt: skip
    resumed = collect_keys.run(
        collect_keys.Config(
            out=root, courses="gate:standing", episodes=3, seconds=1.0, raw_size="64x48",
            workers=1, progress=False, resume=True,
        )
    )  # fmt: skip
    keep = ("episodes", "frames", "keys", "outcomes", "key_switch_hz_mean")
    assert {k: resumed[k] for k in keep} == {k: whole[k] for k in keep}
    assert _episodes(root) == _episodes(tmp_path / "whole")
    with pytest.raises(ValueError, match="holds a finished collection; nothing to resume"):
        collect_keys.run(collect_keys.Config(out=root, resume=True, progress=False))


def _flow_arrays(root) -> list:
    return [ep["extra/flow"][:].tobytes() for ep in Dataset(root)]


def test_a_stopped_flow_collection_is_kept_unless_overwrite_and_reruns_the_same(tmp_path):
    def run(out, **kw):
        options = dict(train_samples=8, test_samples=0, seconds=3.0, backend="dis", workers=1)
        return collect.run(collect.Config(out=out, progress=False, **options, **kw))

    fresh = tmp_path / "fresh"
    run(fresh)
    stopped = tmp_path / "stopped"
    run(stopped)
    (stopped / "collect.json").unlink()  # finished episodes, but the run did not finish
    (stopped / "train" / "notes.txt").write_text("mine")
    with pytest.raises(FileExistsError, match="other files"):
        run(stopped, overwrite=True)  # files a collection does not write are never removed
    (stopped / "train" / "notes.txt").unlink()
    with pytest.raises(FileExistsError, match=r"finished episode\(s\).*--overwrite"):
        run(stopped)
    assert Dataset(stopped / "train").episode_ids  # nothing was removed
    run(stopped, overwrite=True)
    assert (stopped / "collect.json").is_file()
    assert _flow_arrays(stopped / "train") == _flow_arrays(fresh / "train")
    with pytest.raises(FileExistsError, match="holds a finished collection"):
        run(fresh)
    run(fresh, overwrite=True)  # asked: a finished collection is replaced too
    assert _flow_arrays(fresh / "train") == _flow_arrays(stopped / "train")


@pytest.mark.parametrize(
    ("policy", "options", "message"),
    [
        ("vff", {"escape_turn_deg": 500}, "escape_turn_deg"),
        ("vff", {"failsafe": "yes"}, "must be a bool"),
    ],
    ids=["vff-range", "vff-type"],
)
def test_a_bad_policy_option_value_is_one_line_before_any_trial(policy, options, message, capsys):
    import json

    flags = [arg for k, v in options.items() for arg in (f"--{policy}.{k}", json.dumps(v))]
    argv = ["evaluate", "--policies", policy, *flags,
            "--trials", "1", "--seconds", "1", "--out", "unused"]  # fmt: skip
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("visavoid evaluate: error:") and message in err[0]
