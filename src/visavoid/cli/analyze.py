"""Analyse a trained model or compare evaluation runs.

`nnoa`: the optical-flow paper's Section 7 — Hinton diagrams of every hidden neuron's
magnitude, direction and output weights, the four-level direction-weight contour image, and
the neuron classes of its Table 1. `courses`: course-test runs of `visavoid evaluate
--tests` side by side — several runs under one label are pooled (seeds 0-4 from one run,
5-19 from another), each label a row of the table (`courses.md`, `courses.json`) and of the
outcome plot (`pilots.png`).

Example:
    visavoid analyze nnoa --model models/nnoa --out analysis/nnoa
    visavoid analyze courses --runs keys=ev1@keys,keys=ev2,path=ev3 --out analysis/pilots
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from visavoid.cli._args import check_out_folder, opt
from visavoid.errors import ConfigError


@dataclass
class Config:
    model_kind: str = opt("nnoa", "what to analyse", positional=True, choices=["nnoa", "courses"])
    model: Path = opt(Path("visavoid-models/nnoa"), "model path written by `visavoid train`")
    runs: str = opt(
        "",
        "courses: evaluation runs, LABEL=PATH[@POLICY],... (PATH an evaluation folder or its "
        "results.json; runs under one label are pooled, a trial found twice is refused)",
    )
    out: Path = opt(Path("visavoid-analysis"), "folder for the figures and tables")


def run(cfg: Config) -> dict:
    """Write the figures; print and return the Table 1 counts (nnoa) or the table
    (courses)."""
    check_out_folder(cfg.out)
    if cfg.model_kind == "courses":
        return run_courses(cfg)
    from visavoid.flow.nnoa import NNOA
    from visavoid.flow.weights import save_analysis

    result = save_analysis(NNOA.load(cfg.model), cfg.out)
    print("neuron contribution   no. of neurons (paper: 2, 2, 3, 1)")
    for name, count in result["table1"].items():
        print(f"{name:<21} {count}")
    print(
        f"direction / magnitude weight size: {result['direction_to_magnitude_weight_ratio']}"
        f" (paper: about 0.5) -> {cfg.out}"
    )
    return result


def run_courses(cfg: Config) -> dict:
    """Pool and compare course-test runs: courses.md, courses.json and pilots.png."""
    from visavoid.cli.evaluate import courses_markdown
    from visavoid.evaluation.course_results import combine_course_runs, parse_runs
    from visavoid.evaluation.course_trials import save_course_summary, summarize_courses

    if not cfg.runs.strip():
        raise ConfigError(
            "analyze courses needs --runs LABEL=PATH[@POLICY],..., e.g. --runs "
            "keys=/tmp/ev1@keys,path=/tmp/ev2"
        )
    trials = combine_course_runs(parse_runs(cfg.runs))
    table = summarize_courses(trials)
    cfg.out.mkdir(parents=True, exist_ok=True)
    markdown = courses_markdown(table)
    (cfg.out / "courses.md").write_text(markdown + "\n")
    (cfg.out / "courses.json").write_text(
        json.dumps({"runs": cfg.runs, "courses": table}, indent=1) + "\n"
    )
    plot = save_course_summary(cfg.out / "pilots.png", table, trials)
    print(markdown)
    print(f"wrote {cfg.out / 'courses.md'}, {cfg.out / 'courses.json'} and {plot}")
    return table
