"""`visavoid score`: a tiny saved model on a synthetic photo folder, end to end; bad
models, folders and outputs refused in one line."""

from __future__ import annotations

import json

import pytest
from tests.evaluation.test_real_images import photo_folder, tiny_mrf

from visavoid.cli import main, score


@pytest.fixture(scope="module")
def model(tmp_path_factory):
    return tiny_mrf(tmp_path_factory.mktemp("mrf") / "mrf")


def _error(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err and len(err.splitlines()) == 1, err
    return err


def test_score_writes_the_report_and_prints_the_counts(model, tmp_path, capsys):
    photos, out = photo_folder(tmp_path / "photos"), tmp_path / "out"
    argv = ["score", "--model", str(model), "--photos", str(photos), "--out", str(out)]
    assert main([*argv, "--no-progress", "--wrong", "3"]) == 0
    printed = capsys.readouterr().out
    assert "11 photos read" in printed and "broken: free/zero.jpg: empty file (0 bytes)" in printed
    summary = printed.strip().splitlines()[-1]
    assert "mrf model on 11 photos (5 blocked, 6 free), 1 broken: ROC AUC" in summary
    assert "(no model: darker photo " in summary
    assert summary.endswith(str(out / "report.html"))
    results = json.loads((out / "results.json").read_text())
    assert results["counts"] == {"photos": 11, "blocked": 5, "free": 6, "broken": 1}
    assert len(results["summary"]["most_wrong"]["free"]) == 3
    assert results["command"].startswith("visavoid score --model ")
    assert (out / "report.html").is_file() and (out / "roc.png").is_file()

    assert main([*argv, "--no-progress"]) == 2  # the results are there: refused
    assert "pass --overwrite" in _error(capsys)
    (out / "table-one.png").write_bytes(b"a figure of an earlier run")
    (out / "mine.txt").write_text("kept")
    assert main([*argv, "--no-progress", "--overwrite", "--wrong", "1"]) == 0
    again = json.loads((out / "results.json").read_text())
    assert len(again["summary"]["most_wrong"]["free"]) == 1
    assert not (out / "table-one.png").exists() and (out / "mine.txt").read_text() == "kept"


def test_bad_models_and_folders_are_refused_in_one_line(model, tmp_path, capsys):
    photos = photo_folder(tmp_path / "photos", n_blocked=1, n_free=1, broken=False)
    missing = tmp_path / "no-such-model"
    args = ["--photos", str(photos), "--out", str(tmp_path / "out"), "--no-progress"]
    assert main(["score", "--model", str(missing), *args]) == 2
    assert str(missing) in _error(capsys)
    assert main(["score", "--model", str(model), "--photos", str(tmp_path / "none"),
                 "--out", str(tmp_path / "out")]) == 2  # fmt: skip
    assert "none not found" in _error(capsys)
    assert main(["score", "--photos", str(photos)]) == 2
    assert "--model PATH" in _error(capsys)
    assert not (tmp_path / "out").exists()
    with pytest.raises(ValueError, match=r"--wrong must be a whole number in 0\.\.1000"):
        score.run(score.Config(model=model, photos=photos, wrong=-1, out=tmp_path / "o"))
