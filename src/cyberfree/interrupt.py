"""Ctrl-C: an interrupt that says what was kept, and shutdowns a second Ctrl-C cannot cut.

A long command (a sweep, a reproduction) turns ``KeyboardInterrupt`` into
:class:`Interrupted`, whose message tells the user what is on disk and how to go on; the
command line prints that one line and exits 130, the shell's code for SIGINT. Python
swallows a ``KeyboardInterrupt`` raised inside a finaliser (it prints "Exception ignored in
…" and goes on), so a long loop also notes Ctrl-C and looks at the note between its steps;
a Ctrl-C that lands in an object's ``__del__`` is only noted.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager

__all__ = ["Interrupted", "EXIT_INTERRUPTED", "interrupts_noted", "raise_if_interrupted",
           "sigint_ignored"]

#: exit code of a command stopped by Ctrl-C (128 + SIGINT)
EXIT_INTERRUPTED = 130


class Interrupted(KeyboardInterrupt):
    """Ctrl-C, with one line saying what was kept and how to resume."""


_noted = threading.Event()


@contextmanager
def interrupts_noted() -> Iterator[None]:
    """Ctrl-C acts as before (the handler in place runs) and is also noted while the block
    runs, so that one landing in a finaliser, where Python swallows the
    ``KeyboardInterrupt``, still stops the block at its next :func:`raise_if_interrupted`.
    In a thread other than the main one, or where SIGINT is ignored, nothing changes."""
    before = signal.getsignal(signal.SIGINT)
    if threading.current_thread() is not threading.main_thread() or not callable(before):
        yield
        return

    def note(signum, frame):
        _noted.set()
        if not _in_finaliser(frame):  # there, Python would print it and go on
            before(signum, frame)

    _noted.clear()
    signal.signal(signal.SIGINT, note)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, before)
        _noted.clear()


def _in_finaliser(frame) -> bool:
    """Whether ``frame`` runs inside an object's ``__del__`` (a garbage-collected Dask
    future's, say), where a raised ``KeyboardInterrupt`` is printed as "Exception ignored"
    with its traceback: there Ctrl-C is only noted, for the next check."""
    while frame is not None:
        if frame.f_code.co_name == "__del__":
            return True
        frame = frame.f_back
    return False


def raise_if_interrupted() -> None:
    """``KeyboardInterrupt`` if Ctrl-C came during :func:`interrupts_noted`'s block (a loop
    calls this between its steps)."""
    if _noted.is_set():
        raise KeyboardInterrupt


@contextmanager
def sigint_ignored() -> Iterator[None]:
    """SIGINT ignored while the block runs (a shutdown or a clean-up must finish); in a
    thread other than the main one, where handlers cannot change, nothing changes."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)

