"""`visavoid configure` saves a policy config beside a model, and every way of running the
model starts from it: `evaluate --policy MODEL` with no options, `make_policy`, the dotted
flags on top."""

from __future__ import annotations

import json

import pytest
from tests.fumebot.pilots import GUARDED_FLAGS, ray_pilot
from tests.fumebot.test_cnn import _learnable

from visavoid.cli import main
from visavoid.fumebot.cnn import CNNPilot
from visavoid.fumebot.driving import fumebot_config
from visavoid.policies import make_policy

GUARDED = GUARDED_FLAGS


@pytest.fixture(scope="module")
def pilot(tmp_path_factory):
    """A tiny memoryless CNN with a ray range head."""
    return ray_pilot(tmp_path_factory.mktemp("pilot") / "pilot")


def test_configure_shows_the_defaults_then_saves_the_options_given(pilot, capsys):
    assert main(["configure", str(pilot)]) == 0
    out = capsys.readouterr().out
    assert "the cnn policy (defaults: nothing saved)" in out
    assert "  guard.brake_s = 0.0\n" in out and "  threshold = 0.5\n" in out
    assert not pilot.with_name("pilot.policy.json").exists()

    assert main(["configure", str(pilot), *GUARDED]) == 0
    out = capsys.readouterr().out
    saved = pilot.with_name("pilot.policy.json")
    assert f"wrote {saved}" in out and "guard.brake_s = 0.25   (default 0.0)" in out
    doc = json.loads(saved.read_text())
    assert doc["policy"] == "cnn" and doc["config"]["guard"]["brake_s"] == 0.25
    policy = make_policy("cnn", fumebot_config(), model=str(pilot))
    assert policy.config.memory.hold_s == 5.0 and policy.threshold == 0.0
    assert [g.name for g in policy.guards.guards] == ["veto", "sweep", "brake"]

    # a change keeps the rest, and says what it replaced
    assert main(["configure", str(pilot), "--policy.guard.brake_s", "0.5"]) == 0
    out = capsys.readouterr().out
    assert "replacing" in out and "guard.brake_s=0.25" in out
    assert json.loads(saved.read_text())["config"]["guard"] == {
        "veto_m": 0.2,
        "path_m": 0.0,
        "sweep_s": 1.0,
        "brake_s": 0.5,
    }


@pytest.mark.parametrize(
    ("flags", "message"),
    [
        (["--policy.guard.brake", "1"], "no option `guard.brake`. Did you mean: `guard.brake_s`"),
        (["--policy.guard.brake_s", "9"], "guard.brake_s must be ≤ 5. Got 9"),
        (["--policy.guard", "1"], "guard is a group of options"),
        (["--policy.guard.brake_s", "0.2"], "brake_s reads the sweep check's times"),
        (["--pilot.threshold", "0"], "this command's dotted flags are --policy.OPTION"),
    ],
)
def test_a_bad_option_is_one_line_and_nothing_is_saved(pilot, tmp_path, capsys, flags, message):
    import shutil

    for suffix in (".json", ".npz"):
        shutil.copy(pilot.with_name("pilot" + suffix), tmp_path / f"m{suffix}")
    assert main(["configure", str(tmp_path / "m"), *flags]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err
    assert not (tmp_path / "m.policy.json").exists()


def test_a_missing_or_foreign_model_is_named(tmp_path, capsys):
    assert main(["configure", str(tmp_path / "none")]) == 2
    assert "none.json not found" in capsys.readouterr().err
    (tmp_path / "x.json").write_text('{"format": "other"}')
    assert main(["configure", str(tmp_path / "x")]) == 2
    assert "not a model a policy drives" in capsys.readouterr().err
    assert main(["configure"]) == 2
    assert "Name the model" in capsys.readouterr().err


def test_evaluate_runs_a_configured_model_with_no_options(pilot, tmp_path, capsys):
    """`--policy MODEL` is the policy its files name, as saved; a dotted flag goes on top
    for its label only; the trials run."""
    from visavoid.cli import evaluate

    assert main(["configure", str(pilot), *GUARDED]) == 0
    cfg = evaluate.Config(
        policies=f"{pilot},nobrake={pilot}",
        overrides={"nobrake.guard.brake_s": "0"},
        tests="gate",
        trials=1,
        seconds=1.0,
        workers=1,
        maps=0,
        out=tmp_path / "eval",
        progress=False,
    )
    specs = evaluate.course_specs(cfg)
    assert [s.label for s in specs] == ["pilot", "nobrake"]
    assert specs[0].policy == "cnn" and specs[0].policy_options == {"model": str(pilot)}
    built = [make_policy("cnn", fumebot_config(), **s.policy_options) for s in specs]
    assert built[0].config.guard.brake_s == 0.25 and built[1].config.guard.brake_s == 0.0
    assert built[0].config.memory == built[1].config.memory
    table = evaluate.run(cfg)
    assert set(table) == {"pilot", "nobrake"} and table["pilot"]["all"]["trials"] == 1


def test_a_config_the_model_cannot_run_is_refused_before_it_is_saved(tmp_path, capsys):
    path = tmp_path / "keys-only"
    CNNPilot("small", epochs=1).fit(_learnable(n_episodes=2)).save(path)
    assert main(["configure", str(path), "--policy.memory.hold_s", "5"]) == 2
    assert "needs a model with a ray range head" in capsys.readouterr().err
    assert not (tmp_path / "keys-only.policy.json").exists()


def test_a_config_file_sets_options_under_the_dotted_flags(pilot, tmp_path):
    """`--LABEL.config FILE`: a saved policy config or a plain object of options, on top of
    the model's own config and under the dotted flags given beside it."""
    from visavoid.cli import evaluate
    from visavoid.core.config import write_policy_config
    from visavoid.fumebot.policy import CNNPolicyConfig

    plain = tmp_path / "guards.json"
    plain.write_text(json.dumps({"memory": {"hold_s": 2}, "guard": {"sweep_s": 1.5}}))
    saved = write_policy_config(tmp_path / "other", "cnn", CNNPolicyConfig(threshold=0.2))

    def built(overrides):
        cfg = evaluate.Config(policies=f"p={pilot}", tests="gate", overrides=overrides)
        (spec, *_) = evaluate.course_specs(cfg)
        return make_policy("cnn", fumebot_config(), **spec.policy_options).config

    c = built({"p.guard.sweep_s": "0.5", "p.config": str(plain)})  # the flag wins the file
    assert (c.memory.hold_s, c.guard.sweep_s) == (2.0, 0.5)
    assert built({"p.config": str(saved)}).threshold == 0.2
    saved.write_text(saved.read_text().replace('"cnn"', '"nnoa"'))
    with pytest.raises(ValueError, match="configures the nnoa policy, not cnn"):
        built({"p.config": str(saved)})
    with pytest.raises(FileNotFoundError, match="not found"):
        built({"p.config": str(tmp_path / "none.json")})
