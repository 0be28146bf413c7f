"""The engine of a sweep: Dask distributed, a local cluster by default or a given scheduler.

Workers are processes with one thread each (the compiled kernels are the parallel part; a
Dask thread per core would only contend with them), and their kernels load from the on-disk
numba cache. The driver ships the sweep's inputs once (scatter, broadcast) and collects
results as they complete, so the completion order never shows in the results
(docs/explore.md).
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

__all__ = ["EngineError", "LazyEngine", "engine", "run_tasks", "CONNECT_TIMEOUT"]

#: seconds to wait for a given scheduler before calling it unreachable
CONNECT_TIMEOUT = 5.0

#: environment of local workers: one thread per process for every threaded library
_WORKER_ENV = {"NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
               "MKL_NUM_THREADS": "1"}


class EngineError(ValueError):
    """A scheduler that cannot be reached, or a worker count out of range."""


@contextmanager
def engine(workers: int | None = None, scheduler: str | None = None) -> Iterator[Any]:
    """A connected ``distributed.Client``: to ``scheduler`` (``tcp://host:port`` or a
    scheduler file) when given, else to a new ``LocalCluster`` of ``workers`` processes
    (default: one per core)."""
    from distributed import Client, LocalCluster

    if scheduler is not None:
        kwargs: dict[str, Any] = {"timeout": f"{CONNECT_TIMEOUT}s"}
        if Path(scheduler).is_file():
            kwargs["scheduler_file"] = scheduler
        elif "://" in scheduler or ":" in scheduler:
            kwargs["address"] = scheduler
        else:
            raise EngineError(f"--scheduler {scheduler}: neither an address like "
                              "tcp://host:8786 nor a scheduler file")
        try:
            client = Client(**kwargs)
        except (OSError, TimeoutError, ValueError) as err:
            raise EngineError(f"--scheduler {scheduler}: no Dask scheduler answered within "
                              f"{CONNECT_TIMEOUT:g} s ({type(err).__name__})") from None
        try:
            yield client
        finally:
            client.close()
        return
    n = workers if workers is not None else (os.cpu_count() or 1)
    if n < 1:
        raise EngineError(f"--workers must be at least 1; got {n}")
    with _environment(_WORKER_ENV):  # inherited at spawn, before the worker imports numba
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                               scheduler_port=0, dashboard_address=":0",
                               silence_logs=logging.ERROR, env=dict(_WORKER_ENV))
    client = Client(cluster)
    try:
        yield client
    finally:
        client.close()
        cluster.close()


@contextmanager
def _environment(values: dict[str, str]) -> Iterator[None]:
    """``os.environ`` with ``values`` set, restored afterwards."""
    old = {k: os.environ.get(k) for k in values}
    os.environ.update(values)
    try:
        yield
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def run_tasks(client: Any, fn: Callable, shared: Any, items: Sequence[Any],
              on_result: Callable[[Any, Any], None]) -> None:
    """Run ``fn(shared, item)`` for every item on the engine; ``on_result(item, result)`` in
    the driver as each one completes. ``shared`` is shipped to the workers once."""
    from distributed import as_completed

    if not items:
        return
    shared_f = client.scatter(shared, broadcast=True, hash=False)
    futures = {client.submit(fn, shared_f, item, pure=False): k for k, item in enumerate(items)}
    try:
        for fut, result in as_completed(list(futures), with_results=True):
            on_result(items[futures[fut]], result)
    finally:
        client.cancel(list(futures))


class LazyEngine:
    """:func:`engine` started only when some work needs it (a finished store needs none);
    a given scheduler is reached at once, so an unreachable one fails before anything is
    written. ``with LazyEngine(...) as get_client:`` gives the function that starts it."""

    def __init__(self, workers: int | None, scheduler: str | None):
        self.workers, self.scheduler = workers, scheduler
        self._cm = None
        self._client = None

    def __enter__(self):
        if self.scheduler is not None:  # an unreachable scheduler is an error at once
            self._get()
        return self._get

    def _get(self):
        if self._client is None:
            self._cm = engine(self.workers, self.scheduler)
            self._client = self._cm.__enter__()
        return self._client

    def __exit__(self, *exc):
        if self._cm is not None:
            self._cm.__exit__(*exc)
        return False
