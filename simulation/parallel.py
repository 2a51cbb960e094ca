"""One parallel map for walks and suite cells: in this process, on loky workers or on dask.

``fan_out(fn, items, jobs=..., backend=..., address=...)`` calls ``fn(*item)`` for every item and
yields the results as they finish (in no set order). ``jobs == 1`` with loky runs them here, one
after the other; loky runs ``jobs`` worker processes on this machine; dask runs a local cluster of
``jobs`` single-threaded worker processes, or uses the scheduler at ``address``.

A map stops its workers at once when it ends, finished or abandoned (an interrupt, an error, a
consumer that stops early, ``close()``), so that none outlives the command: loky's workers are
killed, dask's client and local cluster are closed. Killed, not asked to stop: an idle loky worker
that dies (killed, out of memory) can die holding the lock of loky's task queue, and the polite
shutdown loky would do at exit then waits forever for the other worker to read its stop message.

A command that is killed outright (SIGKILL) cannot stop anything, so each loky worker watches its
parent and exits within ``WATCH_INTERVAL`` seconds of its death instead of finishing a walk nobody
will read.
"""

from __future__ import annotations

import os
import threading
import time
import warnings
from collections.abc import Callable, Generator, Iterable, Iterator
from typing import Any

from .errors import ConfigError
from .vocabulary import BACKENDS

#: Seconds to wait for a dask scheduler before saying it cannot be reached.
CONNECT_TIMEOUT = 5

#: Seconds between a loky worker's checks that the command that started it is still alive.
WATCH_INTERVAL = 0.5

_watched_parent: int | None = None


def fan_out(
    fn: Callable[..., Any],
    items: Iterable[tuple],
    *,
    jobs: int = 1,
    backend: str = "loky",
    address: str | None = None,
) -> Generator[Any, None, None]:
    """Yield ``fn(*item)`` for each of ``items`` as each finishes; see the module's docstring.

    ``fn`` must be a plain module-level function (the workers import it by name). A result is
    yielded here, in this process, as soon as it arrives, so a caller that keeps each one (walks
    saved as they come) loses only the work in progress when the map is stopped.
    """
    items = list(items)
    if not items:
        return
    results: Iterator[Any]
    if backend == "dask":
        results = _dask_map(fn, items, jobs, address)
    elif backend == "loky":
        if jobs == 1:
            results = (fn(*item) for item in items)
        else:
            from joblib import Parallel, delayed

            results = iter(
                Parallel(n_jobs=jobs, backend="loky", return_as="generator_unordered")(
                    delayed(_orphan_safe)(os.getpid(), fn, *item) for item in items
                )
            )
    else:
        raise ConfigError(f"unknown backend {backend!r}; known: {', '.join(BACKENDS)}")
    try:
        yield from results
    finally:  # finished, or an interrupt, an error, or GeneratorExit when the caller stops early
        _stop(results, backend)


def _orphan_safe(parent: int, fn: Callable[..., Any], *args: Any) -> Any:
    """``fn(*args)`` in a loky worker that exits as soon as ``parent`` (the command) is gone."""
    global _watched_parent
    if _watched_parent != parent:
        _watched_parent = parent
        threading.Thread(target=_watch, args=(parent,), name="walkbench-parent-watch", daemon=True).start()
    return fn(*args)


def _watch(parent: int) -> None:
    """Exit this worker once its parent has died (it is then re-parented, so ``getppid`` changes)."""
    while os.getppid() == parent:
        time.sleep(WATCH_INTERVAL)
    os._exit(1)


def _stop(results: Iterator[Any], backend: str) -> None:
    """Stop the workers of a map that ended (finished or abandoned) at once, so that none outlives
    the command and none is left for loky to wait on at exit."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # joblib warns that the generator was left early: that is the point
        close = getattr(results, "close", None)
        if close is not None:
            close()  # joblib aborts its tasks; dask closes its client and cluster
    if backend == "loky":
        from joblib.externals.loky import reusable_executor

        executor = getattr(reusable_executor, "_executor", None)
        if executor is not None:
            executor.shutdown(wait=False, kill_workers=True)


def _dask_map(fn: Callable[..., Any], items: list[tuple], jobs: int, address: str | None) -> Iterator[Any]:
    try:
        from distributed import Client, LocalCluster, as_completed
    except ImportError as exc:  # pragma: no cover - dask is a dependency
        raise ConfigError("--backend dask needs the 'distributed' package") from exc
    cluster = None
    if address:
        client = connect(address)
    else:
        cluster = LocalCluster(
            n_workers=jobs, threads_per_worker=1, processes=True, dashboard_address=None, silence_logs=40
        )
        client = Client(cluster)
    try:
        futures = [client.submit(fn, *item, pure=False) for item in items]
        for future in as_completed(futures):
            yield future.result()
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def connect(address: str):
    """A dask ``Client`` for ``address``; ``ConfigError`` in one line when it cannot be reached."""
    import logging

    from distributed import Client

    quiet = logging.getLogger("distributed")
    level = quiet.level
    quiet.setLevel(logging.CRITICAL)  # the connection errors are reported once, below
    try:
        return Client(address, timeout=CONNECT_TIMEOUT)
    except Exception as exc:  # noqa: BLE001 - OSError, TimeoutError, ValueError for a bad address...
        message = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ConfigError(
            f"cannot reach the dask scheduler at {address} within {CONNECT_TIMEOUT} s ({type(exc).__name__}: {message})"
        ) from None
    finally:
        quiet.setLevel(level)
