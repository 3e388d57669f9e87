"""`visavoid train-pilot`: the FumeBot pilot recipe (the operator drives the course tests,
imitation, aggregation rounds and an RL fine-tune, each kept only if validation says so),
and `collect-keys --tests`, which drives the tests' worlds and starts."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from visavoid.cli import collect_keys, main, train_pilot
from visavoid.errors import ConfigError, OutputExistsError
from visavoid.evaluation.protocol import TRAIN_SEEDS, VALIDATION_SEEDS

pytestmark = pytest.mark.slow

#: a recipe small enough for the test suite: one short test, one round, a few RL frames; a
#: goal pilot, each round's epoch chosen on its drives too
TINY = dict(tests="gate-0.6m", episodes=3, rounds=1, round_episodes=2, epochs=1,
            val_trials=1, seconds=3.0, rl_steps=24, goal=True, extra_val=True,
            choose_epoch="drives", workers=1, progress=False)  # fmt: skip


@pytest.fixture(scope="module")
def recipe(tmp_path_factory):
    """(the config, the summary) of one tiny recipe run."""
    pytest.importorskip("stable_baselines3", reason="the rl extra (pip install 'visavoid[rl]')")
    cfg = train_pilot.Config(out=tmp_path_factory.mktemp("recipe") / "pilot", **TINY)
    return cfg, train_pilot.run(cfg)


def test_collect_keys_drives_the_course_tests_worlds_variants_and_starts(tmp_path):
    from visavoid.data import Dataset
    from visavoid.fumebot.driving import plan_test_episodes
    from visavoid.tasks.course import COURSE_TESTS

    specs = plan_test_episodes([t.name for t in COURSE_TESTS], 1)
    assert [(s.world, s.world_options, s.start_kind) for s in specs] == [
        (t.world, t.options, t.start) for t in COURSE_TESTS
    ]
    out = tmp_path / "keys"
    done = collect_keys.run(
        collect_keys.Config(
            out=out,
            tests="wall90,gate-0.6m",
            episodes=1,
            seconds=0.5,
            world_seed=3000,
            workers=1,
            progress=False,
        )
    )
    assert done["course_episodes"] == {"corridor-obstacles:b@wall90": 1, "gate:standing@gate0.6": 1}
    # how each test's drives ended (0.5 s: on the clock), what train-pilot --focus reads
    assert {t: sum(ends.values()) for t, ends in done["test_outcomes"].items()} == {
        "wall90": 1, "gate-0.6m": 1}  # fmt: skip
    assert "goal" not in done["test_outcomes"]["wall90"]
    eps = {ep.attrs["start_kind"]: ep for ep in Dataset(out).episodes}
    assert sorted(eps) == ["gate0.6", "wall90"]
    with Dataset(out).episode(eps["wall90"].index) as ep:
        yaw = float(ep["pose"][0][2])
    assert abs(abs(yaw) - math.pi / 2) < math.radians(6)  # turned to a side wall
    with pytest.raises(Exception, match="Did you mean"):
        collect_keys.run(collect_keys.Config(out=tmp_path / "x", tests="wall91", progress=False))


def test_the_recipe_runs_every_stage_on_its_seeds_and_keeps_the_best(recipe):
    from visavoid.data import Dataset

    cfg, summary = recipe
    doc = json.loads((cfg.out / "recipe.json").read_text())
    assert doc["order"] == ["data-operator", "model-r0", "validation-r0", "data-round1",
                            "model-r1", "validation-r1", "model-rl", "validation-rl"]  # fmt: skip
    stages = doc["stages"]
    # the operator drives, then the latest pilot (r0 before round 1) drives round 1
    assert stages["data-operator"]["driver"] is None
    assert stages["data-round1"]["driver"] == stages["model-r0"]["model"]
    for name, first in (("operator", 3000), ("round1", 4000)):
        seeds = {ep.attrs["world_seed"] for ep in Dataset(stages[f"data-{name}"]["path"]).episodes}
        assert min(seeds) == first and all(s in TRAIN_SEEDS for s in seeds)
    assert stages["model-rl"]["from"] in ("r0", "r1") and stages["model-rl"]["steps"] == 24
    # validation on validation seeds only; the kept stage: most completed, ties the earlier
    first, last = summary["validation_seeds"]
    assert VALIDATION_SEEDS.start <= first <= last < VALIDATION_SEEDS.stop
    scores = summary["validation"]
    names = list(scores)
    completed = [scores[n]["completed"] for n in names]
    imitation = [n for n in names if n != "rl"]
    assert summary["imitation"] == max(imitation, key=lambda n: (scores[n]["completed"],
                                                                -names.index(n)))  # fmt: skip
    best = summary["imitation"]
    if scores["rl"]["completed"] > scores[best]["completed"]:
        best = "rl"
    assert summary["chosen"] == best and max(completed) == scores[best]["completed"]
    # the pilot is the chosen stage's model, configured with rejection off
    from visavoid.fumebot.cnn import CNNPilot
    from visavoid.policies import make_policy
    from visavoid.robot.fumebot_keys import fumebot_config

    r1 = CNNPilot.load(stages["model-r1"]["model"])
    assert r1.goal and r1.in_channels == 3 + 4  # the frame stack, the goal's planes
    assert list(r1.meta_["extra_val_episodes"]) == [stages["data-round1"]["path"]]
    assert stages["model-r1"]["val_frames"] > stages["model-r0"]["val_frames"]
    kept = CNNPilot.load(stages[f"model-{best}"]["model"]).net_.state_dict()
    pilot = CNNPilot.load(cfg.out / "pilot").net_.state_dict()
    assert all(np.array_equal(kept[k].numpy(), pilot[k].numpy()) for k in kept)
    assert make_policy("cnn", fumebot_config(), model=str(cfg.out / "pilot")).threshold == 0
    md = (cfg.out / "recipe.md").read_text()
    assert f"Kept: **{best}**" in md and "| r1 |" in md and "| rl |" in md
    timed = json.loads((cfg.out / "recipe.json").read_text())["seconds"]
    assert "Time: data " in md and set(timed) == set(stages)  # how long each stage took
    assert summary["stage_seconds"] == round(sum(timed.values()), 1)
    assert (cfg.out / "recipe.png").stat().st_size > 5_000


def test_choosing_the_epoch_by_trials_drives_every_epoch_and_keeps_the_best(tmp_path):
    from visavoid.fumebot.cnn import CNNPilot

    options = {k: v for k, v in TINY.items() if k != "choose_epoch"}  # the default: trials
    cfg = train_pilot.Config(out=tmp_path / "p", **{**options, "rounds": 0, "rl_steps": 0,
                             "epochs": 2, "val_trials": 2})  # fmt: skip
    summary = train_pilot.run(cfg)
    v = summary["validation"]["r0"]
    assert set(v["epochs"]) == {"1", "2"} and v["trials"] == 2
    e = v["epoch"]
    assert v["completed"] == max(v["epochs"].values()) == v["epochs"][str(e)]
    assert all(n < v["completed"] for k, n in v["epochs"].items() if int(k) < e)  # ties: earlier
    assert v["model"].endswith(f"r0.epoch-{e}")
    kept = CNNPilot.load(v["model"]).net_.state_dict()
    pilot = CNNPilot.load(cfg.out / "pilot").net_.state_dict()
    assert all(np.array_equal(kept[k].numpy(), pilot[k].numpy()) for k in kept)
    assert f"r0, epoch {e}" in (cfg.out / "recipe.md").read_text()
    # the kept epoch's accuracy on the test drives, for the benchmark's offline row
    report = json.loads((cfg.out / "pilot.report.json").read_text())
    assert report["chosen_epoch"] == e and report["test_frames"] == 60  # one 3 s drive
    net = CNNPilot.load(cfg.out / "pilot")
    from visavoid.fumebot.samples import load_key_samples

    test = load_key_samples(net.meta_["dataset"], net.meta_["test_episodes"], goal=True)
    assert report["test_accuracy"] == pytest.approx(net.accuracy(test), abs=1e-4)
    assert 0 <= report["test_accuracy_always_w"] <= 1


def test_focus_drives_more_where_the_rounds_pilot_failed(tmp_path):
    from visavoid.data import Dataset
    from visavoid.fumebot.cnn import CNNPilot

    cfg = train_pilot.Config(out=tmp_path / "p", **{**TINY, "rl_steps": 0, "extra_val": False,
                                                    "focus": 2})  # fmt: skip
    train_pilot.run(cfg)
    doc = json.loads((cfg.out / "recipe.json").read_text())
    assert doc["order"][:5] == ["data-operator", "model-r0", "validation-r0", "data-round1",
                                "data-round1-focus"]  # fmt: skip
    stages = doc["stages"]
    # 3 s drives end on the clock: the test failed, and the same pilot drives it twice more
    assert stages["data-round1"]["test_outcomes"]["gate-0.6m"].get("goal", 0) < 2
    focus = stages["data-round1-focus"]
    assert focus["driver"] == stages["data-round1"]["driver"] and focus["episodes"] == 2
    seeds = sorted(ep.attrs["world_seed"] for ep in Dataset(focus["path"]).episodes)
    assert seeds == [4200, 4201]  # the round's development seeds + 200, none of its own
    extra = CNNPilot.load(stages["model-r1"]["model"]).meta_["extra"].split(",")
    assert extra == [stages["data-round1"]["path"], focus["path"]]
    assert "| round1-focus | 2 |" in (cfg.out / "recipe.md").read_text()
    with pytest.raises(ConfigError, match="--focus"):
        train_pilot.run(replace(cfg, out=tmp_path / "q", focus=-1))


def test_a_resumed_recipe_reruns_only_what_is_missing(recipe, tmp_path, monkeypatch):
    import shutil

    from visavoid.cli import collect_keys as ck
    from visavoid.cli import train

    cfg, summary = recipe
    out = tmp_path / "copy"
    shutil.copytree(cfg.out, out)
    doc = json.loads((out / "recipe.json").read_text())
    # the copy's records point at the first run's files, which stay where they are
    del doc["stages"]["validation-rl"]
    doc["order"].remove("validation-rl")
    (out / "recipe.json").write_text(json.dumps(doc))

    def no(*_a, **_k):
        raise AssertionError("a finished stage ran again")

    monkeypatch.setattr(ck, "run", no)
    monkeypatch.setattr(train, "run", no)
    again = train_pilot.run(replace(cfg, out=out, resume=True))
    assert again["validation"] == summary["validation"] and again["chosen"] == summary["chosen"]
    # the resumed run validated one stage; the stages' time counts the first run's too
    timed = json.loads((out / "recipe.json").read_text())["seconds"]
    assert again["stage_seconds"] == round(sum(timed.values()), 1) > again["seconds"]
    with pytest.raises(ConfigError, match="--epochs 1"):
        train_pilot.run(replace(cfg, out=out, resume=True, epochs=2))


def test_bad_options_are_refused_before_any_work(tmp_path):
    base = train_pilot.Config(out=tmp_path / "p", **TINY)
    (tmp_path / "p").mkdir()
    (tmp_path / "p" / "keep.txt").write_text("a user's file")
    with pytest.raises(OutputExistsError, match="--resume"):
        train_pilot.run(base)
    assert (tmp_path / "p" / "keep.txt").read_text() == "a user's file"
    fresh = replace(base, out=tmp_path / "q")
    with pytest.raises(ConfigError, match="development range"):
        train_pilot.run(replace(fresh, world_seed=49_500))
    with pytest.raises(ConfigError, match=r"no recipe\.json"):
        train_pilot.run(replace(fresh, resume=True))
    with pytest.raises(ConfigError, match="--rounds"):
        train_pilot.run(replace(fresh, rounds=-1))
    with pytest.raises(Exception, match="Did you mean"):
        train_pilot.run(replace(fresh, tests="gate-0.7m"))
    assert not (tmp_path / "q").exists()
    assert main(["train-pilot", "--out", str(tmp_path / "p"), "--no-progress"]) == 2


def test_the_benchmark_tests_the_recipes_pilot_on_test_seeds_beside_the_baselines(
    recipe, tmp_path, monkeypatch
):
    from visavoid.cli import benchmark
    from visavoid.evaluation import course_trials
    from visavoid.tasks.course import course_test

    cfg, summary = recipe
    # every course test in the real run; one short one here
    monkeypatch.setattr(course_trials, "COURSE_TESTS", (course_test("gate-0.6m"),))
    out = tmp_path / "bench"
    results = benchmark.run(benchmark.Config(scale="smoke", systems="fumebot", out=out, real="",
                                             pilot=cfg.out / "pilot", workers=1,
                                             progress=False))  # fmt: skip
    (row,) = [r for r in results["rows"] if r["figure"].startswith("pilot: courses")]
    assert set(row["baselines"]) == {"operator", "always W"}
    trials = json.loads((out / "results.json").read_text())["systems"]["fumebot"]["trials"]
    assert {t["world_seed"] for t in trials} == {94_000}  # the reserved test seeds
    assert results["systems"]["fumebot"]["recipe"]["chosen"] == summary["chosen"]
    with pytest.raises(ConfigError, match="train-pilot"):
        benchmark.run(benchmark.Config(out=tmp_path / "b2", pilot=tmp_path / "none"))


def test_a_finished_imitation_run_takes_a_fine_tune_on_resume(recipe, tmp_path, monkeypatch):
    import shutil

    from visavoid.cli import train_pilot as tp

    cfg, summary = recipe
    out = tmp_path / "copy"
    shutil.copytree(cfg.out, out)
    doc = json.loads((out / "recipe.json").read_text())
    for name in ("model-rl", "validation-rl"):
        del doc["stages"][name]
        doc["order"].remove(name)
    (out / "recipe.json").write_text(json.dumps(doc))
    calls = []
    monkeypatch.setattr(
        tp,
        "_fine_tune",
        lambda c, t, r, best: (
            calls.append(best)
            or {**summary_stage(cfg), "from": best, "settings": [c.rl_steps, c.rl_lr]}
        ),
    )
    again = tp.run(replace(cfg, out=out, resume=True, rl_steps=30))
    assert calls == [summary["imitation"]] and "rl" in again["validation"]
    with pytest.raises(ConfigError, match="--rl-steps 30"):
        tp.run(replace(cfg, out=out, resume=True, rl_steps=40))
    # a fine-tune recorded before the critic's warm-up (two settings) had none
    with pytest.raises(ConfigError, match="--rl-critic-steps 0"):
        tp.run(replace(cfg, out=out, resume=True, rl_steps=30, rl_critic_steps=100))


def summary_stage(cfg) -> dict:
    """The recorded fine-tune stage of the module's recipe run (its model, to validate)."""
    return json.loads((cfg.out / "recipe.json").read_text())["stages"]["model-rl"]


def test_a_finished_run_takes_the_switch_margins_on_resume(recipe, tmp_path):
    import shutil

    from visavoid.fumebot.policy import CNNPolicy
    from visavoid.robot.fumebot_keys import fumebot_config

    cfg, summary = recipe
    out = tmp_path / "copy"
    shutil.copytree(cfg.out, out)
    again = train_pilot.run(replace(cfg, out=out, resume=True, margins="1"))
    doc = json.loads((out / "recipe.json").read_text())
    m = doc["stages"]["margins"]
    assert doc["order"][-1] == "margins" and m["tried"] == [1.0]
    assert m["scores"]["0"] == summary["validation"][summary["chosen"]]  # the pilot as kept
    # margin 1 is never beaten: the first key stays pressed, the trials drove with it
    assert m["scores"]["1"]["switch_rate_hz"] == 0 and m["scores"]["1"]["trials"] == 1
    chosen = m["chosen"]
    assert again["switch_margin"] == chosen
    policy = CNNPolicy(fumebot_config(), out / "pilot")
    assert policy.config.switch_margin == chosen and policy.threshold == 0
    assert "Switch margins on the kept pilot" in (out / "recipe.md").read_text()
    with pytest.raises(ConfigError, match="--margins 1"):
        train_pilot.run(replace(cfg, out=out, resume=True, margins="0.2"))
    for bad in ("0", "x", "1.5"):
        with pytest.raises(ConfigError, match="switch margin"):
            train_pilot.run(replace(cfg, out=tmp_path / "bad", margins=bad))


def test_the_margin_completing_most_is_chosen_ties_the_fewer_switches(monkeypatch):
    made = {  # margin -> (completed, switches/s) the validation trials would give
        0.1: (5, 2.0), 0.2: (7, 1.5), 0.3: (7, 1.2), 0.4: (3, 0.1)}  # fmt: skip

    def fake(cfg, tests, model, label, options=None):
        done, rate = made[options["switch_margin"]]
        return {"completed": done, "switch_rate_hz": rate, "trials": 10}

    monkeypatch.setattr(train_pilot, "_validate", fake)
    plain = {"completed": 6, "switch_rate_hz": 3.0, "trials": 10}
    found = train_pilot._choose_margin(train_pilot.Config(), ["gate"], "m", plain, list(made))
    assert found["chosen"] == 0.3 and set(found["scores"]) == {"0", "0.1", "0.2", "0.3", "0.4"}
    made.update({0.2: (6, 3.0), 0.3: (6, 3.0)})  # ties with none all through: no margin
    again = train_pilot._choose_margin(train_pilot.Config(), ["gate"], "m", plain, list(made))
    assert again["chosen"] == 0.0
