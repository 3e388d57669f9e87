"""The command line, through each command's `run(cfg)` and through `main`."""

from __future__ import annotations

import json

import numpy as np
import pytest

from visavoid.cli import drive, main, view, worlds
from visavoid.data import Dataset
from visavoid.errors import ConfigError, InputNotFoundError, OutputExistsError, UnknownNameError
from visavoid.sim.worlds import registry


def _png_size(path):
    import cv2

    img = cv2.imread(str(path))
    assert img is not None, f"{path} is not a readable image"
    return img


def test_worlds_lists_every_world_with_a_description(capsys):
    names = worlds.run(worlds.Config())
    out = capsys.readouterr().out.splitlines()
    assert names == list(registry()) and len(out) == len(names)
    for line, name in zip(out, names, strict=True):
        assert line.startswith(name) and registry()[name].description in line
    assert worlds.run(worlds.Config(kind="outdoor")) == [
        "trees",
        "poles",
        "fences",
        "buildings",
        "mixed",
        "sequence",
    ]


@pytest.mark.parametrize(
    ("world", "robot", "variant"),
    [("office", "pioneer", None), ("gate", "fumebot", "lying"), ("trees", "aerial", None)],
)
def test_view_writes_map_and_camera_views(tmp_path, world, robot, variant):
    out = view.run(
        view.Config(world=world, world_seed=2, out=tmp_path / "v.png", robot=robot, variant=variant)
    )
    img = _png_size(out)
    assert img.shape[1] > 1000 and img.std() > 20


def test_view_rejects_bad_arguments(tmp_path):
    with pytest.raises(ValueError, match=r"\.png"):
        view.run(view.Config(out=tmp_path / "v.jpg"))
    with pytest.raises(ValueError, match="has no variants"):
        view.run(view.Config(world="office", variant="a", out=tmp_path / "v.png"))


def test_drive_records_a_readable_dataset(tmp_path):
    cfg = drive.Config(out=tmp_path / "ds", world="corridor", episodes=2, steps=25, progress=False)
    summary = drive.run(cfg)
    ds = Dataset(tmp_path / "ds")
    assert len(ds) == 2 and summary.frames == 50 == sum(e.n_frames for e in ds.episodes)
    assert ds.meta.robot == "pioneer" and set(ds.meta.cameras) == {"left", "right"}
    with ds.episode(ds.episodes[1].index) as ep:
        frame = ep.frame(10)
        assert frame["images/left"].shape == (96, 128, 3)
        executed, expert = frame["action_executed"], frame["action_expert"]
        np.testing.assert_allclose(executed, expert, atol=1e-6)  # within the robot's limits
        assert ep.attrs["world"] == "corridor" and ep.attrs["episode_seed"] == 1
    # the same config again appends two more episodes, numbered after the first two
    drive.run(cfg)
    assert [e.index for e in Dataset(tmp_path / "ds").episodes] == [0, 1, 2, 3]


def test_main_reports_errors_without_a_traceback(capsys, tmp_path):
    assert main(["view", "office", "--out", str(tmp_path / "x.txt")]) == 2
    assert "error: --out must name a .png file" in capsys.readouterr().err
    assert main(["drive", "--episodes", "0", "--out", str(tmp_path / "d")]) == 2
    assert "--episodes must be at least 1" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["view", "coridor"])
    assert "invalid choice: 'coridor'" in capsys.readouterr().err


@pytest.mark.parametrize(
    "bug", [ValueError("internal"), KeyError("internal"), FileNotFoundError("internal")]
)
def test_an_internal_error_keeps_its_traceback(monkeypatch, capsys, bug):
    """A bug (a builtin error, even one that a user error would subclass) is not passed off
    as a user's mistake: it propagates out of `main` with its traceback."""

    def broken(cfg):
        raise bug

    monkeypatch.setattr(worlds, "run", broken)
    with pytest.raises(type(bug), match="internal"):
        main(["worlds"])
    assert "error:" not in capsys.readouterr().err


@pytest.mark.parametrize(
    "error",
    [
        ConfigError("--thing must be at least 1. Got 0."),
        UnknownNameError("World `coridor` doesn't exist."),
        OutputExistsError("out already exists; pass another --out."),
        InputNotFoundError("--model m.json not found."),
    ],
    ids=lambda e: type(e).__name__,
)
def test_a_user_error_is_one_line_and_exit_status_2(monkeypatch, capsys, error):
    def refuse(cfg):
        raise error

    monkeypatch.setattr(worlds, "run", refuse)
    assert main(["worlds"]) == 2
    err = capsys.readouterr().err
    assert err == f"visavoid worlds: error: {error.args[0]}\n"  # one line, no traceback


def test_an_os_error_on_a_user_path_is_one_line(monkeypatch, capsys, tmp_path):
    missing = tmp_path / "nowhere.json"
    monkeypatch.setattr(worlds, "run", lambda cfg: missing.read_text())
    assert main(["worlds"]) == 2
    assert capsys.readouterr().err == (
        f"visavoid worlds: error: No such file or directory: {missing}\n"
    )


def test_evaluate_runs_every_policy_from_the_same_starts(tmp_path, capsys):
    from visavoid.cli import evaluate

    cfg = evaluate.Config(
        policies="scripted,constant",
        world="corridor",
        trials=2,
        seconds=4.0,
        workers=1,
        maps=1,
        out=tmp_path,
        progress=False,
        starts_per_world=2,
    )
    table = evaluate.run(cfg)
    assert set(table) == {"scripted", "constant"}
    saved = json.loads((tmp_path / "results.json").read_text())
    starts = {}
    for trial in saved["trials"]:
        starts.setdefault(trial["policy"], []).append(trial["start"])
    assert starts["scripted"] == starts["constant"]  # like for like
    assert (tmp_path / "paths_00.png").exists()
    assert "collision-free" in capsys.readouterr().out
    with pytest.raises(KeyError, match="Did you mean: `scripted`"):
        evaluate.run(evaluate.Config(policies="scriptd", out=tmp_path))


def test_evaluate_runs_one_policy_under_labels_with_their_options(tmp_path):
    from visavoid.cli import evaluate

    cfg = evaluate.Config(
        policies="slow=constant,fast=constant",
        overrides={"slow.v_m_s": "0.1", "fast.v_m_s": "0.3"},
        world="corridor",
        trials=1,
        seconds=2.0,
        workers=1,
        maps=0,
        out=tmp_path,
        progress=False,
    )
    table = evaluate.run(cfg)
    assert set(table) == {"slow", "fast"}
    assert table["fast"]["mean_distance_m"] > 2.5 * table["slow"]["mean_distance_m"]
    assert table["fast"]["mean_area_m2"] >= table["slow"]["mean_area_m2"] > 0
    bad = {
        "slow=constant,slow=scripted": "names 'slow' twice",
        "constant": "'slow' is no entry of --policies",
    }
    for policies, message in bad.items():
        with pytest.raises(ValueError, match=message):
            evaluate.build_specs(evaluate.Config(policies=policies, overrides={"slow.v_m_s": "1"}))
    with pytest.raises(ValueError, match="takes plain options"):
        evaluate.build_specs(evaluate.Config(policies="vff", overrides={"vff.a.b": "1"}))
    # --policy.OPTION sets every entry
    specs = evaluate.build_specs(
        evaluate.Config(policies="a=constant,b=constant", overrides={"policy.v_m_s": "0.05"})
    )
    assert {s.policy_options["v_m_s"] for s in specs} == {0.05}
    with pytest.raises(ValueError, match="nnoa needs a trained model"):
        evaluate.build_specs(evaluate.Config(policies="nnoa"))


def test_evaluate_checks_each_learned_policy_before_any_trial(tmp_path, monkeypatch):
    """A missing model (or a bad option) used to surface only when its first trial ran, after
    the other policies' trials; now the specs are refused up front."""
    import visavoid.evaluation.trials as trials
    from visavoid.cli import evaluate
    from visavoid.errors import CheckpointError

    ran = []
    real = trials.run_trials
    monkeypatch.setattr(
        trials, "run_trials", lambda specs, **kw: ran.append(specs) or real(specs, **kw)
    )
    cfg = evaluate.Config(
        policies="constant,nnoa",
        model=tmp_path / "missing",
        world="corridor",
        trials=1,
        seconds=1.0,
        workers=1,
        out=tmp_path / "eval",
        progress=False,
    )
    with pytest.raises(CheckpointError, match=r"missing\.json not found"):
        evaluate.run(cfg)
    assert not ran  # no trial started, not even the constant policy's
