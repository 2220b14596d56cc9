"""The one loop of every run: advance to the next stop, checkpoint when due, stop when asked.

A network-only run and a learning run differ only in what they do between two stops, which
each describes as a :class:`Stretches`: a network-only run advances its network to the next
of a hundred progress marks and its checkpoint steps; a learning run acts, runs the step's
slots and trains, one step per stretch (a network-only run is the case where acting and
training do nothing), and may checkpoint or stop only where an epoch ends.
"""

from __future__ import annotations

import time
from collections.abc import Iterable
from pathlib import Path
from typing import Protocol

from cosim import stopping
from cosim.progress import Progress
from cosim.stopping import Stopped

__all__ = ["Stretches", "drive"]


class Stretches(Protocol):
    """A run as the driver sees it."""

    steps_done: int

    def stops(self, steps: int) -> Iterable[int]:
        """The step counts to advance to, in order, ending with ``steps``."""
        ...

    def advance(self, step: int) -> None:
        """Run from ``steps_done`` to ``step`` (``steps_done`` is ``step`` afterwards)."""
        ...

    def at_boundary(self) -> bool:
        """Whether a checkpoint or a stop may be taken here (a learning run: an epoch end)."""
        ...

    def checkpoint_due(self, step: int, steps: int) -> bool:
        """Whether the run's checkpoint schedule asks for one at this boundary."""
        ...

    def save_checkpoint(self, path: Path) -> None: ...

    def bar_text(self) -> str:
        """What the progress bar shows beside the step count."""
        ...

    def finish(self) -> None:
        """Close the run after its last stretch (resolve what is still in the air)."""
        ...


def drive(
    run: Stretches,
    steps: int,
    label: str,
    *,
    progress: bool | None = None,
    checkpoint: Path | None = None,
    stop_path: Path | None = None,
) -> float:
    """Run ``run`` to ``steps``; returns the seconds it took.

    ``checkpoint``: where due checkpoints go (None: none). ``stop_path``: where a stop request
    (SIGTERM, SIGINT) writes one before :class:`Stopped` is raised (None: it stops without).
    """
    t0 = time.perf_counter()
    with Progress(steps, label, enabled=progress) as bar:
        bar.update(run.steps_done)
        for step in run.stops(steps):
            run.advance(step)
            if run.at_boundary():
                if checkpoint is not None and run.checkpoint_due(step, steps):
                    run.save_checkpoint(checkpoint)
                signum = stopping.requested()
                if signum is not None and step < steps:
                    if stop_path is not None:
                        run.save_checkpoint(stop_path)
                    raise Stopped(signum, step, stop_path is not None)
            bar.update(step, run.bar_text())
    run.finish()
    return time.perf_counter() - t0
