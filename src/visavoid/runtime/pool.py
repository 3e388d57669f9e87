"""The one process pool: every command that runs episodes or trials in parallel goes
through `imap` (streamed) or `run_all` (a list, with a progress bar).

Work is split by item (an episode's or a trial's spec, seeded on its own), so results are
the same whatever the number of workers. The start method is chosen in one place: `spawn`
when the work runs torch (`uses_torch`: a CNN drives), because a forked child that calls
into torch after the parent's torch thread pool has run can hang; the platform's default
(fork on Linux, much cheaper to start) otherwise, also when this process has loaded torch
but the work does not touch it.

>>> list(imap(abs, [-2, 3, -1], workers=1))
[2, 3, 1]
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Callable, Iterable, Iterator, Sequence

from visavoid._validation import check_range


def start_method(uses_torch: bool = False) -> str | None:
    """ "spawn" when the work runs torch, else None (the platform's default).

    >>> start_method(uses_torch=True), start_method()
    ('spawn', None)
    """
    return "spawn" if uses_torch else None


def imap(fn: Callable, items: Iterable, *, workers: int = 2, uses_torch: bool = False) -> Iterator:
    """`fn(item)` for each item, in item order, as each is done; in `workers` processes
    (1: in this process). Closing the iterator early cancels the items not yet started.

    Raises:
        ConfigError: `workers` is not a whole number of at least 1.
    """
    from concurrent.futures import ProcessPoolExecutor

    check_range("the pool", "workers", workers, 1, kind=int)
    items = list(items)
    if workers == 1:
        for item in items:
            yield fn(item)
        return
    context = multiprocessing.get_context(start_method(uses_torch))
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=context)
    futures = [pool.submit(fn, item) for item in items]
    try:
        for future in futures:
            yield future.result()
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def run_all(
    fn: Callable,
    items: Sequence,
    *,
    workers: int = 2,
    progress: bool = True,
    desc: str = "",
    unit: str = "trial",
    uses_torch: bool = False,
) -> list:
    """`[fn(item) for item in items]` through `imap`, with a progress bar."""
    from tqdm import tqdm

    results = []
    with tqdm(total=len(items), unit=unit, disable=not progress, desc=desc) as bar:
        for result in imap(fn, items, workers=workers, uses_torch=uses_torch):
            results.append(result)
            bar.update(1)
    return results
