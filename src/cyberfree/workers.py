"""Worker processes that start ready: a fork server that imported the callers' modules once.

A spawned worker imports what it needs itself (matplotlib and the plot modules are about
2 s of CPU); forked from a server that imported them once, it starts with them loaded. The
server is a fresh single-threaded process, so forking from it is safe whatever threads the
caller runs.
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Sequence
from multiprocessing import forkserver
from multiprocessing.context import BaseContext

__all__ = ["ready_context"]


def ready_context(preload: Sequence[str]) -> BaseContext:
    """The context to start workers in: the fork server, started now and importing
    ``preload`` while the caller goes on, where the platform has one; spawn elsewhere.

    Call it as early as possible (the first worker waits for the server's imports). The
    server is one per process: a later call's ``preload`` applies only if none runs yet.
    """
    if "forkserver" not in multiprocessing.get_all_start_methods():
        return multiprocessing.get_context("spawn")
    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(list(preload))
    forkserver.ensure_running()
    return ctx
