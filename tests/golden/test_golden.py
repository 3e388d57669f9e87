"""The "Must not change" check of issue 28: the whole pipeline, recomputed for fixed seeds at
tiny scale, gives the numbers in `golden.json`.

`record.compute()` runs every case (collections, training runs, trials of every kind with
every policy that drives that robot; `record.py`'s docstring lists what is kept) on one
thread, and each case is compared with its golden record field by field. A mismatch names
the case and the field, with the recorded and the new value.

Bit for bit, except where the golden file says otherwise (`"tolerance"` of the case, from
`record.TOLERANCES`): `train/nnoa`'s per-epoch MSEs and accuracies (`history`) may differ by
1e-6 relative, because torch's float32 reductions round by thread count (its weights,
outputs and predictions must still be bit-identical). Two runs on one thread gave identical
files; one on two threads differed only there.

The numbers depend on the machine's renderer (camera images feed most cases): they were
recorded with the `recorded_with.renderer` of the file (Mesa llvmpipe, `MUJOCO_GL=egl`), and a
failure message says when this run's renderer is another.

They depend on the CPU too (OpenCV, BLAS and torch round by their SIMD paths): bit for bit
on the CPU capability it was recorded on (`recorded_with.cpu`), on another the portable
comparison (`record.PORTABLE`: float arrays by shape, floats within 1e-4 relative, trial
results, counts and integer arrays exactly).

After an intended change of numbers, re-record (and say why in the commit):

    cd /work/main && MUJOCO_GL=egl .venv/bin/python -m tests.golden.record

About 50-65 s on the 2-core development machine, hence `slow`, and `golden`: the README's
test command leaves the recomputation out (`-m 'not golden'` in pyproject's addopts) to stay
near its time budget, and `.ci/run` runs it before the tests (`python -m tests.golden.record
--check`, the same comparison with every difference printed; or `pytest -m golden
tests/golden`). The checks of the file itself still run with the tests.
"""

from __future__ import annotations

import json

import pytest
from tests.golden import record

pytestmark = pytest.mark.slow

GOLDEN = json.loads(record.GOLDEN.read_text())
CASES = list(GOLDEN["cases"])


@pytest.fixture(scope="module")
def computed() -> dict[str, dict]:  # the recomputation: tests that read it are `golden`
    return record.compute(1)


def test_the_golden_file_is_one_this_code_reads():
    assert (GOLDEN["format"], GOLDEN["format_version"]) == (record.FORMAT, record.FORMAT_VERSION)
    for name, entry in GOLDEN["cases"].items():
        assert entry["tolerance"] == record.TOLERANCES.get(name), (
            f"{name}: the golden file's tolerance differs from record.TOLERANCES; re-record."
        )


@pytest.mark.golden
def test_every_case_is_recorded_and_computed(computed):
    assert list(computed) == CASES, (
        f"cases only in this run: {sorted(set(computed) - set(CASES))}; only in the golden "
        f"file: {sorted(set(CASES) - set(computed))}"
    )


@pytest.mark.golden
@pytest.mark.parametrize("case", CASES, ids=CASES)
def test_case_gives_the_golden_numbers(case, computed):
    if case not in computed:
        pytest.fail(f"{case}: recorded in golden.json but not computed any more")
    entry = GOLDEN["cases"][case]
    diffs = record.differences(entry["values"], computed[case], record.comparison(GOLDEN, case))
    if diffs:
        shown = "\n  ".join(diffs[:20]) + (
            f"\n  ... {len(diffs) - 20} more" if len(diffs) > 20 else ""
        )
        recorded, now = GOLDEN["recorded_with"].get("renderer"), record.renderer()
        note = (
            ""
            if recorded == now
            else f"\n(recorded with renderer {recorded!r}; this run has {now!r})"
        )
        cpu = record.cpu_note(GOLDEN)
        note += f"\n({cpu})" if cpu else ""
        pytest.fail(f"{case}: {len(diffs)} field(s) differ from golden.json:\n  {shown}{note}")
