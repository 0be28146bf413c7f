"""Worker processes that start ready: a fork server that imported the callers' modules once;
and work handed to such processes while the caller goes on (:func:`in_background`).

A spawned worker imports what it needs itself (matplotlib and the plot modules are about
2 s of CPU, Dask and the scoring code about 1.3 s); forked from a server that imported them
once, it starts with them loaded. The server is a fresh single-threaded process, so forking
from it is safe whatever threads the caller runs. It is one per process and its
environment is every worker's: a caller that needs other variables than the running
server's (one kernel thread per worker, say) gets spawned workers instead.
"""

from __future__ import annotations

import itertools
import math
import multiprocessing
import os
import pickle
import queue
import threading
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from contextlib import contextmanager, suppress
from contextvars import ContextVar
from multiprocessing import forkserver
from multiprocessing.context import BaseContext
from typing import Any

__all__ = ["environment", "hand_over", "in_background", "ready_context"]

#: the environment the running fork server was started with (None: no server started here)
_server_env: dict[str, str] | None = None


@contextmanager
def environment(values: Mapping[str, str]) -> Iterator[None]:
    """``os.environ`` with ``values`` set, restored afterwards (a process started within
    the block inherits them)."""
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


def ready_context(preload: Sequence[str], env: Mapping[str, str] | None = None
                  ) -> BaseContext:
    """The context to start workers in: the fork server, started now with ``env`` set and
    importing ``preload`` while the caller goes on, where the platform has one; spawn
    elsewhere, and where the server already runs with other values of ``env``.

    Call it as early as possible (the first worker waits for the server's imports). The
    server is one per process: a later call's ``preload`` applies only if none runs yet.
    """
    global _server_env
    if "forkserver" not in multiprocessing.get_all_start_methods():
        return multiprocessing.get_context("spawn")
    wanted = dict(env or {})
    if _server_env is not None and any(_server_env.get(k) != v for k, v in wanted.items()):
        return multiprocessing.get_context("spawn")
    ctx = multiprocessing.get_context("forkserver")
    if _server_env is None:
        with environment(wanted):
            ctx.set_forkserver_preload(list(preload))
            forkserver.ensure_running()
            _server_env = dict(os.environ)
    return ctx


class _Background:
    """The processes of an :func:`in_background` block, the jobs waiting for them
    (heaviest first, then in the order handed over) and the first failure."""

    def __init__(self, workers: int, preload: Sequence[str],
                 initializer: Callable[[], None] | None) -> None:
        self.pool = ProcessPoolExecutor(workers, mp_context=ready_context(preload),
                                        initializer=initializer)
        self.waiting: queue.PriorityQueue[tuple[float, int, bytes | None]] = (
            queue.PriorityQueue())
        self.order = itertools.count()
        self.failures: list[BaseException] = []
        # one feeder a process: each hands the heaviest waiting job to the pool when its
        # last one is done, so a job handed over late but heavy is not drawn last
        self.feeders = [threading.Thread(target=self._feed, daemon=True)
                        for _ in range(workers)]
        for feeder in self.feeders:
            feeder.start()

    def put(self, blob: bytes, weight: float) -> None:
        self.waiting.put((-float(weight), next(self.order), blob))

    def _feed(self) -> None:
        while (blob := self.waiting.get()[2]) is not None:
            try:
                self.pool.submit(_run_pickled, blob).result()
            except BaseException as exc:  # noqa: BLE001 -- raised by close()
                self.failures.append(exc)

    def close(self, finish: bool) -> None:
        """Run every waiting job (``finish``) or drop them; stop the processes."""
        if not finish:
            with suppress(queue.Empty):
                while True:
                    self.waiting.get_nowait()
        for _ in self.feeders:
            self.waiting.put((math.inf, next(self.order), None))
        for feeder in self.feeders:
            feeder.join()  # each waits for the job it handed over: none is left pending
        self.pool.shutdown(wait=True)
        if finish and self.failures:
            raise self.failures[0]


#: the :class:`_Background` of the innermost :func:`in_background` block
_BACKGROUND: ContextVar[_Background | None] = ContextVar("background", default=None)


@contextmanager
def in_background(workers: int, preload: Sequence[str],
                  initializer: Callable[[], None] | None = None) -> Iterator[None]:
    """Within the block, :func:`hand_over` gives jobs to ``workers`` processes started from
    the fork server (importing ``preload``, :func:`ready_context`), which run them while
    the caller goes on, the heaviest waiting job first; on leaving, every job has run (a
    failed one raises here). The processes import the caller's main module, as spawned
    ones do: a script needs ``if __name__ == "__main__":``."""
    if workers < 1:
        raise ValueError(f"workers must be at least 1; got {workers}")
    background = _Background(workers, preload, initializer)
    token = _BACKGROUND.set(background)
    finish = False
    try:
        yield
        finish = True
    finally:
        _BACKGROUND.reset(token)
        background.close(finish)


def hand_over(job: Callable[..., Any], /, *args: Any, weight: float = 1.0) -> bool:
    """Give ``job(*args)`` to the processes of the enclosing :func:`in_background` block;
    False (the caller runs it) outside one, or when ``job`` and ``args`` do not pickle
    (they are pickled here, so that is known now rather than when the block ends).
    ``weight``: the job's cost relative to others (about its seconds of CPU): waiting jobs
    run heaviest first, so the block ends on light ones rather than one process alone on
    a heavy job handed over late."""
    background = _BACKGROUND.get()
    if background is None:
        return False
    try:
        blob = pickle.dumps((job, args))
    except (pickle.PicklingError, TypeError, AttributeError):
        return False
    background.put(blob, weight)
    return True


def _run_pickled(blob: bytes) -> None:
    """A background process's job: ``job(*args)`` from their pickle."""
    job, args = pickle.loads(blob)
    job(*args)
