"""Keep freed tensor memory in the process heap (glibc), so that a training step's large
temporaries do not cost page faults every time they are made.

A batched training step allocates and frees the same large temporaries on every step (an
entity actor's attention scores for all towers are megabytes). glibc serves blocks above
its mmap threshold with fresh ``mmap`` calls and gives the heap's free top back to the
system above its trim threshold, so each new temporary starts as untouched pages, and
the kernel zeroes every page at its first write. Raising both thresholds keeps the freed
blocks for reuse. The numbers computed are unchanged: only where the memory comes from.

``COSIM_HEAP=system`` leaves the allocator as the C library set it (for comparison).
Elsewhere than glibc on Linux this does nothing.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import sys

__all__ = ["HEAP_ENV", "heap_mode", "keep_freed_memory"]

HEAP_ENV = "COSIM_HEAP"
_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3
_TRIM_BYTES = 1 << 30  # give free heap back to the system only beyond 1 GiB
_MMAP_BYTES = 32 << 20  # glibc's largest mmap threshold on 64-bit: bigger blocks still map

_state: dict[str, str] = {}


def keep_freed_memory() -> str:
    """Set the thresholds once per process; returns the mode in effect: ``kept`` (set),
    ``system`` (asked for by ``COSIM_HEAP=system``) or ``unavailable`` (not glibc)."""
    if "mode" in _state:
        return _state["mode"]
    want = os.environ.get(HEAP_ENV, "kept").strip().lower()
    if want not in ("kept", "system"):
        raise ValueError(f"{HEAP_ENV}: expected 'kept' or 'system', got {want!r}")
    mode = want
    if want == "kept":
        libc = _glibc()
        ok = libc is not None and all(
            libc.mallopt(opt, val) == 1
            for opt, val in ((_M_TRIM_THRESHOLD, _TRIM_BYTES), (_M_MMAP_THRESHOLD, _MMAP_BYTES))
        )
        mode = "kept" if ok else "unavailable"
    _state["mode"] = mode
    return mode


def heap_mode() -> str:
    """The mode this process runs with (``not set`` before :func:`keep_freed_memory`)."""
    return _state.get("mode", "not set")


def _glibc() -> ctypes.CDLL | None:
    if not sys.platform.startswith("linux"):
        return None
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        libc.gnu_get_libc_version  # noqa: B018 - present in glibc only (not musl)
    except (OSError, AttributeError):
        return None
    libc.mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    libc.mallopt.restype = ctypes.c_int
    return libc
