"""The one entry to parallel work: every command that runs episodes or trials in parallel
goes through `imap` (streamed) or `run_all` (a list, with a progress bar), which run it on
the active executor (`visavoid.runtime.executor`: this machine's processes by default, a Ray
cluster inside `using(RayExecutor(...))`).

Work is split by item (an episode's or a trial's spec, seeded on its own), so results are
the same whatever the backend and the number of workers. On this machine the start method
is chosen in one place (`executor.start_method`): `spawn` when the work runs torch
(`uses_torch`: a CNN drives), because a forked child that calls into torch after the
parent's torch thread pool has run can hang; the platform's default (fork on Linux, much
cheaper to start) otherwise, also when this process has loaded torch but the work does not
touch it.

>>> list(imap(abs, [-2, 3, -1], workers=1))
[2, 3, 1]
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator, Sequence

from visavoid.runtime.executor import LocalPool, active, start_method


def imap(fn: Callable, items: Iterable, *, workers: int = 2, uses_torch: bool = False) -> Iterator:
    """`fn(item)` for each item, in item order, as each is done; at most `workers` at once
    (1 on the local pool: in this process), on the active executor. Closing the iterator
    early starts nothing more (the local pool cancels what has not started; Ray lets its few
    tasks in flight run out).

    Raises:
        ConfigError: `workers` is not a whole number of at least 1.
    """
    executor = active() or LocalPool()
    return executor.imap(fn, items, workers=workers, uses_torch=uses_torch)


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
    """`[fn(item) for item in items]` through `imap`, with a progress bar (a live count of
    the items done, on either backend)."""
    from tqdm import tqdm

    results = []
    with tqdm(total=len(items), unit=unit, disable=not progress, desc=desc) as bar:
        done = imap(fn, items, workers=workers, uses_torch=uses_torch)
        try:
            for result in done:
                results.append(result)
                bar.update(1)
        finally:
            done.close()
    return results


__all__ = ["imap", "run_all", "start_method"]
