"""The golden check's comparison: it names the field, and a tolerance covers only its fields."""

from __future__ import annotations

import numpy as np
from tests.golden.record import array, differences, plain


def test_a_changed_value_is_named_by_its_field():
    golden = {"history": [{"loss": 1.0}, {"loss": 0.5}], "steps": 30, "pose": [1.0, 2.0]}
    assert differences(golden, golden) == []
    changed = {"history": [{"loss": 1.0}, {"loss": 0.5000001}], "steps": 31, "pose": [1.0]}
    assert differences(golden, changed) == [
        "history[1].loss: expected 0.5, got 0.5000001",
        "pose: expected 2 items, got 1",
        "steps: expected 30, got 31",
    ]
    assert differences({"a": 1}, {"b": 1}) == ["a: missing (expected 1)", "b: unexpected (got 1)"]
    assert differences({"flag": True}, {"flag": 1}) == ["flag: expected true, got 1"]


def test_a_tolerance_covers_only_its_fields_and_never_a_hash():
    tol = {"rtol": 1e-6, "atol": 0.0, "fields": ["history"]}
    golden = {"history": [{"loss": 0.5}], "sum": 0.5, "sha256": "ab"}
    near = {"history": [{"loss": 0.5 + 1e-8}], "sum": 0.5 + 1e-8, "sha256": "ac"}
    assert differences(golden, near, tol) == [
        'sha256: expected "ab", got "ac"',
        "sum: expected 0.5, got 0.50000001",
    ]
    far = {"history": [{"loss": 0.6}], "sum": 0.5, "sha256": "ab"}
    assert differences(golden, far, tol) == [
        "history[0].loss: expected 0.5, got 0.6 (beyond the tolerance {'rtol': 1e-06, 'atol': 0.0})"
    ]


def test_arrays_are_recorded_by_hash_and_sum():
    a = np.arange(6, dtype=np.float32).reshape(2, 3)
    rec = array(a)
    assert rec["shape"] == [2, 3] and rec["dtype"] == "<f4" and rec["sum"] == 15.0
    assert array(a.copy())["sha256"] == rec["sha256"] != array(a.astype(np.float64))["sha256"]
    assert plain({"x": (np.int8(1), np.bool_(True)), 2: a})["2"] == rec
