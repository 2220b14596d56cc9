"""The task interface: what the co-simulation loop needs from a Markov game.

A task is stepped in lockstep by the co-simulation: every agent acts at every step. Local
states and actions are plain numpy vectors in a fixed agent order, so learners can stack
them on an agent axis. Actions always arrive in the learner's range [-1, 1]^act_dim (a tanh
actor plus noise); each task maps them onto its own ranges, clipping first because
exploration noise leaves that range.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, ClassVar, NamedTuple, Protocol, runtime_checkable

import numpy as np

from channels.fields import ConfigBase, param, register

__all__ = [
    "StepResult",
    "Task",
    "TaskConfig",
    "TaskSpec",
    "check_actions",
    "param",
    "step_score",
    "team_rewards",
]


@dataclass(frozen=True)
class TaskSpec:
    """Sizes the learners are built from."""

    n_agents: int
    """Number of agents D; every list below has one entry per agent, in agent order."""
    obs_dims: tuple[int, ...]
    """Length of each agent's local state vector."""
    act_dims: tuple[int, ...]
    """Length of each agent's action vector."""
    horizon: int
    """Steps per epoch (episode); `done` is True on the last one."""

    def __post_init__(self) -> None:
        if self.n_agents < 1:
            raise ValueError(f"n_agents: must be >= 1, got {self.n_agents}")
        for name in ("obs_dims", "act_dims"):
            dims = getattr(self, name)
            if len(dims) != self.n_agents:
                raise ValueError(f"{name}: needs {self.n_agents} entries, got {len(dims)}")
            if any(d < 1 for d in dims):
                raise ValueError(f"{name}: every entry must be >= 1, got {dims}")
        if self.horizon < 1:
            raise ValueError(f"horizon: must be >= 1, got {self.horizon}")


class StepResult(NamedTuple):
    """What one lockstep step returns."""

    next_states: list[np.ndarray]
    """Local states after the step, float32, one per agent."""
    rewards: np.ndarray
    """Rewards earned by the step, shape [D], float64."""
    done: bool
    """True when the epoch/episode ended with this step, for whatever reason (a terminal
    state, the task's time limit, the horizon); the caller then calls reset()."""
    terminated: bool = False
    """True when the step reached a terminal state of the game: nothing is earned after it,
    so a learner must not bootstrap a value beyond it. An episode cut off by a time limit
    (truncation, the paper's fixed horizon) has ``done`` without ``terminated``."""
    score: float | None = None
    """The step's team score, what training curves, evaluations, baselines and reports
    average; None: the mean of ``rewards``. A task whose learning rewards are shaped per agent
    (difference rewards) sets it, so shaped runs are scored like every other run."""


def team_rewards(res: StepResult) -> np.ndarray:
    """What reports average for this step, per agent [D] (float64): the rewards, or the
    score for every agent where the task sets one (see ``StepResult.score``)."""
    rewards = np.asarray(res.rewards, np.float64)
    score = getattr(res, "score", None)
    return rewards if score is None else np.full(rewards.shape, float(score))


def step_score(res: StepResult) -> float:
    """The number a step contributes to a reported reward: the mean of its team rewards."""
    return float(np.mean(team_rewards(res)))


@runtime_checkable
class Task(Protocol):
    """A Markov game stepped in lockstep by all agents."""

    spec: TaskSpec

    def reset(self, rng: np.random.Generator) -> list[np.ndarray]:
        """Start an epoch; all randomness comes from `rng`. Returns the local states."""
        ...

    def step(self, actions: Sequence[np.ndarray]) -> StepResult:
        """Apply one action per agent, each in [-1, 1]^act_dim."""
        ...

    def close(self) -> None:
        """Release resources (e.g. an external env)."""
        ...


@dataclass(frozen=True)
class TaskConfig(ConfigBase):
    """Base of all task configs; subclasses set KIND and register themselves.

    `TaskConfig.registry[kind]` is the config class for a YAML `kind:` key. Subclasses are
    frozen dataclasses of the config kit (:mod:`channels.fields`): fields declared with
    `param`, cross-field rules in `_check`.
    """

    KIND: ClassVar[str] = ""
    registry: ClassVar[dict[str, type[TaskConfig]]] = {}

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        kind = cls.__dict__.get("KIND")
        if not kind:
            return
        register(TaskConfig.registry, kind, cls)

    def build(self) -> Task:
        """Construct the task this config describes."""
        raise NotImplementedError(f"{type(self).__name__} does not build a task")


def check_actions(actions: Sequence[np.ndarray], act_dims: tuple[int, ...]) -> list[np.ndarray]:
    """Validate one action per agent and clip each to [-1, 1]; returns float64 copies."""
    if len(actions) != len(act_dims):
        raise ValueError(f"actions: expected {len(act_dims)} actions, got {len(actions)}")
    out = []
    for i, (a, dim) in enumerate(zip(actions, act_dims, strict=True)):
        arr = np.asarray(a, dtype=np.float64).reshape(-1)
        if arr.shape != (dim,):
            raise ValueError(f"actions[{i}]: expected {dim} numbers, got shape {np.shape(a)}")
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"actions[{i}]: contains non-finite values {arr}")
        out.append(np.clip(arr, -1.0, 1.0))
    return out
