"""cosim diagnose's arrival measures: how late and how fast agents reach their end
landmarks, against hand-built flights and the straight per-axis flight of the task."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cosim.diagnose import ARRIVAL_TOL, arrival_measures
from cosim.tasks.spread import SpreadConfig
from learners.scripted import move_onto

SITES = np.array([[0.5, 0.0], [-0.5, 0.0]])


def _flight(speeds: list[float], steps: int, md: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
    """Agents from the origin along x at constant action ``speed`` (agent i toward landmark
    i), ``steps`` steps: paths [1, T + 1, D, 2] and actions [1, T, D, 2]."""
    d = len(speeds)
    acts = np.zeros((steps, d, 2))
    acts[:, :, 0] = np.array(speeds) * np.sign(SITES[:d, 0])
    paths = np.concatenate([np.zeros((1, d, 2)), np.cumsum(acts * md, axis=0)])
    return paths[None], acts[None]


def test_full_speed_arrives_on_time_and_half_speed_late() -> None:
    paths, acts = _flight([1.0, 0.5], steps=10)
    m = arrival_measures(paths, acts, SITES[None], max_displacement=0.1)
    # agent 0: 0.1 a step, within 0.05 of 0.5 at step 5 (the fewest: ceil(0.45 / 0.1));
    # agent 1: 0.05 a step, at -0.45 at step 9, 4 steps late
    assert m["arrived"] == 1.0
    assert m["arrival_steps"] == pytest.approx(7.0)
    assert m["arrival_fewest"] == pytest.approx(5.0)
    assert m["arrival_late"] == pytest.approx(2.0)
    assert m["speed_before_arrival"] == pytest.approx(0.75)


def test_an_agent_that_never_arrives_counts_in_arrived_only() -> None:
    paths, acts = _flight([1.0, 0.2], steps=6)  # agent 1 gets to -0.12 of -0.5
    m = arrival_measures(paths, acts, SITES[None], max_displacement=0.1)
    assert m["arrived"] == 0.5
    assert m["arrival_late"] == 0.0 and m["speed_before_arrival"] == 1.0
    none = arrival_measures(paths[:, :1], acts[:, :0], SITES[None], max_displacement=0.1)
    assert none["arrived"] == 0.0 and math.isnan(none["arrival_late"])


def test_the_straight_per_axis_flight_of_the_task_is_never_late() -> None:
    cfg = SpreadConfig(n_agents=4, n_landmarks=4, coordination=False, horizon=30)
    task = cfg.build()
    gain = 1.0 / cfg.max_displacement
    paths, acts, sites = [], [], []
    for seed in range(10):
        task.reset(np.random.default_rng(seed))
        lm = task.landmarks
        path, act = [task.agents], []
        for _t in range(cfg.horizon):  # each agent straight onto landmark i
            a = [move_onto(lm[i] - task.agents[i], gain) for i in range(cfg.n_agents)]
            task.step(a)
            path.append(task.agents)
            act.append(np.stack(a))
        paths.append(path)
        acts.append(act)
        sites.append(lm)
    m = arrival_measures(np.asarray(paths), np.asarray(acts), np.asarray(sites), gain**-1)
    assert m["arrived"] == 1.0
    assert m["arrival_late"] == 0.0
    assert m["arrival_steps"] == m["arrival_fewest"] > 1.0
    # full speed on an axis until the last move, which may be shorter
    assert 0.9 < m["speed_before_arrival"] <= 1.0
    assert cfg.max_displacement > ARRIVAL_TOL
