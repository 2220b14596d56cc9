"""Markov games ("tasks") the co-simulation steps in lockstep.

`TaskConfig.registry` maps a YAML `kind:` to its config class ("spread", "pettingzoo");
`build_task(cfg)` turns a config into a `Task`. Importing this package needs numpy only:
PettingZoo is imported when a "pettingzoo" task is built.
"""

from __future__ import annotations

from cosim.tasks.base import StepResult, Task, TaskConfig, TaskSpec
from cosim.tasks.pettingzoo_adapter import PettingZooConfig, PettingZooTask
from cosim.tasks.spread import AUTHORS_LAYOUT, PAPER_TEXT_LAYOUT, SpreadConfig, SpreadTask

__all__ = [
    "AUTHORS_LAYOUT",
    "PAPER_TEXT_LAYOUT",
    "PettingZooConfig",
    "PettingZooTask",
    "SpreadConfig",
    "SpreadTask",
    "StepResult",
    "Task",
    "TaskConfig",
    "TaskSpec",
    "build_task",
]


def build_task(cfg: TaskConfig) -> Task:
    """Build the task a config describes (each config class knows its task)."""
    if not isinstance(cfg, TaskConfig):
        raise TypeError(f"build_task: expected a TaskConfig, got {type(cfg).__name__}")
    return cfg.build()
