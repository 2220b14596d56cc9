"""What the lockstep loop relies on from a task, as a check a task's author can run.

``check_task(config_or_factory)`` raises ``AssertionError`` naming the first property
that does not hold; the project's own tests run it over every registered task kind.
"""

from __future__ import annotations

import json
import math
import numbers
from collections.abc import Callable
from typing import Any

import numpy as np

from cosim.tasks.base import StepResult, Task, TaskConfig, TaskSpec

__all__ = ["check_task"]


def _fail(what: str) -> None:
    raise AssertionError(f"task conformance: {what}")


def _check_states(states: Any, spec: TaskSpec, where: str) -> list[np.ndarray]:
    if not isinstance(states, list) or len(states) != spec.n_agents:
        _fail(f"{where} must return a list of {spec.n_agents} local states, got {states!r:.80}")
    for i, (s, dim) in enumerate(zip(states, spec.obs_dims, strict=True)):
        arr = np.asarray(s)
        if arr.shape != (dim,):
            _fail(f"{where}: agent {i}'s state has shape {arr.shape}, spec says ({dim},)")
        if not np.issubdtype(arr.dtype, np.floating) or not np.all(np.isfinite(arr)):
            _fail(f"{where}: agent {i}'s state must be finite floats, got {arr!r:.80}")
    return [np.asarray(s, dtype=np.float64).copy() for s in states]


def _episode(task: Task, rng: np.random.Generator, act_rng: np.random.Generator) -> list[Any]:
    """One epoch with random actions (some outside [-1, 1]); returns everything observed."""
    spec = task.spec
    trace: list[Any] = [_check_states(task.reset(rng), spec, "reset()")]
    for t in range(1, spec.horizon + 1):
        actions = [act_rng.uniform(-1.5, 1.5, size=d) for d in spec.act_dims]
        try:
            res = task.step(actions)
        except Exception as exc:
            _fail(
                f"step() raised {type(exc).__name__}: {exc} (actions were drawn from "
                "[-1.5, 1.5]: values outside [-1, 1] are to be clipped, not rejected)"
            )
        if not isinstance(res, StepResult):
            _fail(f"step() must return a StepResult, got {type(res).__name__}")
        states = _check_states(res.next_states, spec, "step()")
        rewards = np.asarray(res.rewards)
        if rewards.shape != (spec.n_agents,) or not np.all(np.isfinite(rewards)):
            _fail(f"step(): rewards must be {spec.n_agents} finite numbers, got {rewards!r:.80}")
        score = getattr(res, "score", None)
        real = isinstance(score, numbers.Real) and not isinstance(score, bool)
        if score is not None and not (real and math.isfinite(score)):
            _fail(f"step(): score must be None or a finite number, got {score!r:.80}")
        if not isinstance(res.done, bool | np.bool_):
            _fail(f"step(): done must be a bool, got {type(res.done).__name__}")
        terminated = getattr(res, "terminated", False)
        if not isinstance(terminated, bool | np.bool_):
            _fail(f"step(): terminated must be a bool, got {type(terminated).__name__}")
        if terminated and not res.done:
            _fail("step(): terminated is True but done is False (a terminal step ends the epoch)")
        trace.append((states, rewards.astype(np.float64), bool(res.done), score))
        if res.done:
            return trace
        if t == spec.horizon:
            _fail(f"step(): done is still False after horizon = {spec.horizon} steps")
    return trace


def _same(a: list[Any], b: list[Any]) -> bool:
    def flat(trace: list[Any]) -> list[Any]:
        out: list[Any] = [x.tobytes() for x in trace[0]]
        for states, rewards, done, score in trace[1:]:
            out += [x.tobytes() for x in states] + [rewards.tobytes(), done, score]
        return out

    return flat(a) == flat(b)


def check_task(make: TaskConfig | Callable[[], Task], *, seed: int = 0, epochs: int = 2) -> None:
    """Check a task the way the lockstep loop uses it.

    ``make`` is a task config (built afresh for each trial) or a function returning a new
    task. Checked: ``spec`` is a valid :class:`TaskSpec`; ``reset`` and ``step`` return one
    finite float state per agent of the sizes in ``spec``; ``step`` returns a
    :class:`StepResult` with one finite reward per agent and a bool ``done`` that is True by
    ``spec.horizon`` steps, and a bool ``terminated`` only ever True together with ``done``;
    actions outside [-1, 1] are accepted (the task clips them); a
    wrong number of actions raises ``ValueError``; ``reset`` can be called again after
    ``done`` and the next epoch runs to ``done`` too; the same reset seed and actions give
    the same trajectory; ``close`` works. A task with ``state_dict``/``load_state_dict``
    (what the checkpoints of a learning run store, at epoch boundaries) must give a
    JSON-serialisable state, and a fresh task loaded with it must continue exactly.
    """
    factory: Callable[[], Task] = make.build if isinstance(make, TaskConfig) else make
    task = factory()
    spec = getattr(task, "spec", None)
    if not isinstance(spec, TaskSpec):
        _fail(f"task.spec must be a TaskSpec, got {type(spec).__name__}")
    traces = []
    for trial in range(2):
        task = factory() if trial else task
        rng, act_rng = np.random.default_rng(seed), np.random.default_rng(seed + 1)
        traces.append([_episode(task, rng, act_rng) for _ in range(epochs)])
        if trial == 0:
            task.reset(np.random.default_rng(seed))
            try:
                task.step([np.zeros(d) for d in spec.act_dims[:-1]])
            except ValueError:
                pass
            else:
                _fail("step() with one action too few must raise ValueError")
        task.close()
    for k, (a, b) in enumerate(zip(*traces, strict=True)):
        if not _same(a, b):
            _fail(f"epoch {k}: the same reset seed and actions gave different trajectories")
    if hasattr(task, "state_dict") and hasattr(task, "load_state_dict"):
        _check_state_round_trip(factory, seed)


def _check_state_round_trip(factory: Callable[[], Task], seed: int) -> None:
    first = factory()
    rng, act_rng = np.random.default_rng(seed), np.random.default_rng(seed + 1)
    _episode(first, rng, act_rng)
    state = first.state_dict()  # type: ignore[attr-defined]
    try:
        state = json.loads(json.dumps(state))
    except TypeError as exc:
        _fail(f"state_dict() must be JSON-serialisable: {exc}")
    resumed = factory()
    resumed.load_state_dict(state)  # type: ignore[attr-defined]
    tails = []
    for task in (first, resumed):
        rng, act_rng = np.random.default_rng(seed + 2), np.random.default_rng(seed + 3)
        tails.append(_episode(task, rng, act_rng))
    if not _same(*tails):
        _fail("a fresh task loaded with state_dict() did not continue exactly")
    first.close()
    resumed.close()
