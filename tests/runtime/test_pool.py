"""The one process pool: results in item order whatever the worker count, early close
cancels what has not started, and one rule picks the start method."""

from __future__ import annotations

import math

from visavoid.runtime.pool import imap, run_all, start_method


def test_results_come_in_item_order_with_one_or_two_workers():
    items = [5, 1, 4, 2, 3]
    assert list(imap(math.factorial, items, workers=1)) == [120, 1, 24, 2, 6]
    assert list(imap(math.factorial, items, workers=2)) == [120, 1, 24, 2, 6]
    assert run_all(math.factorial, items, workers=2, progress=False) == [120, 1, 24, 2, 6]


def test_closing_early_stops_the_pool():
    done = imap(math.factorial, range(200), workers=2)
    assert next(done) == 1
    done.close()  # cancels the rest; returns once the workers are gone
    assert list(done) == []


def test_workers_that_run_torch_start_fresh():
    import torch  # noqa: F401 - loaded here: work that does not touch it still forks

    assert start_method(uses_torch=True) == "spawn"
    assert start_method() is None
