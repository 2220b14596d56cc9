"""Stop signals that reach a sweep worker while it is still starting are kept, not fatal."""

from __future__ import annotations

import multiprocessing
import os
import signal
import threading
import time

from cosim import stopping


def _slow_start(ready: object, result: object) -> None:
    """A worker whose imports take a while: it installs the handlers only after 1 s."""
    ready.set()  # type: ignore[attr-defined]
    time.sleep(1.0)  # a SIGINT arrives here, before the handlers exist
    stopping.install()
    result.value = stopping.requested() or 0  # type: ignore[attr-defined]


def test_a_signal_during_a_workers_start_is_a_stop_request_there() -> None:
    ctx = multiprocessing.get_context("spawn")
    ready, result = ctx.Event(), ctx.Value("i", -1)
    with stopping.blocked():
        proc = ctx.Process(target=_slow_start, args=(ready, result))
        proc.start()
    assert ready.wait(60)
    os.kill(proc.pid, signal.SIGINT)
    proc.join(60)
    assert proc.exitcode == 0  # not killed by a KeyboardInterrupt
    assert result.value == signal.SIGINT


def test_the_parent_gets_what_arrived_while_blocked() -> None:
    mask = signal.pthread_sigmask(signal.SIG_BLOCK, ())
    with stopping.handling():
        with stopping.blocked():
            # to this thread: a process-directed signal may go to any thread not blocking it
            signal.pthread_kill(threading.get_ident(), signal.SIGTERM)
            time.sleep(0.05)
            assert stopping.requested() is None  # held back
        assert stopping.requested() == signal.SIGTERM  # delivered when the block ended
    assert signal.pthread_sigmask(signal.SIG_BLOCK, ()) == mask  # the mask is restored
