"""A small terminal progress bar (stderr, only on a terminal; silent in CI and pipes)."""

from __future__ import annotations

import sys
import time
from typing import TextIO


class Progress:
    """``with Progress(total, "run") as bar: bar.update(done)``; draws at most 10 times/s."""

    def __init__(
        self, total: int, label: str, *, enabled: bool | None = None, stream: TextIO | None = None
    ) -> None:
        self.total = max(1, int(total))
        self.label = label
        self.stream = stream or sys.stderr
        self.enabled = Progress.shows(enabled, self.stream)
        self.start = time.perf_counter()
        self._last = 0.0
        self.done = 0
        self.extra = ""

    @staticmethod
    def shows(enabled: bool | None, stream: TextIO | None = None) -> bool:
        """Whether a bar with this ``enabled`` setting would draw (for other notices)."""
        return (stream or sys.stderr).isatty() if enabled is None else enabled

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc: object) -> None:
        if self.enabled:
            self._draw(force=True)
            self.stream.write("\n")
            self.stream.flush()

    def update(self, done: int, extra: str = "") -> None:
        self.done = done
        self.extra = extra
        if self.enabled:
            self._draw()

    def _draw(self, force: bool = False) -> None:
        now = time.perf_counter()
        if not force and now - self._last < 0.1:
            return
        self._last = now
        frac = min(1.0, self.done / self.total)
        elapsed = now - self.start
        eta = elapsed * (1 - frac) / frac if frac > 0 else float("nan")
        width = 30
        bar = "#" * int(frac * width) + "-" * (width - int(frac * width))
        eta_txt = f"{eta:6.0f}s left" if eta == eta else "   ? left"
        self.stream.write(
            f"\r{self.label} [{bar}] {frac * 100:5.1f}% {self.done}/{self.total} "
            f"{elapsed:6.1f}s {eta_txt} {self.extra}"
        )
        self.stream.flush()
