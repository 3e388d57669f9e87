"""`visavoid sweep`: Ray Tune runs every configuration of a grid on validation seeds and
ranks them (a robot that stands still never succeeds, so it ranks last); a trainer sweep
trains a model per configuration; seeds outside validation, a trainer option without
`--train`, and an earlier sweep's folder are refused."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from visavoid.cli import sweep
from visavoid.errors import ConfigError, OutputExistsError, VisavoidError


def _cfg(tmp_path: Path, **kw) -> sweep.Config:
    base = dict(
        policy="constant",
        grid={"grid.v_m_s": "0.0,0.2"},
        task="ground",
        trials=2,
        seconds=3.0,
        workers=2,
        out=tmp_path / "sweep",
        progress=False,
    )
    return sweep.Config(**{**base, **kw})


def test_a_grid_sweep_ranks_moving_above_standing_still(tmp_path, ray_session):
    record = sweep.run(_cfg(tmp_path))
    rows = record["rows"]
    assert [r["config"]["v_m_s"] for r in rows] == [0.2, 0.0]
    assert rows[-1]["success"] == 0.0  # standing still never covers half the expert's way
    assert rows[0]["success"] > 0.0
    assert all(r["n"] == 2 for r in rows)
    out = tmp_path / "sweep"
    saved = json.loads((out / "sweep.json").read_text())
    assert saved["best"] == {"v_m_s": 0.2}
    assert "| 1 | 0.2 |" in (out / "sweep.md").read_text()
    assert (out / "sweep.png").stat().st_size > 5_000
    with pytest.raises(OutputExistsError, match="--overwrite"):
        sweep.run(_cfg(tmp_path))


def test_a_trainer_configuration_trains_its_own_model_and_drives_it(tmp_path):
    """What a trainer sweep's Tune trial does for one configuration (`sweep.trainable`
    calls exactly these two), without Tune: train with the value, then trials of that model."""
    from visavoid.cli import collect
    from visavoid.evaluation.sweep import SweepJob

    data = tmp_path / "flow"
    collect.run(
        collect.Config(
            out=data, train_samples=30, test_samples=10, seconds=4.0, workers=1, progress=False
        )
    )
    cfg = _cfg(tmp_path, policy="nnoa", train=f"nnoa --data {data} --max-epochs 3", trials=1)
    job = SweepJob(
        evaluation=sweep.evaluation_config(cfg)[0],
        task="ground",
        train_args=cfg.train,
        models=tmp_path / "models",
    )
    model = job.train({"train.n_hidden": 3}, "trial_0")
    assert json.loads(Path(model + ".json").read_text())["params"]["n_hidden"] == 3
    (spec,) = job.specs({"train.n_hidden": 3}, model)
    assert spec.policy_options["model"] == model and spec.world_seed == 50_000
    with pytest.raises(ConfigError, match="not arguments of `visavoid train`"):
        sweep.run(_cfg(tmp_path, grid={"grid.train.n_hidden": "2"}, train="nnoa --no-such 1"))


def test_a_course_sweep_sets_the_option_on_validation_courses(tmp_path):
    from visavoid.evaluation.sweep import SweepJob

    cfg = _cfg(tmp_path, policy="course-operator", task="", tests="corridor-a", trials=2,
               grid={"grid.margin_m": "0.05,0.15"})  # fmt: skip
    base, task = sweep.evaluation_config(cfg)
    assert task == "course"
    specs = SweepJob(evaluation=base, task=task).specs({"margin_m": 0.15})
    assert [s.world_seed for s in specs] == [50_000, 50_001]
    assert all(s.policy == "course-operator" and s.policy_options == {"margin_m": 0.15}
               for s in specs)  # fmt: skip


def test_sweeps_run_on_validation_seeds_only(tmp_path):
    with pytest.raises(ConfigError, match="validation range"):
        sweep.run(_cfg(tmp_path, world_seed=90_000))
    with pytest.raises(ConfigError, match="validation range"):
        sweep.run(_cfg(tmp_path, world_seed=12))


def test_a_trainer_option_needs_the_trainers_arguments(tmp_path):
    with pytest.raises(ConfigError, match='--train "nnoa'):
        sweep.run(_cfg(tmp_path, grid={"grid.train.n_hidden": "2,4"}))


def test_a_bad_option_value_stops_before_ray_starts(tmp_path, monkeypatch):
    monkeypatch.setitem(__import__("sys").modules, "ray", None)  # never reached
    with pytest.raises(VisavoidError, match="has no option `speed`"):
        sweep.run(_cfg(tmp_path, grid={"grid.speed": "1,2"}))


def test_grid_values_are_parsed_and_checked():
    from visavoid.evaluation.sweep import configuration_count, grid_values

    values = grid_values({"a": "1, 2", "b": "true,x"})
    assert values == {"a": [1, 2], "b": [True, "x"]}
    assert configuration_count(values, "grid", 2) == 8
    assert configuration_count(values, "random", 5) == 5
    with pytest.raises(ConfigError, match="twice"):
        grid_values({"a": "1,1"})
    with pytest.raises(ConfigError, match="no values"):
        grid_values({"a": " , "})


def test_a_random_search_draws_from_the_values():
    pytest.importorskip("ray", reason="Ray is not installed: pip install 'visavoid[cluster]'")
    from visavoid.evaluation.sweep import search_space

    space = search_space({"a": [1, 2, 3]}, "random")
    assert sorted(space["a"].categories) == [1, 2, 3]
    with pytest.raises(ConfigError, match="--search must be one of grid, random"):
        search_space({"a": [1]}, "bayes")
