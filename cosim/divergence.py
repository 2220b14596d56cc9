"""Divergence is a result, not a crash: a learner's non-finite number ends the run cleanly.

The lockstep loop checks every action before the task sees it and every training metric
after the step (a handful of floats: no measurable cost). The first non-finite one raises
:class:`Diverged` naming the step, the agent and the quantity; the run driver then writes
the outputs of the epochs that finished, marks ``summary.json`` with ``"status":
"diverged"`` and raises :class:`RunDiverged`, which the CLI turns into one line and exit
code 3 and a sweep records as a diverged run before going on.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["Diverged", "RunDiverged", "check_actions", "check_metrics"]


class Diverged(Exception):
    """A learner produced a non-finite number: the run cannot go on, its epochs stand."""

    def __init__(self, step: int, agent: int | None, quantity: str, value: float) -> None:
        # the fields are the args: SimPy re-raises a process's exception as type(e)(*e.args)
        super().__init__(step, agent, quantity, value)
        self.step, self.agent, self.quantity, self.value = step, agent, quantity, value

    def __str__(self) -> str:
        who = f"agent {self.agent}'s" if self.agent is not None else "the"
        return f"diverged at step {self.step}: {who} {self.quantity} is {self.value}"

    def as_dict(self) -> dict[str, Any]:
        return {
            "step": self.step,
            "agent": self.agent,
            "quantity": self.quantity,
            "value": str(self.value),
        }


class RunDiverged(Exception):
    """Raised by :func:`run_learning` after writing a diverged run's outputs."""

    def __init__(self, cause: Diverged, out: Path, epochs: int) -> None:
        self.cause, self.out, self.epochs = cause, out, epochs
        done = f"the {epochs} finished epochs are" if epochs != 1 else "the 1 finished epoch is"
        super().__init__(f"{cause}; {done} in {out}/")


def check_actions(step: int, actions: list[np.ndarray]) -> None:
    for i, a in enumerate(actions):
        if not np.isfinite(a).all():
            raise Diverged(step, i, "action", float(a[~np.isfinite(a)][0]))


def check_metrics(step: int, metrics: dict[str, float]) -> None:
    for key, value in metrics.items():
        if not math.isfinite(value):
            head, _, tail = key.rpartition("/")
            agent = int(tail) if tail.isdigit() else None
            raise Diverged(step, agent, head if agent is not None else key, value)
