"""What the lockstep loop relies on from a learner kind, as a check its author can run.

``check_learners(config)`` drives the learners of a small run through acting, policy
exchange, replay, training and a checkpoint round trip, and raises ``AssertionError``
naming the first property that does not hold. The project's own tests run it over every
registered kind.
"""

from __future__ import annotations

import io
import math
import numbers
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch

from .base import Learners
from .config import LearnerConfig

__all__ = ["check_learners"]


def _fail(what: str) -> None:
    raise AssertionError(f"learner conformance: {what}")


def _raises_value_error(fn: Any, *args: Any) -> bool:
    try:
        fn(*args)
    except ValueError:
        return True
    return False


def _build(cfg: LearnerConfig, obs: Sequence[int], act: Sequence[int], seed: int) -> Learners:
    from . import build_learners

    ln = build_learners(cfg, obs, act, seed)
    if not isinstance(ln, Learners):
        _fail(f"build_learners returned {type(ln).__name__}, not a Learners")
    return ln


def _fill(ln: Learners, rows: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    s, a = ln.state_dim, ln.action_dim
    for i in range(ln.n_agents):
        ln.store(
            i,
            rng.normal(size=(rows, s)),
            rng.uniform(-1, 1, size=(rows, a)),
            rng.normal(size=rows),
            rng.normal(size=(rows, s)),
        )


def _states(ln: Learners, rng: np.random.Generator) -> list[np.ndarray]:
    return [rng.normal(size=d).astype(np.float32) for d in ln.obs_dims]


def _script(ln: Learners, steps: int, seed: int) -> list[Any]:
    """Act, exchange the current policies, train; everything observable, in order."""
    rng = np.random.default_rng(seed)
    out: list[Any] = []
    for _ in range(steps):
        acts = ln.act(_states(ln, rng), explore=True)
        out.append([a.tobytes() for a in acts])
        d = ln.n_agents
        ln.set_peer_policies(
            [(i, j, ln.policy_params(j)) for i in range(d) for j in range(d) if i != j]
        )
        out.append(sorted(ln.train_step().items()))
        out.append([ln.policy_params(i).tobytes() for i in range(d)])
    return out


def check_learners(
    cfg: LearnerConfig,
    *,
    obs_dims: Sequence[int] = (3, 5),
    act_dims: Sequence[int] = (2, 1),
    seed: int = 0,
    steps: int = 3,
) -> None:
    """Check a learner kind the way the lockstep loop uses it (agents of unequal sizes).

    Checked: ``act`` gives one float32 action per agent, of its size, in [-1, 1], with and
    without exploration, and rejects a wrong number of states with ``ValueError``; policy
    vectors are flat float32 arrays of ``n_policy_params`` numbers; a copy set with
    ``set_peer_policy`` reads back with ``peer_policy``, and one of the wrong length is
    rejected; ``store`` fills the replay; once it holds ``learning_starts`` tuples,
    ``train_step`` returns finite floats; the same seed gives the same run; and a
    ``state_dict`` saved with ``torch.save`` and loaded with ``weights_only=True`` into a
    fresh learner continues exactly.
    """
    obs, act = tuple(obs_dims), tuple(act_dims)
    ln = _build(cfg, obs, act, seed)
    rng = np.random.default_rng(seed)
    for explore in (False, True):
        acts = ln.act(_states(ln, rng), explore=explore)
        if len(acts) != len(act):
            _fail(f"act() returned {len(acts)} actions for {len(act)} agents")
        for i, (a, dim) in enumerate(zip(acts, act, strict=True)):
            if not isinstance(a, np.ndarray) or a.dtype != np.float32 or a.shape != (dim,):
                _fail(f"act(): agent {i} needs a float32 array of shape ({dim},), got {a!r}")
            if not np.all((a >= -1.0) & (a <= 1.0)):
                _fail(f"act(): agent {i}'s action {a} is outside [-1, 1]")
    if not _raises_value_error(ln.act, _states(ln, rng)[:-1], False):
        _fail("act() with one state too few must raise ValueError")
    for i in range(ln.n_agents):
        n = ln.n_policy_params(i)
        vec = ln.policy_params(i)
        if vec.dtype != np.float32 or vec.shape != (n,):
            _fail(
                f"policy_params({i}) must be float32 of shape ({n},), got {vec.dtype} {vec.shape}"
            )
    new = (rng.normal(size=ln.n_policy_params(1)) * 0.1).astype(np.float32)
    ln.set_peer_policy(0, 1, new)
    if not np.array_equal(ln.peer_policy(0, 1), new):
        _fail("peer_policy(0, 1) does not read back what set_peer_policy(0, 1, ...) wrote")
    if not _raises_value_error(ln.set_peer_policy, 0, 1, np.zeros(new.size + 1, np.float32)):
        _fail("set_peer_policy with a vector of the wrong length must raise ValueError")

    rows = max(int(getattr(cfg, "learning_starts", 1)), int(getattr(cfg, "batch_size", 1)))
    runs = []
    for _ in range(2):
        ln = _build(cfg, obs, act, seed)
        _fill(ln, rows, seed)
        if [ln.replay_size(i) for i in range(ln.n_agents)] != [rows] * ln.n_agents:
            _fail(f"after storing {rows} tuples per agent the replay sizes are wrong")
        runs.append(_script(ln, steps, seed))
    for name, value in runs[0][1]:
        if not isinstance(value, numbers.Real) or not math.isfinite(value):
            _fail(f"train_step(): metric {name!r} must be a finite number, got {value!r}")
    if runs[0] != runs[1]:
        _fail("the same seed and calls gave different actions, metrics or policies")

    first = _build(cfg, obs, act, seed)
    _fill(first, rows, seed)
    _script(first, steps, seed)
    buf = io.BytesIO()
    torch.save(first.state_dict(), buf)
    buf.seek(0)
    resumed = _build(cfg, obs, act, seed + 1)  # a different seed: everything must come back
    resumed.load_state_dict(torch.load(buf, weights_only=True))
    if _script(resumed, steps, seed + 7) != _script(first, steps, seed + 7):
        _fail("a learner loaded from a state_dict did not continue exactly")
