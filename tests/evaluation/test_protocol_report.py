"""The benchmark's seed splits, Wilson intervals and its HTML page."""

from __future__ import annotations

import pytest

from visavoid.evaluation.protocol import (
    TEST_SEEDS,
    TRAIN_SEEDS,
    VALIDATION_SEEDS,
    format_rate,
    rate,
    reserved_warning,
    split_of,
    wilson_interval,
)
from visavoid.evaluation.report import cell, row, rows_markdown, write_report


def test_the_splits_are_disjoint_and_named():
    assert not set(TRAIN_SEEDS) & set(VALIDATION_SEEDS)
    assert not set(VALIDATION_SEEDS) & set(TEST_SEEDS) and not set(TRAIN_SEEDS) & set(TEST_SEEDS)
    assert [split_of(s) for s in (0, 49_999, 50_000, 59_999, 60_000, 90_000, 99_999, 100_000)] == [
        "train", "train", "validation", "validation", "other", "test", "test", "other",
    ]  # fmt: skip


@pytest.mark.parametrize("k,n", [(0, 1), (1, 1), (3, 10), (47, 50), (0, 300), (186, 300)])
def test_wilson_matches_scipy(k, n):
    from scipy.stats import binomtest

    ci = binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
    low, high = wilson_interval(k, n)
    assert low == pytest.approx(ci.low, abs=1e-4) and high == pytest.approx(ci.high, abs=1e-4)
    assert low <= k / n <= high


def test_rates_reject_impossible_counts_and_format():
    with pytest.raises(ValueError, match="0 <= k <= n"):
        rate(5, 4)
    assert rate(0, 0)["rate"] is None and format_rate(rate(0, 0)) == "n/a (0 trials)"
    assert format_rate(rate(170, 200)) == "85 % [79-89] (170/200)"


def test_a_development_run_in_the_reserved_seeds_is_warned_of():
    assert reserved_warning(range(500, 510), "evaluate") is None
    text = reserved_warning([90_003, 90_001, 12], "evaluate")
    assert "90001-90003" in text and "validation seeds (50000-59999)" in text


def test_the_page_escapes_text_links_pictures_relatively_and_marks_targets(tmp_path):
    picture = tmp_path / "run" / "flow" / "paths.png"
    picture.parent.mkdir(parents=True)
    picture.write_bytes(b"\x89PNG")
    rows = [
        row("flow", "success <office>", rate(9, 10), baselines={"standstill": rate(0, 10)},
            target="≥ 85 %", met=True),
        row("flow", "faithful", rate(1, 10), target="above flow-balance", met=False),
        row("mrf", "Table I", {"share": 0.832}, paper="81.9 %"),
    ]  # fmt: skip
    page = write_report(
        {"rows": rows, "figures": {"flow": [("paths", str(picture))]}, "scale": "smoke",
         "test_seed": 90_000, "command": "visavoid benchmark", "seconds": 1.0},
        tmp_path / "run" / "report.html",
    )  # fmt: skip
    text = page.read_text()
    assert "success &lt;office&gt;" in text and "<office>" not in text
    assert 'src="flow/paths.png"' in text
    assert text.count('class="met"') == 1 and text.count('class="missed"') == 1
    assert '<h2 id="fumebot"' not in text  # a system that did not run has no section
    assert "83.2 %" in text and "0 % [0-28] (0/10)" in text
    md = rows_markdown(rows)
    assert md.count("\n") == len(rows) + 1 and "**not met**" in md
    assert cell(None) == "–" and cell(0.12345) == "0.123"
    with pytest.raises(ValueError, match="Unknown system"):
        row("nope", "x", 1)


def test_table_one_bars_draw_undefined_values_as_marks(tmp_path):
    import matplotlib.image

    from visavoid.evaluation.plots import save_precision_recall

    table = {
        "full MRF": {"pole": {"precision": None, "recall": 0.0},
                     "tree": {"precision": 0.5, "recall": 0.9}},
        "local only": {"pole": {"precision": 0.2, "recall": None},
                       "tree": {"precision": 0.4, "recall": 0.8}},
    }  # fmt: skip
    path = save_precision_recall(tmp_path / "t.png", table, ["pole", "tree", "any"], title="t")
    assert matplotlib.image.imread(path).shape[1] > 500  # "any" is in no row: left out
