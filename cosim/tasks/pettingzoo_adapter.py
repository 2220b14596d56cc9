"""Adapter: any PettingZoo ParallelEnv with Box action spaces as a lockstep `Task`.

YAML: `{kind: pettingzoo, env: "mpe2.simple_spread_v4", kwargs: {N: 2, continuous_actions: true}}`.
The module named by `env` is imported and `.parallel_env(**kwargs)` called. PettingZoo is an
optional extra, so it is imported only when a task is built, never by `cosim.tasks` itself.

Mapping onto the `Task` interface:
- agent order is `env.possible_agents`; agents may differ in observation and action sizes;
- local state = the agent's observation flattened to float32 (gymnasium's `flatten`, so a
  Discrete observation becomes one-hot);
- an action in [-1, 1]^act_dim is clipped to that box and mapped affinely onto the agent's
  Box bounds (-1 -> low, 1 -> high), then reshaped and cast to the Box's shape and dtype;
- rewards are per agent; `done` is True once any agent is terminated or truncated (a fixed
  agent axis cannot hold an agent that leaves early), or after `horizon` steps;
  `terminated` is True when any agent was terminated (not merely truncated): the learners
  then do not bootstrap beyond that step. (When one agent terminates while the others
  could go on, the episode ends for all of them as a terminal step: the approximation
  the fixed agent axis forces.) A time limit, the env's or `horizon`, is a truncation;
- `reset(rng)` seeds the env with one integer drawn from `rng`.
"""

from __future__ import annotations

import importlib
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from channels.fields import FieldError
from cosim.tasks.base import StepResult, TaskConfig, TaskSpec, check_actions, param

__all__ = ["PettingZooConfig", "PettingZooTask"]

_SEED_HIGH = 2**31 - 1


def _default_kwargs() -> dict[str, Any]:
    return {"N": 2, "continuous_actions": True}


@dataclass(frozen=True)
class PettingZooConfig(TaskConfig):
    """Config of a PettingZoo ParallelEnv task."""

    KIND = "pettingzoo"

    env: str = param(
        "mpe2.simple_spread_v4", doc="dotted module name providing parallel_env(**kwargs)"
    )
    kwargs: dict[str, Any] = field(
        default_factory=_default_kwargs, metadata={"doc": "keyword arguments for parallel_env()"}
    )
    horizon: int | None = param(
        None, doc="steps per episode; None takes the env's max_cycles", ge=1
    )

    def _check(self) -> None:
        if not self.env or self.env.startswith(".") or self.env.endswith("."):
            raise FieldError("env", f"{self.env!r} is not a dotted module name")

    def build(self) -> PettingZooTask:
        return PettingZooTask(self)


def _make_env(cfg: PettingZooConfig) -> Any:
    try:
        module = importlib.import_module(cfg.env)
    except ImportError as exc:
        raise ValueError(
            f"env: cannot import module {cfg.env!r} ({exc}); is the 'pettingzoo' extra installed?"
        ) from exc
    factory = getattr(module, "parallel_env", None)
    if not callable(factory):
        raise ValueError(f"env: module {cfg.env!r} has no parallel_env()")
    try:
        return factory(**cfg.kwargs)
    except Exception as exc:  # the env's own complaint about its arguments
        raise ValueError(
            f"kwargs: {cfg.env}.parallel_env(**{cfg.kwargs!r}) failed: {type(exc).__name__}: {exc}"
        ) from exc


def _env_max_cycles(env: Any) -> int | None:
    """The env's episode length if it exposes one (MPE: `max_cycles` on the raw env)."""
    for obj in (env, getattr(env, "unwrapped", None)):
        try:
            value = getattr(obj, "max_cycles", None)
        except Exception:  # wrappers may refuse unknown attributes
            value = None
        if isinstance(value, int) and not isinstance(value, bool) and value > 0:
            return value
    return None


class PettingZooTask:
    """A PettingZoo ParallelEnv stepped in lockstep through the `Task` interface."""

    def __init__(self, cfg: PettingZooConfig) -> None:
        self.cfg = cfg
        self.env = _make_env(cfg)
        from gymnasium import spaces  # comes with pettingzoo; imported only when building

        self.agent_ids: tuple[str, ...] = tuple(self.env.possible_agents)
        self._spaces = spaces
        self._obs_spaces = [self.env.observation_space(a) for a in self.agent_ids]
        self._act_spaces = [self.env.action_space(a) for a in self.agent_ids]
        for a, space in zip(self.agent_ids, self._act_spaces, strict=True):
            if not isinstance(space, spaces.Box):
                raise ValueError(
                    f"env: agent {a!r} of {cfg.env!r} has action space {space}, "
                    "not a Box; use continuous actions"
                )
            if not (np.all(np.isfinite(space.low)) and np.all(np.isfinite(space.high))):
                raise ValueError(
                    f"env: agent {a!r} of {cfg.env!r} has an unbounded Box "
                    f"{space}; cannot map [-1, 1] onto it"
                )
        self._low = [s.low.astype(np.float64).reshape(-1) for s in self._act_spaces]
        self._high = [s.high.astype(np.float64).reshape(-1) for s in self._act_spaces]
        self.spec = TaskSpec(
            n_agents=len(self.agent_ids),
            obs_dims=tuple(int(spaces.flatdim(s)) for s in self._obs_spaces),
            act_dims=tuple(int(np.prod(s.shape)) for s in self._act_spaces),
            horizon=self._horizon(),
        )
        self._last_obs: list[np.ndarray] = []
        self._t = 0
        self._done = True

    def _horizon(self) -> int:
        env_max = _env_max_cycles(self.env)
        if self.cfg.horizon is None:
            if env_max is None:
                raise ValueError(f"horizon: {self.cfg.env!r} exposes no max_cycles; set it")
            return env_max
        if env_max is not None and self.cfg.horizon > env_max:
            raise ValueError(f"horizon: {self.cfg.horizon} exceeds the env's max_cycles {env_max}")
        return self.cfg.horizon

    def to_env_actions(self, actions: Sequence[np.ndarray]) -> dict[str, np.ndarray]:
        """Clip each action to [-1, 1] and map it affinely onto its agent's Box."""
        clipped = check_actions(actions, self.spec.act_dims)
        out = {}
        for k, (a, space) in enumerate(zip(clipped, self._act_spaces, strict=True)):
            lo, hi = self._low[k], self._high[k]
            mapped = lo + (a + 1.0) * 0.5 * (hi - lo)
            if np.issubdtype(space.dtype, np.integer):
                mapped = np.rint(mapped)
            out[self.agent_ids[k]] = (
                np.clip(mapped, lo, hi).reshape(space.shape).astype(space.dtype)
            )
        return out

    def reset(self, rng: np.random.Generator) -> list[np.ndarray]:
        obs, _ = self.env.reset(seed=int(rng.integers(0, _SEED_HIGH)))
        self._last_obs = self._flatten(obs, [None] * self.spec.n_agents)
        self._t = 0
        self._done = False
        return list(self._last_obs)

    def step(self, actions: Sequence[np.ndarray]) -> StepResult:
        if self._done:
            raise RuntimeError("step: episode is over (or never started); call reset(rng)")
        obs, rewards, terms, truncs, _ = self.env.step(self.to_env_actions(actions))
        self._t += 1
        self._last_obs = self._flatten(obs, self._last_obs)
        r = np.array([float(rewards.get(a, 0.0)) for a in self.agent_ids], dtype=np.float64)
        terminated = any(terms.values())
        ended = terminated or any(truncs.values()) or not self.env.agents
        self._done = bool(ended or self._t >= self.spec.horizon)
        return StepResult(list(self._last_obs), r, self._done, bool(terminated))

    def close(self) -> None:
        self.env.close()

    def _flatten(self, obs: dict[str, Any], fallback: list[np.ndarray | None]) -> list[np.ndarray]:
        """Flatten each agent's observation; an agent missing from `obs` keeps `fallback`."""
        out = []
        for a, space, old in zip(self.agent_ids, self._obs_spaces, fallback, strict=True):
            if a in obs:
                out.append(np.asarray(self._spaces.flatten(space, obs[a]), dtype=np.float32))
            elif old is not None:
                out.append(old)
            else:
                raise ValueError(f"env: reset() returned no observation for agent {a!r}")
        return out
