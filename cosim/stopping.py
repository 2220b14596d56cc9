"""Graceful stop: SIGTERM or SIGINT finish the current step, checkpoint, and exit 128+signal.

Batch schedulers send SIGTERM some time before they kill a job; a terminal sends SIGINT on
Ctrl-C. While :func:`handling` is active the first such signal only records a request; the
run loops look at :func:`requested` at their step (or epoch) boundaries, write a checkpoint
and raise :class:`Stopped`. A second one restores the default action and re-delivers
itself, so the process ends at once. A sweep passes its stop to its worker processes as
SIGUSR1 (:data:`FORWARD`), which only ever requests: a worker that also got the user's
signal directly (Ctrl-C reaches the whole process group) is not stopped twice.
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading
from collections.abc import Iterator
from typing import Any

__all__ = ["FORWARD", "Stopped", "handling", "install", "request", "requested"]

SIGNALS = (signal.SIGTERM, signal.SIGINT)
FORWARD = signal.SIGUSR1
"""What a sweep sends its workers: a stop request that never escalates."""
_state: dict[str, Any] = {"signum": None}


class Stopped(Exception):
    """A run stopped on request at ``step``; its checkpoint (if any) is written."""

    def __init__(self, signum: int, step: int, checkpointed: bool) -> None:
        # the fields are the args: SimPy re-raises a process's exception as type(e)(*e.args)
        super().__init__(signum, step, checkpointed)
        self.signum, self.step, self.checkpointed = signum, step, checkpointed

    @property
    def exit_code(self) -> int:
        return 128 + self.signum

    def __str__(self) -> str:
        name = signal.Signals(self.signum).name
        saved = "checkpoint written" if self.checkpointed else "no checkpoint (none possible)"
        return f"stopped by {name} after step {self.step}, {saved}"


def requested() -> int | None:
    """The signal number of a pending stop request, or None."""
    return _state["signum"]


def request(signum: int = signal.SIGTERM) -> None:
    """Ask the running loop to stop at its next boundary (what the first signal does)."""
    _state["signum"] = int(signum)


def _handler(signum: int, frame: Any) -> None:
    if signum == FORWARD:
        if _state["signum"] is None:
            _state["signum"] = int(signal.SIGTERM)
        return
    if _state["signum"] is not None:  # the second signal: no more grace
        signal.signal(signum, signal.SIG_DFL)
        os.kill(os.getpid(), signum)
        return
    _state["signum"] = signum


def install() -> None:
    """Turn the signals into stop requests for the rest of this process's life: a sweep's
    worker processes call it at start, so a forwarded stop that arrives between two runs
    (or before the first) is kept, not fatal. Signals held back by :func:`blocked` while
    the process was spawned are delivered now, to the handler."""
    for s in (*SIGNALS, FORWARD):
        signal.signal(s, _handler)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, (*SIGNALS, FORWARD))


@contextlib.contextmanager
def blocked() -> Iterator[None]:
    """Hold the stop signals back while worker processes are spawned.

    A child inherits the signal mask through fork and exec, so a worker starts with them
    blocked and :func:`install` unblocks them once its handlers are in place: a Ctrl-C that
    reaches the process group while a worker is still importing becomes a stop request
    there instead of a KeyboardInterrupt that kills it (a dead worker breaks the whole
    pool). This process gets whatever arrived meanwhile as soon as the block ends.
    """
    sigs = (*SIGNALS, FORWARD)
    before = signal.pthread_sigmask(signal.SIG_BLOCK, sigs)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, before)


@contextlib.contextmanager
def handling() -> Iterator[None]:
    """Turn SIGTERM/SIGINT into stop requests for the duration (main thread only)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    before = {s: signal.getsignal(s) for s in (*SIGNALS, FORWARD)}
    _state["signum"] = None
    for s in before:
        signal.signal(s, _handler)
    try:
        yield
    finally:
        for s, h in before.items():
            signal.signal(s, h)
        _state["signum"] = None
