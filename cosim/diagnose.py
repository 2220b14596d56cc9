"""``cosim diagnose DIR``: why a spread-task policy scores what it scores.

For each finished run of a spread task with an actor-critic learner, the run's final
learners act noise-free on the baselines' episodes (:func:`cosim.evaluation.baseline_rng`)
and this module measures:

- the two factors of the reward: ``coverage`` = mean exp(-mean closest distance) and
  ``angle`` = mean angle between the agents' headings (rad), ``angle_factor`` = mean
  exp(-angle);
- the action geometry: mean ``|a|``, the fraction of action numbers at the tanh's flat
  part (``saturated``: |a_k| > 0.99), the mean tanh slope ``1 - a_k^2`` (how much of the
  critic's gradient reaches the actor's last layer; NaN for ``actor_output: clip``, whose
  slope is 1 inside the box and whose edge share is ``saturated``), and how concentrated the action
  directions are (``direction_R``: the mean resultant length over all agents and steps, 1
  for one fixed direction) and their mean direction in degrees;
- the critic's view: ``q`` = mean Q_i(s, mu(s)) at the first step of an episode beside
  ``mc_return``, the discounted return the policy really collects from there (the 25
  steps, then the last reward held, as the critic bootstraps through the horizon; of each
  agent's own reward, what its critic learns: the team's, or its difference reward);
  ``q_slow`` and ``mc_slow`` the same for a first action shrunk to length ``SLOW`` in
  the policy's own directions (then the policy), which keeps the headings aligned while
  hardly moving; and ``q_radial``: the critic's derivative along a_i / |a_i| (negative:
  it wants smaller moves);
- where the policy stops: ``end_distance``, the mean over landmarks of the closest agent's
  distance at an episode's end, and ``reach_q_gain`` / ``reach_mc_gain``: at step
  ``horizon - REACH_BEFORE_END`` every agent is sent onto its nearest landmark (the
  greedy rule's action, clipped to the action box; then the policy again), and these are
  what the critics (mean over agents) and the true discounted return from that step say
  the move is worth over the policy's own action. A policy that settles short of the
  landmarks while ``reach_q_gain`` <= 0 < ``reach_mc_gain`` is held there by its critic,
  which has only seen the small exploring moves made where the policy rests;
- who covers which (as many landmarks as agents, at most ``ASSIGNMENT_MAX_AGENTS``; NaN
  otherwise): an episode's end assignment is each agent's closest landmark at its end;
  ``assignments`` counts the distinct end assignments, ``top_assignment_share`` is the share
  of episodes ending in the most common one (1: a fixed assignment, as ``own_landmark``'s,
  whatever the start), and ``matched_share`` the share ending in the assignment of least
  total distance from the start positions (what a state-dependent split aims at; a fixed
  one matches it in about 1 of D! episodes);
- the split against the way there: ``end_split_flown`` is the reward of each episode's end
  assignment flown straight from the episode's start (every agent's move clipped per axis
  toward its end landmark, the flight of ``own_landmark``, which no policy can beat for a
  given split). Below it by what the policy loses on the way and where it stops; above
  ``own_landmark``'s reward where its split is better than a fixed one.
  ``least_split_flown`` is the same flight of the least-distance assignment at the start
  (NaN where ``matched_share`` is): a reference for what a state-dependent split can be
  worth. It is not a baseline policy, but it is within the agents' reach: with the
  observation ``[landmarks, others]`` each of them sees the whole configuration.

- how fast the agents get there (:func:`arrival_measures`): ``arrived`` is the share of
  agents that come within ``ARRIVAL_TOL`` (per axis) of their end landmark before the
  episode ends, ``arrival_steps`` the mean step at which they do, ``arrival_fewest`` the
  fewest steps that could take with per-axis moves of at most ``max_displacement`` (the
  straight flight's), ``arrival_late`` the mean difference, and ``speed_before_arrival``
  the mean of max_k |a_k| over the steps before arrival (1: full speed on an axis, as the
  straight flight flies).

``rewards_by_step`` (``cosim diagnose --by-step FILE``) is the reward at each step of an
episode, for every run with learners (any task, any learner) and for its task's fixed
baselines, on the same episodes: where in an episode a policy gains or loses against them
(the way there, or where it stops).
"""

from __future__ import annotations

import functools
import itertools
import math
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from cosim.configload import ConfigError
from cosim.tasks.base import step_score
from cosim.tasks.spread import agent_landmark_distances

__all__ = [
    "arrival_measures",
    "assignment_measures",
    "closest_landmarks",
    "diagnose_run",
    "diagnose_sweep",
    "fly_split",
    "least_distance_assignment",
    "plot_rewards_by_step",
    "returns_from",
    "rewards_by_step",
]

SATURATED = 0.99
SLOW = 0.01
"""Length of the shrunk first action of ``q_slow`` / ``mc_slow``."""
REACH_BEFORE_END = 10
"""Steps before an episode's end at which ``reach_*`` sends the agents onto the landmarks."""
ASSIGNMENT_MAX_AGENTS = 8
"""Most agents whose least-distance assignment is found by enumeration (8! = 40,320)."""
ARRIVAL_TOL = 0.05
"""Per-axis distance to its end landmark at which an agent counts as arrived."""


@functools.cache
def _permutations(n: int) -> np.ndarray:
    return np.array(list(itertools.permutations(range(n))), dtype=np.intp)


def least_distance_assignment(agents: np.ndarray, landmarks: np.ndarray) -> tuple[int, ...]:
    """The landmark of each agent in the one-to-one assignment of least total distance
    (agents [D, 2], landmarks [D, 2]; D <= ``ASSIGNMENT_MAX_AGENTS``)."""
    d = len(agents)
    if len(landmarks) != d or d > ASSIGNMENT_MAX_AGENTS:
        raise ValueError(f"needs as many landmarks as agents, at most {ASSIGNMENT_MAX_AGENTS}")
    perms = _permutations(d)
    cost = agent_landmark_distances(agents, landmarks)[np.arange(d), perms].sum(axis=1)
    return tuple(int(k) for k in perms[int(np.argmin(cost))])


def closest_landmarks(agents: np.ndarray, landmarks: np.ndarray) -> tuple[int, ...]:
    """Each agent's closest landmark."""
    return tuple(int(k) for k in agent_landmark_distances(agents, landmarks).argmin(axis=1))


def assignment_measures(
    starts: list[np.ndarray], ends: list[np.ndarray], landmarks: list[np.ndarray]
) -> dict[str, float]:
    """``assignments``, ``top_assignment_share`` and ``matched_share`` of the module
    docstring over episodes with agent positions ``starts`` / ``ends`` (each [D, 2]) and
    ``landmarks`` (each [L, 2]), one of each per episode."""
    if not starts or len(starts[0]) != len(landmarks[0]) or len(starts[0]) > ASSIGNMENT_MAX_AGENTS:
        nan = float("nan")
        return {"assignments": nan, "top_assignment_share": nan, "matched_share": nan}
    end = [closest_landmarks(p, lm) for p, lm in zip(ends, landmarks, strict=True)]
    best = [least_distance_assignment(p, lm) for p, lm in zip(starts, landmarks, strict=True)]
    counts = Counter(end)
    return {
        "assignments": float(len(counts)),
        "top_assignment_share": counts.most_common(1)[0][1] / len(end),
        "matched_share": float(np.mean([e == b for e, b in zip(end, best, strict=True)])),
    }


def arrival_measures(
    paths: np.ndarray,
    actions: np.ndarray,
    landmarks: np.ndarray,
    max_displacement: float,
    tol: float = ARRIVAL_TOL,
) -> dict[str, float]:
    """How fast agents reach their end landmarks (the measures of the module docstring).

    ``paths``: [E, T + 1, D, 2] positions from the start; ``actions``: [E, T, D, 2];
    ``landmarks``: [E, K, 2]. An agent's end landmark is the closest at the end; it arrives
    at the first step whose per-axis (Chebyshev) distance to it is <= ``tol``, and per-axis
    moves of at most ``max_displacement`` need ``ceil((d0 - tol) / max_displacement)``
    steps for that, ``d0`` the distance at the start."""
    steps, fewest, speed = [], [], []
    total = 0
    for path, act, sites in zip(paths, actions, landmarks, strict=True):
        end = closest_landmarks(path[-1], sites)
        for i, k in enumerate(end):
            total += 1
            cheb = np.abs(path[:, i] - sites[k]).max(axis=1)
            hit = np.flatnonzero(cheb <= tol + 1e-12)
            if len(hit) == 0:
                continue
            t = int(hit[0])
            steps.append(t)
            fewest.append(math.ceil(max(cheb[0] - tol, 0.0) / max_displacement - 1e-9))
            if t > 0:
                speed.append(float(np.abs(act[:t, i]).max(axis=1).mean()))
    nan = float("nan")
    return {
        "arrived": len(steps) / total if total else nan,
        "arrival_steps": float(np.mean(steps)) if steps else nan,
        "arrival_fewest": float(np.mean(fewest)) if fewest else nan,
        "arrival_late": float(np.mean(np.subtract(steps, fewest))) if steps else nan,
        "speed_before_arrival": float(np.mean(speed)) if speed else nan,
    }


def fly_split(task: Any, split: tuple[int, ...], max_displacement: float) -> np.ndarray:
    """The rewards of the rest of a spread episode (``task`` just reset) when agent i
    heads straight for landmark ``split[i]``: each axis of its move clipped toward it, the
    flight of ``own_landmark``, the closest to the landmark any policy can be at each step."""
    from learners.scripted import move_onto

    rewards = []
    while True:
        targets = task.landmarks[list(split)] - task.agents
        res = task.step([move_onto(x, 1.0 / max_displacement) for x in targets])
        rewards.append(step_score(res))
        if res.done:
            return np.asarray(rewards)


def _reach_actions(
    task: Any, actions: list[np.ndarray], max_displacement: float
) -> list[np.ndarray]:
    """Each agent's action with its first two numbers replaced by the scripted greedy
    rule's move onto its nearest landmark (a landmark out of reach is approached)."""
    from learners.scripted import move_onto, nearest

    out = []
    for p, a in zip(task.agents, actions, strict=True):
        b = np.array(a, dtype=np.float32, copy=True)
        b[:2] = move_onto(nearest(task.landmarks - p), 1.0 / max_displacement)
        out.append(b)
    return out


def returns_from(r: np.ndarray, t: int, gamma: float) -> np.ndarray:
    """Discounted return of each episode (``r``: [episodes, horizon], or [episodes,
    horizon, agents] for each agent's own) from step ``t``, the last reward held after the
    horizon (as the critic bootstraps through it)."""
    rest = r[:, t:]
    disc = gamma ** np.arange(rest.shape[1])
    return np.moveaxis(rest, 1, -1) @ disc + gamma ** rest.shape[1] * r[:, -1] / (1 - gamma)


def _q_and_grad(ln: Any, i: int, s: np.ndarray, a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Agent i's online critic at (s, a) [B] and its gradient in a [B, action_dim]."""
    import torch

    from learners.nets import mlp_forward

    cols = list(ln.critic_state_cols)
    x = np.concatenate([s[:, cols], a], axis=1).astype(np.float32)
    pad = ln.critic_layout.sizes[0] - x.shape[1]
    xt = torch.from_numpy(np.pad(x, ((0, 0), (0, pad)))).requires_grad_(True)
    layers = ln.critic_layout.layers(ln.critics[0, i].detach()[None])
    q = mlp_forward(layers, xt[None], ln.cfg.critic.activation, None).out[0, :, 0]
    (g,) = torch.autograd.grad(q.sum(), xt)
    return q.detach().numpy(), g.numpy()[:, len(cols) : len(cols) + a.shape[1]]


def diagnose_run(run: Any, episodes: int = 100, learners: Any = None) -> dict[str, float]:
    """The measures of the module docstring for one finished run (``learners``: its
    learners, already loaded, or None to load them)."""
    from cosim.evaluation import baseline_rng
    from cosim.scenario import scenario_from_dict
    from cosim.tasks.spread import SpreadConfig, coverage_distance, mean_pairwise_angle
    from learners import ActorCriticLearners

    sc = scenario_from_dict(run.config)
    if not isinstance(sc.task, SpreadConfig):
        raise ConfigError(str(run.path), "diagnose reads spread-task runs only")
    ln = run.learners() if learners is None else learners
    if not isinstance(ln, ActorCriticLearners) or not ln.GLOBAL_CRITIC:
        raise ConfigError(
            str(run.path), "diagnose needs an actor-critic learner with a global critic"
        )
    task = sc.task.build()
    rng, gamma, horizon = baseline_rng(0), ln.discount(), task.spec.horizon
    rewards, cover, angles, acts, states, slow_a = [], [], [], [], [], []
    end_dist, reach_a = [], []
    own, own_slow, own_reach = [], [], []  # each agent's own reward, what its critic learns
    starts, ends, sites, split_flown, least_flown = [], [], [], [], []
    paths: list[list[np.ndarray]] = []
    reach_at = max(0, horizon - REACH_BEFORE_END)
    for _ in range(episodes):
        start = rng.bit_generator.state
        st = task.reset(rng)
        starts.append(task.agents)
        paths.append([task.agents])
        for _t in range(horizon):
            a = ln.act(st, explore=False)
            states.append(np.concatenate(st))
            acts.append(np.concatenate(a))
            res = task.step(a)
            paths[-1].append(task.agents)
            rewards.append(step_score(res))
            own.append(res.rewards)
            cover.append(
                math.exp(-coverage_distance(task.agents, task.landmarks) / sc.task.coverage_scale)
            )
            angles.append(mean_pairwise_angle(task.headings))
            st = res.next_states
        end_dist.append(coverage_distance(task.agents, task.landmarks))
        ends.append(task.agents)
        sites.append(task.landmarks)
        rng.bit_generator.state = start  # the same episode, its first action shrunk
        st = task.reset(rng)
        for t in range(horizon):
            a = ln.act(st, explore=False)
            if t == 0:
                a = [x * np.float32(SLOW / max(float(np.linalg.norm(x)), 1e-12)) for x in a]
                slow_a.append(np.concatenate(a))
            res = task.step(a)
            own_slow.append(res.rewards)
            st = res.next_states
        rng.bit_generator.state = start  # the end split, flown straight from the start
        task.reset(rng)
        split = closest_landmarks(ends[-1], sites[-1])
        split_flown.append(float(fly_split(task, split, sc.task.max_displacement).mean()))
        if len(sites[-1]) == len(starts[-1]) <= ASSIGNMENT_MAX_AGENTS:
            rng.bit_generator.state = start  # the least-distance split, flown straight
            task.reset(rng)
            least = least_distance_assignment(starts[-1], sites[-1])
            least_flown.append(float(fly_split(task, least, sc.task.max_displacement).mean()))
        rng.bit_generator.state = start  # once more, every agent sent onto a landmark
        st = task.reset(rng)
        for t in range(horizon):
            a = ln.act(st, explore=False)
            if t == reach_at:
                a = _reach_actions(task, a, sc.task.max_displacement)
                reach_a.append(np.concatenate(a))
            res = task.step(a)
            own_reach.append(res.rewards)
            st = res.next_states
    r = np.asarray(rewards).reshape(episodes, horizon)
    shape = (episodes, horizon, -1)
    own_r, slow_own_r, reach_own_r = (
        np.asarray(x).reshape(shape) for x in (own, own_slow, own_reach)
    )
    s, a = np.asarray(states, np.float32), np.asarray(acts, np.float64)
    d = ln.n_agents
    per_agent = a.reshape(len(a), d, -1)[:, :, :2].reshape(-1, 2)
    dirs = np.arctan2(per_agent[:, 1], per_agent[:, 0])
    mc, mc_slow = returns_from(own_r, 0, gamma), returns_from(slow_own_r, 0, gamma)
    first = np.arange(episodes) * horizon
    late = first + reach_at  # the same states in both replays: everything before is the policy
    q0, q_slow, reach_gain, radial = [], [], [], []
    for i in range(d):
        q, g = _q_and_grad(ln, i, s, a.astype(np.float32))
        q0.append(q[first].mean())
        q_slow.append(_q_and_grad(ln, i, s[first], np.asarray(slow_a, np.float32))[0].mean())
        q_reach = _q_and_grad(ln, i, s[late], np.asarray(reach_a, np.float32))[0]
        reach_gain.append((q_reach - q[late]).mean())
        o, n = ln.act_offsets[i], ln.act_dims[i]
        ai, gi = a[:, o : o + n], g[:, o : o + n]
        norm = np.linalg.norm(ai, axis=1)
        ok = norm > 1e-9
        radial.append(float(((gi * ai)[ok].sum(1) / norm[ok]).mean()))
    return {
        "reward": float(r.mean()),
        "coverage": float(np.mean(cover)),
        "angle": float(np.mean(angles)),
        "angle_factor": float(np.mean(np.exp(-np.asarray(angles)))),
        "action_norm": float(np.linalg.norm(per_agent, axis=1).mean()),
        "saturated": float((np.abs(a) > SATURATED).mean()),
        "tanh_slope": float((1 - a**2).mean()) if sc.learner.actor_output == "tanh" else math.nan,
        "direction_R": float(np.hypot(np.cos(dirs).mean(), np.sin(dirs).mean())),
        "direction_deg": float(math.degrees(math.atan2(np.sin(dirs).mean(), np.cos(dirs).mean()))),
        "q": float(np.mean(q0)),
        "mc_return": float(mc.mean()),
        "q_slow": float(np.mean(q_slow)),
        "mc_slow": float(mc_slow.mean()),
        "q_radial": float(np.mean(radial)),
        "end_distance": float(np.mean(end_dist)),
        "reach_q_gain": float(np.mean(reach_gain)),
        "reach_mc_gain": float(
            (
                returns_from(reach_own_r, reach_at, gamma) - returns_from(own_r, reach_at, gamma)
            ).mean()
        ),
        **assignment_measures(starts, ends, sites),
        **arrival_measures(
            np.asarray(paths),
            per_agent.reshape(episodes, horizon, d, 2),
            np.asarray(sites),
            sc.task.max_displacement,
        ),
        "end_split_flown": float(np.mean(split_flown)),
        "least_split_flown": float(np.mean(least_flown)) if least_flown else float("nan"),
    }


def diagnose_sweep(path: Path, episodes: int = 100) -> pd.DataFrame:
    """One row per finished run of an actor-critic learner with a global critic (label,
    seed, then :func:`diagnose_run`); runs of other learners (``random``, ``scripted``,
    independent DDPG) are left out."""
    from learners import ActorCriticLearners

    rows = []
    for e, run in _finished(path):
        ln = run.learners()
        if isinstance(ln, ActorCriticLearners) and ln.GLOBAL_CRITIC:
            rows.append(
                {
                    "run": e.id,
                    "label": e.label,
                    "seed": e.seed,
                    **diagnose_run(run, episodes, ln),
                }
            )
    if not rows:
        raise ConfigError(
            str(path), "has no finished run of an actor-critic learner with a global critic"
        )
    return pd.DataFrame(rows)


def _finished(path: Path) -> list[tuple[Any, Any]]:
    """(entry, run) of every finished run with learners under ``path`` (a run or sweep)."""
    from cosim.results import Sweep, load

    res = load(path)
    sw = res if isinstance(res, Sweep) else Sweep.of_run(res)
    found = [(e, run) for e, run in sw.runs() if run.files.learners.is_file()]
    if not found:
        raise ConfigError(str(path), "has no finished run with learners.pt")
    return found


def rewards_by_step(path: Path, episodes: int = 100) -> pd.DataFrame:
    """Mean reward at each step (1..horizon) of ``episodes`` noise-free episodes (the
    baselines' episodes) of every finished run under ``path`` and of the fixed baselines of
    each task among them: columns label, seed (-1 for a baseline), step, reward."""
    from cosim.evaluation import baseline_rng, baseline_step_rewards, step_rewards
    from cosim.scenario import scenario_from_dict

    rows: list[dict[str, Any]] = []
    tasks: dict[str, Any] = {}

    def add(label: str, seed: int, r: np.ndarray) -> None:
        for t, v in enumerate(np.nanmean(r, axis=0), start=1):
            rows.append({"label": label, "seed": seed, "step": t, "reward": float(v)})

    for e, run in _finished(path):
        task_cfg = scenario_from_dict(run.config).task
        tasks.setdefault(repr(task_cfg), task_cfg)
        task = task_cfg.build()
        try:
            add(e.label, e.seed, step_rewards(task, run.learners(), episodes, baseline_rng(0)))
        finally:
            task.close()
    for k, task_cfg in enumerate(tasks.values()):
        suffix = f" (task {k + 1})" if len(tasks) > 1 else ""
        for label, r in baseline_step_rewards(task_cfg, episodes).items():
            add(label + suffix, -1, r)
    return pd.DataFrame(rows)


def plot_rewards_by_step(table: pd.DataFrame, out: Path) -> None:
    """The mean over seeds of each label's reward against the step (baselines dashed)."""
    from cosim.report import _figure, _legend, _save

    labels = list(dict.fromkeys(table["label"]))
    fig, ax = _figure(curves=len(labels))
    a = ax[0, 0]
    for label in labels:
        g = table[table["label"] == label]
        m = g.groupby("step")["reward"].mean()
        base = bool((g["seed"] < 0).all())
        a.plot(
            m.index, m.to_numpy(), ls="--" if base else "-", lw=1.2 if base else 1.8, label=label
        )
    a.set_xlabel("step of the episode")
    a.set_ylabel("mean reward (noise-free)")
    a.grid(alpha=0.3)
    _legend(a)
    _save(fig, out)
