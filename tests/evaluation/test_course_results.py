"""Course-test runs read back and pooled: `visavoid analyze courses`."""

from __future__ import annotations

import json

import pytest

from visavoid.cli import analyze, main
from visavoid.errors import InputNotFoundError
from visavoid.evaluation.course_results import combine_course_runs, parse_runs
from visavoid.evaluation.course_trials import summarize_courses


def _trial(policy, test, world_seed, *, done=False, hit=False, unseen=False, rate=2.0):
    return {
        "policy": policy,
        "test": test,
        "world_seed": world_seed,
        "seed": world_seed - 1000,
        "completed": done,
        "collided": hit,
        "unseen_collision": unseen,
        "unseen_for_s": 0.8 if unseen else None,
        "time_s": 10.0,
        "distance_m": 3.0,
        "switch_rate_hz": rate,
        "rejected_share": 0.0,
        "step_ms": 5.0,
    }


def _write(path, trials):
    path.mkdir(parents=True)
    (path / "results.json").write_text(json.dumps({"config": {}, "trials": trials}))
    return path


@pytest.fixture
def runs(tmp_path):
    """Seeds 1000-1001 of two pilots in one run, seed 1002 of one of them in another."""
    first = _write(
        tmp_path / "ev1",
        [
            _trial("keys", "gate", 1000, hit=True, unseen=True, rate=4.0),
            _trial("keys", "gate", 1001, done=True, rate=6.0),
            _trial("veto", "gate", 1000, done=True, rate=1.0),
            _trial("veto", "gate", 1001, hit=True, rate=3.0),
        ],
    )
    second = _write(tmp_path / "ev2", [_trial("p", "gate", 1002, hit=True, unseen=True, rate=5.0)])
    return first, second


def test_runs_under_one_label_pool_and_labels_stay_apart(runs):
    first, second = runs
    trials = combine_course_runs(
        parse_runs(f"keys={first}@keys, keys={second / 'results.json'}, veto={first}@veto")
    )
    table = summarize_courses(trials)
    keys, veto = table["keys"]["all"], table["veto"]["all"]
    assert keys["trials"] == 3 and keys["collisions"] == 2 and keys["unseen_collisions"] == 2
    assert keys["completed"] == pytest.approx(1 / 3, abs=1e-4)
    assert keys["switch_rate_hz"] == pytest.approx(5.0)
    assert veto["trials"] == 2 and veto["collisions"] == 1 and veto["unseen_collisions"] == 0
    assert keys["stopped_share"] == 0.0  # results written before the brake have none


def test_the_share_of_braked_frames_is_pooled(tmp_path):
    braked = [
        _trial("b", "gate", 1000 + i) | {"stopped_share": s} for i, s in enumerate((0.2, 0.4))
    ]
    table = summarize_courses(
        combine_course_runs(parse_runs(f"b={_write(tmp_path / 'e', braked)}"))
    )
    assert table["b"]["all"]["stopped_share"] == pytest.approx(0.3)


def test_a_trial_counted_twice_or_an_unnamed_policy_is_refused(runs):
    first, second = runs
    with pytest.raises(ValueError, match="in both"):
        combine_course_runs(parse_runs(f"k={second},k={second}"))
    # the same trial under two labels is a comparison, not a double count
    assert len(combine_course_runs(parse_runs(f"a={second},b={second}"))) == 2
    with pytest.raises(ValueError, match=r"2 policies .*name one"):
        combine_course_runs(parse_runs(f"k={first}"))
    with pytest.raises(ValueError, match=r"no policy 'other'.*keys, veto"):
        combine_course_runs(parse_runs(f"k={first}@other"))
    with pytest.raises(ValueError, match="LABEL=PATH"):
        parse_runs(f"{first}")
    with pytest.raises(InputNotFoundError, match="no such file"):
        combine_course_runs(parse_runs(f"k={first}/missing"))


@pytest.mark.parametrize(
    "change,problem",
    [
        ({"collided": 1}, "collided=1, expected bool"),
        ({"world_seed": True}, "world_seed=True, expected int"),
        ({"switch_rate_hz": "fast"}, "switch_rate_hz='fast'"),
        ({"unseen_for_s": -1.0}, "unseen_for_s=-1.0"),
        ({"stopped_share": 1.5}, "stopped_share=1.5"),
    ],
)
def test_a_malformed_trial_is_named_with_its_field(tmp_path, change, problem):
    bad = _write(tmp_path / "ev", [_trial("p", "gate", 1000) | change])
    with pytest.raises(ValueError, match=f"trial 0 has {problem}"):
        combine_course_runs(parse_runs(f"p={bad}"))


def test_analyze_courses_writes_the_pooled_table_and_plot(runs, tmp_path):
    first, second = runs
    out = tmp_path / "cmp"
    table = analyze.run(
        analyze.Config(model_kind="courses", runs=f"keys={first}@keys,keys={second}", out=out)
    )
    assert table["keys"]["all"]["trials"] == 3
    saved = json.loads((out / "courses.json").read_text())
    assert saved["courses"]["keys"]["all"]["collisions"] == 2
    assert "| all | 33% done, 2 hit (2 unseen" in (out / "courses.md").read_text()
    assert (out / "pilots.png").stat().st_size > 10_000
    assert main(["analyze", "courses", "--out", str(tmp_path / "x")]) == 2  # no --runs


@pytest.mark.parametrize("runs", ["x=/nowhere", "garbage"], ids=["missing", "malformed"])
def test_analyze_courses_bad_runs_is_one_line_not_a_traceback(runs, capsys):
    assert main(["analyze", "courses", "--runs", runs]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("visavoid analyze: error:")
