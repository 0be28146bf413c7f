"""The engine of a sweep: Dask distributed, a local cluster by default or a given scheduler.

Workers are processes with one thread each (the compiled kernels are the parallel part; a
Dask thread per core would only contend with them), and their kernels load from the on-disk
numba cache. The driver ships the sweep's inputs once and collects results as they
complete, so the completion order never shows in the results. Every outcome is checked
before the driver sees it: a task Dask lost (a killed worker, a cancelled future) runs
again on the live engine, and a scheduler or every worker gone stops the run with
:class:`EngineLost` (docs/explore.md §3).
"""

from __future__ import annotations

import logging
import os
import pickle
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from ..interrupt import raise_if_interrupted, sigint_ignored
from ..workers import environment, ready_context

__all__ = ["EngineError", "EngineLost", "LazyEngine", "engine", "run_tasks",
           "CONNECT_TIMEOUT", "ENV_WORKER_TIMEOUT", "worker_timeout"]

#: seconds to wait for a given scheduler before calling it unreachable (also how long a
#: client that lost its scheduler tries to reconnect)
CONNECT_TIMEOUT = 5.0
#: environment variable: seconds without a single worker before the engine counts as gone
ENV_WORKER_TIMEOUT = "CYBERFREE_WORKER_TIMEOUT"
_WORKER_TIMEOUT = 60.0
#: seconds between the driver's checks of the engine while it waits for results
_POLL = 1.0
#: times one task runs again after Dask lost it before the run stops
_RETRIES = 3

#: environment of local workers: one thread per process for every threaded library
_WORKER_ENV = {"NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
               "MKL_NUM_THREADS": "1"}
#: what local workers import to run every task, once, in the fork server they start from
_WORKER_MODULES = ("distributed", "cyberfree.explore.score", "cyberfree.explore.build",
                   "cyberfree.hardware")


class EngineError(ValueError):
    """A scheduler that cannot be reached, or a worker count out of range."""


class EngineLost(RuntimeError):
    """The engine went away mid-run: its scheduler, or every one of its workers."""


def worker_timeout() -> float:
    """Seconds an engine may have no worker at all before the run stops
    (``$CYBERFREE_WORKER_TIMEOUT``, default 60)."""
    text = os.environ.get(ENV_WORKER_TIMEOUT)
    if not text:
        return _WORKER_TIMEOUT
    try:
        value = float(text)
    except ValueError:
        value = -1.0
    if not value > 0:
        raise EngineError(f"${ENV_WORKER_TIMEOUT} must be a positive number of seconds; "
                          f"got {text!r}")
    return value


@contextmanager
def engine(workers: int | None = None, scheduler: str | None = None) -> Iterator[Any]:
    """A connected ``distributed.Client``: to ``scheduler`` (``tcp://host:port`` or a
    scheduler file) when given, else to a new ``LocalCluster`` of ``workers`` processes
    (default: one per core)."""
    import dask
    from distributed import Client, LocalCluster

    worker_timeout()  # a bad value is refused before anything starts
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
        # a lost scheduler is told in one line; so is a Ctrl-C inside a scheduler call,
        # whose cancelled call the event loop's thread logs (tornado's logger); closing
        # cancels the client's attempts to reconnect, which log too
        with _quiet_logs("distributed.client", "tornado.application"):
            try:
                yield client
            finally:
                with sigint_ignored(), _quiet_logs():
                    client.close(timeout=CONNECT_TIMEOUT)
        return
    n = workers if workers is not None else (os.cpu_count() or 1)
    if n < 1:
        raise EngineError(f"--workers must be at least 1; got {n}")
    # Ctrl-C reaches the whole process group, but the driver alone answers it: workers
    # started (or a fork server started) while SIGINT is ignored keep ignoring it, and the
    # plugin makes every later one (a worker its nanny restarts) do so too. A Ctrl-C
    # during these seconds is lost.
    cluster = client = None
    # the environment is inherited at the fork server's start (ready_context sets it) or
    # at spawn, before the worker imports numba; a worker the nanny restarts starts the same
    # way
    with sigint_ignored():
        method = ready_context(_WORKER_MODULES, _WORKER_ENV).get_start_method()
    try:
        with dask.config.set({"distributed.worker.multiprocessing-method": method}):
            # the workers log nothing of their own (one whose heartbeat meets a scheduler
            # closed by Ctrl-C would print a traceback): the driver's one line tells
            with environment(_WORKER_ENV), sigint_ignored():
                cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                       scheduler_port=0, dashboard_address=":0",
                                       silence_logs=logging.CRITICAL, env=dict(_WORKER_ENV))
                client = Client(cluster)
                from .workers import QuietInterrupt

                client.register_plugin(QuietInterrupt())
            with _quiet_logs("tornado.application"):  # as above: a Ctrl-C inside a call
                yield client
    finally:
        with sigint_ignored(), _quiet_logs():
            if client is not None:
                client.close()
            if cluster is not None:
                cluster.close()


@contextmanager
def _quiet_logs(*names: str) -> Iterator[None]:
    """Dask's own complaints silenced (``distributed`` by default), where an engine that
    lost part of itself would log them (the run's one line says what happened)."""
    if not names:  # Dask's config gives some children levels of their own
        names = ("distributed", *(n for n in logging.root.manager.loggerDict
                                  if n.startswith("distributed.")))
    logs = [logging.getLogger(name) for name in names]
    old = [log.level for log in logs]
    for log in logs:
        log.setLevel(logging.CRITICAL)
    try:
        yield
    finally:
        for log, level in zip(logs, old, strict=True):
            log.setLevel(level)


class _Watch:
    """Whether the engine can still run the work: its scheduler connected and answering,
    and some worker present, each within :func:`worker_timeout` seconds."""

    def __init__(self, client: Any):
        self.client = client
        self.address = client.scheduler.address
        self.timeout = worker_timeout()
        self.seen = False
        self.last = self.answered = time.monotonic()

    def check(self) -> bool:
        """Raise :class:`EngineLost` when the engine is gone; True when the client had to
        reconnect (a new scheduler knows none of the earlier futures)."""
        gone = f"the Dask scheduler at {self.address} went away"
        reconnected = False
        if self.client.status == "connecting":  # Dask retries for CONNECT_TIMEOUT seconds
            deadline = time.monotonic() + CONNECT_TIMEOUT + 2 * _POLL
            while self.client.status == "connecting" and time.monotonic() < deadline:
                time.sleep(0.1)
            reconnected = True
        if self.client.status != "running":
            raise EngineLost(gone)
        try:
            n = len(self.client.sync(self.client.scheduler.ncores,
                                     callback_timeout=CONNECT_TIMEOUT))
        except Exception:  # no answer in time, or the connection just closed
            if self.client.status not in ("running", "connecting"):
                raise EngineLost(gone) from None
            n = None
        now = time.monotonic()
        if n is None:
            if now - self.answered > self.timeout:
                raise EngineLost(f"the Dask scheduler at {self.address} stopped answering")
            return reconnected
        self.answered = now
        if n:
            self.seen, self.last = True, now
        elif now - self.last > self.timeout:
            what = "every Dask worker of the scheduler at {a} went away" if self.seen else \
                "no Dask worker joined the scheduler at {a} within {t:g} s"
            raise EngineLost(what.format(a=self.address, t=self.timeout))
        return reconnected


def _hold(data: bytes) -> Any:
    """The shared inputs, unpickled on a worker: a task, so Dask recomputes it on another
    worker when the one holding it dies (scattered data would be lost with it)."""
    return pickle.loads(data)


def run_tasks(client: Any, fn: Callable, shared: Any, items: Sequence[Any],
              on_result: Callable[[Any, Any], None]) -> None:
    """Run ``fn(shared, item)`` for every item on the engine; ``on_result(item, result)`` in
    the driver as each one completes, with results only: a task Dask lost or cancelled runs
    again (at most :data:`_RETRIES` times), a task's own error is raised, and a scheduler
    or every worker gone raises :class:`EngineLost`. ``shared`` is shipped once."""
    import cloudpickle
    from distributed import wait
    from distributed.scheduler import KilledWorker
    from distributed.utils import CancelledError

    if not items:
        return
    watch = _Watch(client)
    data = cloudpickle.dumps(shared)
    todo = dict(enumerate(items))
    tries = dict.fromkeys(todo, 0)
    futures: dict[Any, int] = {}
    shared_f = None

    def submit(k: int) -> None:
        futures[client.submit(fn, shared_f, todo[k], pure=False)] = k

    try:
        while todo:
            raise_if_interrupted()  # a Ctrl-C a finaliser swallowed
            if not futures:
                shared_f = client.submit(_hold, data, pure=False)
                for k in todo:
                    submit(k)
            try:
                done, _ = wait(list(futures), timeout=_POLL, return_when="FIRST_COMPLETED")
            except TimeoutError:
                if watch.check():
                    futures.clear()  # a new scheduler: submit everything again
                continue
            except CancelledError:  # some were cancelled (Dask says so by raising)
                done = {f for f in futures if f.status != "pending"}
            again = []
            for fut in done:
                k = futures.pop(fut)
                if fut.status == "finished":
                    try:
                        result = fut.result()
                    except CancelledError:  # its data went with a worker: run it again
                        again.append(k)
                        continue
                    except OSError:  # the scheduler's connection closed as it came back
                        again.append(k)  # the check below says whether it is gone
                        continue
                    on_result(todo.pop(k), result)
                elif fut.status == "error" and not isinstance(fut.exception(), KilledWorker):
                    fut.result()  # the task's own error, raised here with its traceback
                else:  # cancelled, lost, or Dask gave up after killed workers
                    again.append(k)
            if not again:
                continue
            for k in again:
                tries[k] += 1
                if tries[k] > _RETRIES:
                    raise EngineLost(f"Dask lost one task {tries[k]} times on the scheduler "
                                     f"at {watch.address} (its workers died running it)")
            if watch.check() or shared_f.status in ("cancelled", "lost"):
                client.cancel(list(futures))
                futures.clear()
            else:
                for k in again:
                    submit(k)
    finally:
        with sigint_ignored(), _quiet_logs():
            if client.status == "running":
                client.cancel([*futures, *([shared_f] if shared_f is not None else [])])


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
