"""Noise-free evaluation of any learners on a task, and the baselines read beside them.

``episode_rewards`` is the one evaluation loop: the lockstep's periodic evaluation, the
baselines and the post-hoc evaluation of a finished run's learners all use it (and
``step_rewards``, the same episodes step by step), so their numbers are measured the same
way. The baselines are

- ``random``: uniform actions (the ``random`` learner);
- ``stand still``: the ``scripted`` constant action (0.001, 0) (every heading stays +x);
- ``best constant``: the best constant action over a grid of sizes and two directions;
- ``nearest landmark``: the ``scripted`` greedy rule (spread tasks only);
- ``own landmark``: the ``scripted`` fixed assignment, agent i to landmark i (spread tasks
  with several agents);
- ``greedy match``: the ``scripted`` greedy matching of agents to landmarks, worked out by
  every agent from where all of them are (spread tasks with several agents): the split
  chosen by the state, which a fixed assignment cannot match.

They share their episodes: every policy is scored on the same draws of agents and
landmarks (``baseline_rng``), so differences between them are not sampling noise of the
episodes. Fixed policies give the same reward with or without exploration, so a baseline
line sits as well beside a train-reward curve as beside an eval-reward curve (``random``
excepted only in that its eval and train draws differ, not its expectation).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from cosim.tasks.base import step_score

__all__ = [
    "BASELINE_EPISODES",
    "baseline_configs",
    "baseline_rng",
    "baseline_step_rewards",
    "constant_grid",
    "episode_rewards",
    "measure_baselines",
    "step_rewards",
]

BASELINE_EPISODES = 500
"""Episodes per baseline in reports: the standard error of a mean is then about 0.005."""
GRID_EPISODES = 50
"""Episodes per candidate of the best-constant search (then re-scored on all episodes)."""
STAND_STILL = (0.001, 0.0)


def _play(
    task: Any, learners: Any, episodes: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Mean reward over the agents at each step of ``episodes`` noise-free episodes
    [episodes, horizon] (NaN after an early end) and each episode's length."""
    horizon = task.spec.horizon
    out = np.full((episodes, horizon), np.nan, dtype=np.float64)
    lengths = np.zeros(episodes, dtype=np.int64)
    for k in range(episodes):
        states = task.reset(rng)
        for t in range(horizon):
            res = task.step(learners.act(states, explore=False))
            out[k, t] = step_score(res)
            lengths[k] = t + 1
            states = res.next_states
            if res.done:
                break
    return out, lengths


def episode_rewards(
    task: Any, learners: Any, episodes: int, rng: np.random.Generator
) -> np.ndarray:
    """Mean per-step reward of each of ``episodes`` noise-free episodes (``explore=False``)."""
    per_step, lengths = _play(task, learners, episodes, rng)
    return np.array([float(np.mean(r[:n])) for r, n in zip(per_step, lengths, strict=True)])


def step_rewards(task: Any, learners: Any, episodes: int, rng: np.random.Generator) -> np.ndarray:
    """The rewards ``episode_rewards`` averages, step by step: [episodes, horizon], NaN
    after an episode that ended early."""
    return _play(task, learners, episodes, rng)[0]


def baseline_rng(seed: int) -> np.random.Generator:
    """The episodes every baseline (and a post-hoc evaluation) is scored on."""
    return np.random.default_rng([int(seed), 0xBA5E])


def _score(
    task_cfg: Any, learner_cfg: Any, episodes: int, seed: int, by_step: bool = False
) -> np.ndarray:
    from cosim.tasks import build_task
    from learners import build_learners

    task = build_task(task_cfg)
    try:
        ln = build_learners(learner_cfg, task.spec.obs_dims, task.spec.act_dims, seed)
        play = step_rewards if by_step else episode_rewards
        return play(task, ln, episodes, baseline_rng(seed))
    finally:
        task.close()


def _landmark_policy(task_cfg: Any, policy: str) -> tuple[Any, Any]:
    """(task, scripted ``policy`` config) for a spread task. The task's local state gains
    the components the policy reads where it lacks them (a fixed policy's reward does not
    depend on what else the agents observe)."""
    from cosim.tasks.spread import AUTHORS_LAYOUT
    from learners.config import MATCHING_POLICIES, ScriptedConfig

    if task_cfg.column_of("landmarks") is None:
        task_cfg = dataclasses.replace(task_cfg, observation=AUTHORS_LAYOUT + task_cfg.observation)
    if policy in MATCHING_POLICIES and task_cfg.column_of("others") is None:
        task_cfg = dataclasses.replace(task_cfg, observation=(*task_cfg.observation, "others"))
    cfg = ScriptedConfig(
        policy=policy,
        n_landmarks=task_cfg.n_landmarks,
        landmark_offset=int(task_cfg.column_of("landmarks") or 0),
        gain=1.0 / task_cfg.max_displacement,
        others_offset=int(task_cfg.column_of("others") or 0),
    )
    return task_cfg, cfg


def constant_grid(act_dim: int = 2) -> list[tuple[float, ...]]:
    """Candidate constant actions: 6 sizes along +x and along the +x+y diagonal.

    Two directions suffice for tasks symmetric under the square's rotations and
    reflections, as the spread task is (agents and landmarks uniform in the square).
    """
    out = []
    for size in (0.001, 0.01, 0.03, 0.1, 0.3, 1.0):
        for ang in (0.0, math.pi / 4):
            a = [round(size * math.cos(ang), 12), round(size * math.sin(ang), 12)]
            out.append(tuple(a + [0.0] * (act_dim - 2)) if act_dim >= 2 else (size,))
    return list(dict.fromkeys(out))


def _act_dim(task_cfg: Any) -> int:
    """The largest action size of the task's agents."""
    task = task_cfg.build()
    try:
        return max(task.spec.act_dims)
    finally:
        task.close()


def baseline_configs(task_cfg: Any) -> dict[str, tuple[Any, Any]]:
    """label -> (task config, learner config) of the fixed baselines of a task."""
    from cosim.tasks.spread import SpreadConfig
    from learners import RandomConfig
    from learners.config import ScriptedConfig

    act_dim = _act_dim(task_cfg)
    still = STAND_STILL + (0.0,) * max(0, act_dim - 2) if act_dim >= 2 else STAND_STILL[:1]
    out: dict[str, tuple[Any, Any]] = {
        "random": (task_cfg, RandomConfig()),
        "stand still": (task_cfg, ScriptedConfig(policy="constant", action=still)),
    }
    if not isinstance(task_cfg, SpreadConfig):
        return out
    out["nearest landmark"] = _landmark_policy(task_cfg, "nearest_landmark")
    if task_cfg.n_agents > 1:  # an assignment, fixed or by the state, needs several agents
        out["own landmark"] = _landmark_policy(task_cfg, "own_landmark")
        out["greedy match"] = _landmark_policy(task_cfg, "greedy_match")
    return out


def measure_baselines(
    task_cfg: Any,
    episodes: int = BASELINE_EPISODES,
    seed: int = 0,
    grid_episodes: int = GRID_EPISODES,
) -> dict[str, dict[str, Any]]:
    """label -> {reward (mean per-step, over episodes), std (over episodes), episodes,
    action (constant ones)} of every baseline of ``task_cfg``; ``grid_episodes = 0``
    skips the best-constant search."""
    from learners.config import ScriptedConfig

    out: dict[str, dict[str, Any]] = {}
    for label, (tcfg, lcfg) in baseline_configs(task_cfg).items():
        r = _score(tcfg, lcfg, episodes, seed)
        out[label] = {"reward": float(r.mean()), "std": float(r.std(ddof=1)), "episodes": episodes}
        if isinstance(lcfg, ScriptedConfig) and lcfg.policy == "constant":
            out[label]["action"] = list(lcfg.action)
    if grid_episodes > 0:
        scores = {
            a: float(_score(task_cfg, ScriptedConfig(action=a), grid_episodes, seed).mean())
            for a in constant_grid(_act_dim(task_cfg))
        }
        best = max(scores, key=lambda a: scores[a])
        r = _score(task_cfg, ScriptedConfig(action=best), episodes, seed)
        out["best constant"] = {
            "reward": float(r.mean()),
            "std": float(r.std(ddof=1)),
            "episodes": episodes,
            "action": list(best),
        }
    return out


def baseline_step_rewards(task_cfg: Any, episodes: int, seed: int = 0) -> dict[str, np.ndarray]:
    """label -> :func:`step_rewards` of each fixed baseline of ``task_cfg`` (the best
    constant's grid search left out) on the baselines' episodes."""
    return {
        label: _score(tcfg, lcfg, episodes, seed, by_step=True)
        for label, (tcfg, lcfg) in baseline_configs(task_cfg).items()
    }
