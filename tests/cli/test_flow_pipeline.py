"""The optical-flow pipeline end to end at toy scale: collect -> train nnoa -> evaluate."""

from __future__ import annotations

import json

import pytest
from tests.cli.helpers import TINY, nnoa_within_5

from visavoid.cli import collect, evaluate, train
from visavoid.data import Dataset
from visavoid.policies import make_policy
from visavoid.robot.specs import PioneerConfig


@pytest.mark.slow
def test_collect_train_evaluate(tiny_demo, tmp_path):
    """From the demo's collection and network (the same `collect` and `train` runs, made
    once a session): aggregation, training on both sets, and trials."""
    out, s = tiny_demo
    data, model, summary = out / "flow", out / "models" / "nnoa", s["flow"]
    saved = json.loads((data / "collect.json").read_text())
    for part in ("train", "test"):
        assert summary[part]["usable_mirrored"] >= TINY[f"{part}_samples"]
        assert saved[part]["episodes"] == summary[part]["episodes"]
    with pytest.raises(FileExistsError, match="already exists"):
        collect.run(collect.Config(out=data, train_samples=10, test_samples=10))

    report = json.loads(model.with_name("nnoa.report.json").read_text())
    assert report["train_samples"] == summary["train"]["usable_mirrored"]
    # the report's figures are those of the saved network on the saved test set
    within_5, epochs = nnoa_within_5(model, data)
    assert report["test_within_5"] == pytest.approx(within_5, abs=1e-4)
    assert report["epochs"] == epochs <= TINY["max_epochs"]
    for suffix in (".json", ".npz", ".flow.json", ".errors.png", ".mse.png", ".report.json"):
        assert model.with_name("nnoa" + suffix).exists(), suffix

    # dataset aggregation: the network drives, the expert labels; train on both sets
    dagger = tmp_path / "dagger"
    more = collect.run(
        collect.Config(
            out=dagger,
            train_samples=60,
            test_samples=0,
            seconds=8.0,
            backend="dis",
            workers=2,
            driver=model,
            progress=False,
        )
    )
    assert "test" not in more and not (dagger / "test").exists()
    for options, message in (
        ({"drivr.recovery_votes": "3"}, "unrecognized argument --drivr.recovery_votes"),
        ({"driver.recovery_votes": "0"}, "recovery_votes must be ≥ 1"),
    ):
        with pytest.raises(ValueError, match=message):
            collect.run(collect.Config(out=tmp_path / "x", driver=model, driver_options=options))
    assert {e.attrs["driver"] for e in Dataset(dagger / "train").episodes} == {str(model)}
    assert {e.attrs["driver"] for e in Dataset(data / "train").episodes} == {"expert"}
    both = train.run(
        train.Config(data=data, extra=str(dagger), out=tmp_path / "models" / "both", max_epochs=5)
    )
    n_both = summary["train"]["usable_mirrored"] + more["train"]["usable_mirrored"]
    assert both["train_samples"] == n_both
    assert both["train_sets"] == [str(data), str(dagger)]
    with pytest.raises(ValueError, match=r"--recovery-share must be in \[0, 1\)"):
        train.run(train.Config(data=data, out=tmp_path / "x", recovery=True, recovery_share=1))
    for weight in (0.0, 11.0):
        with pytest.raises(ValueError, match=r"--extra-weight must be in \(0, 10\]"):
            train.run(train.Config(data=data, extra=str(dagger), out=tmp_path / "x",
                                   extra_weight=weight))  # fmt: skip

    policy = make_policy("nnoa", PioneerConfig(), model=str(model))
    assert policy.model.n_features_in_ == 1536
    table = evaluate.run(
        evaluate.Config(
            policies="vff,nnoa",
            model=model,
            world="lab",
            trials=1,
            seconds=3.0,
            workers=1,
            out=tmp_path / "eval",
            progress=False,
        )
    )
    assert set(table) == {"vff", "nnoa"}
    trials = json.loads((tmp_path / "eval" / "results.json").read_text())["trials"]
    assert {t["policy"] for t in trials} == {"vff", "nnoa"}
    with pytest.raises(ValueError, match=r"need.*a trained model"):
        evaluate.run(evaluate.Config(policies="nnoa", out=tmp_path / "e2"))


def test_nnoa_policy_needs_a_valid_model(tmp_path):
    with pytest.raises(ValueError, match="needs a trained model"):
        make_policy("nnoa", PioneerConfig())
    from visavoid.errors import CheckpointError

    with pytest.raises(CheckpointError, match=r"nnoa\.json"):
        make_policy("nnoa", PioneerConfig(), model=str(tmp_path / "nnoa"))
