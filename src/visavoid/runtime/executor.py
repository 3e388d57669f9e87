"""Where parallel work runs: one executor interface, two backends.

Every command that runs episodes or trials in parallel hands its work to `imap` in
`visavoid.runtime.pool`, which runs it on the active executor:

- `LocalPool` (the default): processes of this machine (`concurrent.futures`), no
  dependency beyond Python's own;
- `RayExecutor`: a Ray cluster, a local one that this command starts (`--ray auto`) or a
  running one (`--ray ADDRESS`); `pip install 'visavoid[cluster]'` installs Ray.

A command picks the backend with `using(executor_for(ray, workers))`; the work itself never
knows which one runs it. Work is split by item (an episode's or a trial's spec, seeded on
its own) and results come back in item order, so they are the same whichever backend runs
them and however many workers: `workers` bounds the items in flight on both.

A worker that dies mid-item (killed, out of memory, a lost node) costs that item, not the
run: the items it had not returned are run again, up to `retries` times (Ray's own task
retries on Ray; a fresh pool on this machine). An exception raised by the work itself is
not retried: it is the work's answer, and it reaches the caller.

>>> with using(LocalPool()):
...     type(active()).__name__
'LocalPool'
>>> active() is None
True
"""

from __future__ import annotations

import collections
import contextlib
import multiprocessing
import os
import sys
import warnings
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures.process import BrokenProcessPool

from visavoid._validation import check_range
from visavoid.errors import ConfigError

#: how often the items of a dead worker are run again before the run stops
RETRIES = 3
#: the environment of Ray's workers: one thread per library (`worker_setup`)
ONE_THREAD = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def start_method(uses_torch: bool = False) -> str | None:
    """ "spawn" when the work runs torch or this process runs Ray, else None (the platform's
    default: fork on Linux).

    A forked child that calls into torch after the parent's torch thread pool has run can
    hang, and so does one forked from a process with Ray's threads running (a notebook or a
    test session that started Ray and then uses the local pool); fork is much cheaper to
    start otherwise.

    >>> start_method(uses_torch=True), start_method()
    ('spawn', None)
    """
    ray = sys.modules.get("ray")
    if uses_torch or (ray is not None and getattr(ray, "is_initialized", lambda: False)()):
        return "spawn"
    return None


def worker_setup() -> None:
    """Run once in every worker process of either backend: OpenCV and torch on one thread,
    as the workers are one per core (a second thread per worker only oversubscribes the
    cores, and a 1-worker baseline spread over two cores is no baseline). Only a library
    this process has not loaded yet is set (a fresh worker: Ray's, or a spawned one): a
    forked child that changes the thread pool its parent started can hang, so it keeps the
    parent's. Results do not depend on it (the tests compare in-process runs with the
    workers' byte for byte)."""
    os.environ["OMP_NUM_THREADS"] = "1"  # torch reads it when first imported here
    if "cv2" not in sys.modules:
        try:
            import cv2

            cv2.setNumThreads(1)
        except ImportError:  # pragma: no cover - a dependency
            pass


class LocalPool:
    """Processes of this machine. `workers=1` (in `imap`) runs in this process.

    Attributes:
        retries: how often the items of a dead worker process run again (`RETRIES`).
    """

    name = "local"

    def __init__(self, retries: int = RETRIES):
        check_range("the local pool", "retries", retries, 0, kind=int)
        self.retries = retries

    def imap(
        self, fn: Callable, items: Iterable, *, workers: int = 2, uses_torch: bool = False
    ) -> Iterator:
        """`fn(item)` for each item, in item order, as each is done.

        Closing the iterator early cancels the items not yet started. A worker process that
        dies (`BrokenProcessPool`) costs the items that had not come back: a fresh pool runs
        them again, at most `retries` times, with a warning each time.
        """
        from concurrent.futures import ProcessPoolExecutor

        check_range("the pool", "workers", workers, 1, kind=int)
        items = list(items)
        if workers == 1:
            for item in items:
                yield fn(item)
            return
        context = multiprocessing.get_context(start_method(uses_torch))

        def fresh_pool():
            return ProcessPoolExecutor(
                max_workers=workers, mp_context=context, initializer=worker_setup
            )

        one_thread = _OneCv2Thread()  # the forked workers inherit it: one thread each
        pool = fresh_pool()
        futures = [pool.submit(fn, item) for item in items]
        restarts = 0
        try:
            k = 0
            while k < len(items):
                try:
                    result = futures[k].result()
                except BrokenProcessPool:
                    restarts += 1
                    if restarts > self.retries:
                        raise
                    lost = [i for i in range(k, len(items)) if not _succeeded(futures[i])]
                    warnings.warn(
                        f"A worker process died; running its {len(lost)} unfinished item(s) "
                        f"again in a fresh pool (restart {restarts} of {self.retries}).",
                        RuntimeWarning,
                        stacklevel=2,
                    )
                    pool.shutdown(wait=True, cancel_futures=True)
                    pool = fresh_pool()
                    for i in lost:
                        futures[i] = pool.submit(fn, items[i])
                    continue
                yield result
                k += 1
        finally:
            pool.shutdown(wait=True, cancel_futures=True)
            one_thread.restore()

    def describe(self) -> dict:
        return {"backend": self.name}


class _OneCv2Thread:
    """OpenCV on one thread in this process while its forked workers start (a forked child
    cannot safely change the thread pool it inherits, `worker_setup`), restored after."""

    def __init__(self):
        self.cv2 = sys.modules.get("cv2")
        self.threads = self.cv2.getNumThreads() if self.cv2 is not None else None
        if self.cv2 is not None:
            self.cv2.setNumThreads(1)

    def restore(self) -> None:
        if self.cv2 is not None:
            self.cv2.setNumThreads(self.threads)
            self.cv2 = None


def _succeeded(future) -> bool:
    return future.done() and not future.cancelled() and future.exception() is None


class RayExecutor:
    """A Ray cluster: `address` "auto" starts a local Ray for this executor's life (as many
    CPUs as `local_cpus`, default all), any other address joins a running cluster
    ("HOST:PORT" of its head, or "ray://HOST:10001" for Ray Client).

    Use it as a context manager (or call `close`): Ray is started on entry and, where this
    executor started it, shut down on exit. Each item is one Ray task of one CPU; the
    function travels by reference (workers import visavoid, installed on every node) and
    results come back through Ray's object store. Tasks whose worker dies run again
    (`max_retries`); the work's own exceptions are not retried.

    Raises:
        ConfigError: Ray is not installed (`pip install 'visavoid[cluster]'`), or the
            cluster at `address` cannot be reached.
    """

    name = "ray"

    def __init__(
        self, address: str = "auto", *, local_cpus: int | None = None, retries: int = RETRIES
    ):
        if not isinstance(address, str) or not address.strip():
            raise ConfigError(
                f"--ray takes `auto` (a local Ray) or a cluster's address (HOST:PORT or "
                f"ray://HOST:10001). Got {address!r}."
            )
        if local_cpus is not None:
            check_range("a local Ray", "cpus", local_cpus, 1, kind=int)
        check_range("Ray", "retries", retries, 0, kind=int)
        self.address = address.strip()
        self.local_cpus = local_cpus
        self.retries = retries
        self._started = False  # this executor started Ray (and shuts it down)
        self._opened = 0  # open() calls not yet closed
        self._task = None

    # ---- life
    def __enter__(self) -> RayExecutor:
        self.open()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def open(self) -> None:
        """Start or join Ray (nothing when this process already runs it). Calls nest: the
        last `close` lets go."""
        ray = _import_ray()
        self._opened += 1
        if self._opened > 1 and self._task is not None:
            return
        if not ray.is_initialized():
            env = {"MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"), **ONE_THREAD}
            local = self.address == "auto"
            try:
                ray.init(
                    address="local" if local else self.address,
                    num_cpus=self.local_cpus if local else None,
                    include_dashboard=False,
                    logging_level="WARNING",
                    log_to_driver=False,
                    runtime_env={"env_vars": env},
                )
            except ConnectionError as exc:
                self._opened -= 1
                raise ConfigError(
                    f"Cannot reach the Ray cluster at {self.address!r} ({exc}); start it "
                    f"(`ray start --head` on the head node) or pass --ray auto for a local Ray."
                ) from exc
            self._started = True
        self._task = ray.remote(num_cpus=1, max_retries=self.retries, retry_exceptions=False)(
            _run_item
        )

    def close(self) -> None:
        """Let go of Ray: at the last of the nested `open`s, shut it down if this executor
        started it."""
        self._opened = max(0, self._opened - 1)
        if self._opened:
            return
        if self._started:
            _import_ray().shutdown()
            self._started = False
        self._task = None

    # ---- work
    def imap(
        self, fn: Callable, items: Iterable, *, workers: int = 2, uses_torch: bool = False
    ) -> Iterator:
        """`fn(item)` for each item, in item order, as each is done, at most `workers` tasks
        in flight (and at most `4 * workers` results held for order). Closing the iterator
        early submits nothing more; the tasks in flight run out in the background and their
        results are dropped (they are not cancelled: Ray 2.61's `ray.cancel` of a task that
        is just finishing aborted the driver process, a failed check in its task manager).
        `uses_torch` is moot: Ray's workers are fresh processes."""
        ray = _import_ray()
        check_range("the Ray executor", "workers", workers, 1, kind=int)
        if self._task is None:
            raise RuntimeError("Open the Ray executor first (`with executor:` or `using`).")
        items = list(items)
        pending: dict = {}  # object ref -> item index
        held: dict[int, object] = {}
        submitted = k = 0
        while k < len(items):
            while (
                submitted < len(items)
                and len(pending) < workers
                and len(pending) + len(held) < 4 * workers
            ):
                pending[self._task.remote(fn, items[submitted])] = submitted
                submitted += 1
            if k in held:
                yield held.pop(k)
                k += 1
                continue
            ready, _ = ray.wait(list(pending), num_returns=1)
            for ref in ready:
                held[pending.pop(ref)] = _result(ray, ref)

    def describe(self) -> dict:
        return {"backend": self.name, "address": self.address}


def _result(ray, ref):
    """The task's result; the work's own exception raised as itself (a `ConfigError` stays
    one, printed as one line by the CLI), Ray's wrapper chained to it for the remote
    traceback."""
    try:
        return ray.get(ref)
    except ray.exceptions.RayTaskError as exc:
        cause = getattr(exc, "cause", None)
        if isinstance(cause, BaseException):
            raise cause from exc
        raise


def _run_item(fn: Callable, item):
    """A Ray task: one item, on a worker set up once (`worker_setup`)."""
    global _SET_UP
    if not _SET_UP:
        worker_setup()
        _SET_UP = True
    return fn(item)


_SET_UP = False


def _import_ray():
    try:
        import ray
    except ImportError as exc:
        raise ConfigError(
            "--ray needs Ray, which is not installed: pip install 'visavoid[cluster]' "
            "(or leave --ray out to use this machine's processes)."
        ) from exc
    return ray


# ---------------------------------------------------------------------------- the active one
_ACTIVE: collections.deque = collections.deque()


def active() -> LocalPool | RayExecutor | None:
    """The executor `using` made active (the innermost), or None: the local pool."""
    return _ACTIVE[-1] if _ACTIVE else None


@contextlib.contextmanager
def using(executor: LocalPool | RayExecutor | None) -> Iterator:
    """Run the parallel work inside on `executor` (None: the local pool). A `RayExecutor` is
    opened on entry and closed on exit."""
    if executor is None:
        yield None
        return
    with contextlib.ExitStack() as stack:
        if isinstance(executor, RayExecutor):
            stack.enter_context(executor)
        _ACTIVE.append(executor)
        stack.callback(_ACTIVE.pop)
        yield executor


def executor_for(ray: str | None, workers: int = 2) -> LocalPool | RayExecutor:
    """The executor a command's `--ray` names: None or "" the local pool; "auto" a local
    Ray of `workers` CPUs; otherwise the running cluster at that address."""
    if ray is None or ray == "":
        return LocalPool()
    return RayExecutor(ray, local_cpus=workers if ray == "auto" else None)


def describe() -> dict:
    """The active backend, for a command's records (`{"backend": "local"}` by default)."""
    ex = active()
    return ex.describe() if ex is not None else {"backend": "local"}


__all__ = [
    "RETRIES",
    "LocalPool",
    "RayExecutor",
    "active",
    "describe",
    "executor_for",
    "start_method",
    "using",
    "worker_setup",
]
