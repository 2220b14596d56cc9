"""cosim diagnose's assignment measures: who covers which landmark, against hand-solved
cases and against scripted policies whose assignment is known in advance."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cosim.diagnose import (
    ASSIGNMENT_MAX_AGENTS,
    assignment_measures,
    closest_landmarks,
    fly_split,
    least_distance_assignment,
)
from cosim.tasks.spread import SpreadConfig, SpreadTask
from learners.config import ScriptedConfig
from learners.scripted import ScriptedLearners, move_onto

LINE = np.array([[0.0, 0.0], [2.0, 0.0]])


def test_least_distance_beats_taking_the_closest_pair_first() -> None:
    # agents at x = 1.1 and 3.5, landmarks at 0 and 2: the closest pair (1.1 -> 2, 0.9)
    # leaves 3.5 -> 0 (total 4.4); the least total distance is 1.1 -> 0, 3.5 -> 2 (2.6)
    agents = np.array([[1.1, 0.0], [3.5, 0.0]])
    assert least_distance_assignment(agents, LINE) == (0, 1)
    assert closest_landmarks(agents, LINE) == (1, 1)  # both are closest to x = 2


def test_least_distance_assignment_of_crossed_agents_is_the_swap() -> None:
    lm = np.array([[-0.5, -0.5], [0.5, -0.5], [-0.5, 0.5], [0.5, 0.5]])
    agents = lm[[3, 2, 1, 0]] + 0.01  # each agent next to the landmark of the mirror index
    assert least_distance_assignment(agents, lm) == (3, 2, 1, 0)


def test_least_distance_refuses_unequal_counts_and_too_many_agents() -> None:
    with pytest.raises(ValueError, match="as many landmarks as agents"):
        least_distance_assignment(np.zeros((2, 2)), np.zeros((3, 2)))
    n = ASSIGNMENT_MAX_AGENTS + 1
    with pytest.raises(ValueError, match="at most"):
        least_distance_assignment(np.zeros((n, 2)), np.zeros((n, 2)))


def _own_landmark(task: SpreadTask) -> ScriptedLearners:
    """The scripted ``own_landmark`` agents of a 4-agent, 4-landmark spread task."""
    return ScriptedLearners(
        ScriptedConfig(policy="own_landmark", n_landmarks=4, gain=10.0),
        task.spec.obs_dims,
        task.spec.act_dims,
        0,
    )


def _episodes(policy: str, n: int) -> tuple[list[np.ndarray], ...]:
    """Start and end positions and landmarks of ``n`` episodes of a scripted policy on a
    4-agent spread task with landmarks redrawn every episode; "least_distance" heads each
    agent for its landmark of the start's least-distance assignment."""
    cfg = SpreadConfig(n_agents=4, n_landmarks=4, coordination=False, horizon=40)
    task = cfg.build()
    own = _own_landmark(task)
    rng = np.random.default_rng(5)
    starts, ends, sites = [], [], []
    for _ in range(n):
        st = task.reset(rng)
        starts.append(task.agents)
        plan = least_distance_assignment(task.agents, task.landmarks)
        for _t in range(cfg.horizon):
            if policy == "own_landmark":
                a = own.act(st, explore=False)
            else:
                a = [
                    move_onto(task.landmarks[k] - p, 10.0)
                    for p, k in zip(task.agents, plan, strict=True)
                ]
            st = task.step(a).next_states
        ends.append(task.agents)
        sites.append(task.landmarks)
    return starts, ends, sites


def test_a_fixed_assignment_reads_as_one_assignment_matched_about_1_in_d_factorial() -> None:
    starts, ends, sites = _episodes("own_landmark", 200)
    m = assignment_measures(starts, ends, sites)
    assert m["assignments"] == 1.0 and m["top_assignment_share"] == 1.0
    # the share of episodes whose least-distance assignment is the identity: 1/4! = 4 %
    by_hand = np.mean(
        [
            least_distance_assignment(p, lm) == (0, 1, 2, 3)
            for p, lm in zip(starts, sites, strict=True)
        ]
    )
    assert m["matched_share"] == pytest.approx(by_hand)
    assert 0.0 < m["matched_share"] < 4 / math.factorial(4)


def test_the_least_distance_policy_matches_every_episode() -> None:
    m = assignment_measures(*_episodes("least_distance", 60))
    assert m["matched_share"] == 1.0
    assert m["assignments"] > 1 and m["top_assignment_share"] < 0.5


def test_measures_are_nan_where_an_assignment_is_not_one_to_one() -> None:
    m = assignment_measures([np.zeros((2, 2))], [np.zeros((2, 2))], [np.zeros((3, 2))])
    assert all(math.isnan(v) for v in m.values())


def test_flying_the_identity_split_is_own_landmark_step_for_step() -> None:
    cfg = SpreadConfig(n_agents=4, n_landmarks=4, coordination=False, horizon=30)
    task = cfg.build()
    own = _own_landmark(task)
    for seed in range(5):
        st = task.reset(np.random.default_rng(seed))
        scripted = []
        for _t in range(cfg.horizon):
            res = task.step(own.act(st, explore=False))
            scripted.append(float(res.rewards.mean()))
            st = res.next_states
        task.reset(np.random.default_rng(seed))
        flown = fly_split(task, (0, 1, 2, 3), cfg.max_displacement)
        assert flown == pytest.approx(scripted, abs=1e-6)  # its observations are float32


def test_flying_the_uncrossed_split_beats_the_crossed_one() -> None:
    # two agents on a line, each next to the other's landmark: flying the identity crosses
    # them (both 1.8 away), the swap puts each 0.2 from its landmark, reached in 2 steps
    cfg = SpreadConfig(
        n_agents=2,
        n_landmarks=2,
        coordination=False,
        horizon=20,
        landmark_positions=(-0.9, 0.0, 0.9, 0.0),
    )
    task = cfg.build()
    runs = {}
    for split in [(0, 1), (1, 0)]:
        task.reset(np.random.default_rng(0))
        task._agents = np.array([[0.7, 0.0], [-0.7, 0.0]])
        runs[split] = fly_split(task, split, cfg.max_displacement)
    assert len(runs[(1, 0)]) == cfg.horizon
    assert runs[(1, 0)][1:] == pytest.approx(1.0)  # on both landmarks from step 2 on
    assert runs[(0, 1)].mean() < runs[(1, 0)].mean()
    assert runs[(0, 1)][-1] == pytest.approx(1.0)  # 1.6 away: 16 steps, within 20
