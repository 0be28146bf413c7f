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

import multiprocessing
import os
import pickle
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures import Future, ProcessPoolExecutor
from contextlib import contextmanager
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


#: the processes of :func:`in_background` and the jobs handed to them
_BACKGROUND: ContextVar[tuple[ProcessPoolExecutor, list[Future]] | None] = ContextVar(
    "background", default=None)


@contextmanager
def in_background(workers: int, preload: Sequence[str],
                  initializer: Callable[[], None] | None = None) -> Iterator[None]:
    """Within the block, :func:`hand_over` gives jobs to ``workers`` processes started from
    the fork server (importing ``preload``, :func:`ready_context`), which run them while
    the caller goes on; on leaving, every job has run (a failed one raises here). The
    processes import the caller's main module, as spawned ones do: a script needs
    ``if __name__ == "__main__":``."""
    if workers < 1:
        raise ValueError(f"workers must be at least 1; got {workers}")
    pool = ProcessPoolExecutor(workers, mp_context=ready_context(preload),
                               initializer=initializer)
    pending: list[Future] = []
    token = _BACKGROUND.set((pool, pending))
    try:
        yield
        for job in pending:
            job.result()
    finally:
        _BACKGROUND.reset(token)
        pool.shutdown(wait=True, cancel_futures=True)


def hand_over(job: Callable[..., Any], /, *args: Any) -> bool:
    """Give ``job(*args)`` to the processes of the enclosing :func:`in_background` block;
    False (the caller runs it) outside one, or when ``job`` and ``args`` do not pickle
    (they are pickled here, so that is known now rather than when the block ends)."""
    background = _BACKGROUND.get()
    if background is None:
        return False
    try:
        blob = pickle.dumps((job, args))
    except (pickle.PicklingError, TypeError, AttributeError):
        return False
    pool, pending = background
    pending.append(pool.submit(_run_pickled, blob))
    return True


def _run_pickled(blob: bytes) -> None:
    """A background process's job: ``job(*args)`` from their pickle."""
    job, args = pickle.loads(blob)
    job(*args)
