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


def test_on_another_cpu_float_arrays_count_by_shape_and_the_rest_still_exactly(monkeypatch):
    from tests.golden import record

    w = np.linspace(0, 1, 6, dtype=np.float32)
    golden = {"weights": array(w), "keys": array(np.array([0, 1, 2], np.int8)), "steps": 30,
              "loss": 0.5, "pose": [1.0, 2.0]}  # fmt: skip
    rounded = {**golden, "weights": array(w + np.float32(1e-7)), "loss": 0.5 + 1e-6}
    assert differences(golden, rounded) != []  # bit for bit: the rounding shows
    assert differences(golden, rounded, record.PORTABLE) == []
    changed = {**rounded, "keys": array(np.array([0, 1, 1], np.int8)), "steps": 31,
               "weights": array(w[:5]), "pose": [1.0, 2.1]}  # fmt: skip
    found = differences(golden, changed, record.PORTABLE)
    assert [f.split(":")[0] for f in found] == [
        "keys.sha256", "keys.sum", "pose[1]", "steps", "weights.shape[0]"]  # fmt: skip
    # which comparison a case gets: its own on the recording's CPU, the portable one elsewhere
    doc = {"recorded_with": {"cpu": "AVX2"},
           "cases": {"c": {"tolerance": None}, "t": {"tolerance": {"rtol": 1e-3}}}}  # fmt: skip
    monkeypatch.setattr(record, "cpu", lambda: "AVX2")
    assert record.comparison(doc, "c") is None and record.cpu_note(doc) is None
    monkeypatch.setattr(record, "cpu", lambda: "AVX512")
    assert record.comparison(doc, "c") == record.PORTABLE
    assert record.comparison(doc, "t")["rtol"] == 1e-3  # the looser of the two
    assert "AVX2" in record.cpu_note(doc) and "AVX512" in record.cpu_note(doc)
