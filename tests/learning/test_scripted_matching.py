"""The matching scripted policies: the rules on hand-placed states, agreement between
agents, full coverage of fixed stations, and their config checks."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cosim.configload import ConfigError
from cosim.scenario import scenario_from_dict
from cosim.tasks.spread import SpreadConfig, SpreadTask, agent_landmark_distances
from learners import build_learners
from learners.conformance import check_learners
from learners.scripted import (
    ScriptedConfig,
    closest_claim,
    greedy_matching,
    greedy_matchings,
    move_onto,
)

# A is the closest agent to both landmarks (0.1 from each); B, 0.5 to the right, to none.
AGENTS = np.array([[0.0, 0.0], [0.5, 0.0]])
LANDMARKS = np.array([[0.1, 0.0], [-0.1, 0.0]])


def _task(n: int, horizon: int = 25, **kw) -> SpreadTask:
    return SpreadTask(
        SpreadConfig(
            n_agents=n,
            n_landmarks=n,
            horizon=horizon,
            coordination=False,
            observation=("landmarks", "others"),
            **kw,
        )
    )


def _learners(policy: str, n: int):
    cfg = ScriptedConfig(policy=policy, n_landmarks=n, others_offset=2 * n, gain=10.0)
    return build_learners(cfg, (4 * n - 2,) * n, (2,) * n, seed=0)


def test_greedy_matching_takes_the_closest_pair_first() -> None:
    dist = agent_landmark_distances(AGENTS, LANDMARKS)
    # A-l0 and A-l1 tie at 0.1: the lower index wins; B gets what is left
    assert greedy_matching(dist).tolist() == [0, 1]
    assert greedy_matching(np.array([[0.5, 0.4], [0.1, 0.9]])).tolist() == [1, 0]


def test_greedy_matching_with_unequal_counts() -> None:
    # three agents, two landmarks: the one left over heads for its nearest
    dist = np.array([[0.1, 0.8], [0.2, 0.3], [0.15, 0.9]])
    assert greedy_matching(dist).tolist() == [0, 1, 0]
    # two agents, three landmarks: one landmark stays free
    assert greedy_matching(np.array([[0.3, 0.2, 0.9], [0.1, 0.5, 0.6]])).tolist() == [1, 0]


def test_greedy_matching_is_greedy_not_least_total() -> None:
    """The closest pair first, even where a trade would cost less in total (agent 0 to
    landmark 1 and agent 1 to landmark 0: 3.1 against 11)."""
    assert greedy_matching(np.array([[1.0, 2.0], [1.1, 10.0]])).tolist() == [0, 1]


def _greedy_by_sorted_pairs(dist: np.ndarray) -> list[int]:
    """The greedy matching spelled out: every pair in order of distance (ties by index)."""
    d, n = dist.shape
    out = [-1] * d
    free = set(range(n))
    for flat in np.argsort(dist, axis=None, kind="stable"):
        i, k = divmod(int(flat), n)
        if out[i] < 0 and k in free:
            out[i] = k
            free.discard(k)
    return [k if k >= 0 else int(dist[i].argmin()) for i, k in enumerate(out)]


@settings(max_examples=200, deadline=None)
@given(
    st.integers(1, 6),
    st.integers(1, 6),
    st.integers(1, 4),
    st.integers(0, 2**31 - 1),
)
def test_a_stack_of_matchings_is_each_matching(d: int, n: int, b: int, seed: int) -> None:
    """Coarse distances (many ties), more or fewer agents than landmarks: the stacked
    matching is the sorted-pairs one of every matrix."""
    dist = np.random.default_rng(seed).integers(0, 4, size=(b, d, n)).astype(np.float64)
    got = greedy_matchings(dist)
    assert [g.tolist() for g in got] == [_greedy_by_sorted_pairs(m) for m in dist]


def test_greedy_matching_is_optimal_where_greed_is() -> None:
    """Against brute force: greedy is the least-total matching when every agent's
    closest landmark is distinct (nothing to trade)."""
    rng = np.random.default_rng(0)
    checked = 0
    for _ in range(300):
        dist = rng.uniform(size=(4, 4))
        if len(set(dist.argmin(axis=1).tolist())) < 4:
            continue
        best = min(itertools.permutations(range(4)), key=lambda p: dist[range(4), p].sum())
        assert tuple(greedy_matching(dist).tolist()) == best
        checked += 1
    assert checked > 10


def test_closest_claim_is_local_and_can_collide() -> None:
    dist = agent_landmark_distances(AGENTS, LANDMARKS)
    assert closest_claim(dist, 0) == 0  # A: closest to both, the nearer (a tie: first)
    # B is the closest to neither; it is least behind at l0 (0.4 - 0.1 < 0.6 - 0.1)
    assert closest_claim(dist, 1) == 0
    # agent 1, the closest to nothing, goes where it is least behind, not to its nearest
    dist = np.array([[0.01, 0.17], [0.15, 0.18]])
    assert closest_claim(dist, 1) == 1 and dist[1].argmin() == 0
    # an agent the closest to two landmarks takes the nearer
    assert closest_claim(np.array([[0.3, 0.2], [0.4, 0.5]]), 0) == 1


@pytest.mark.parametrize("policy", ["closest_claim", "greedy_match"])
def test_actions_on_a_hand_placed_state(policy: str) -> None:
    task = _task(2)
    task.reset(np.random.default_rng(0))
    states = task.set_state(AGENTS, LANDMARKS)
    a, b = _learners(policy, 2).act(states, explore=False)
    np.testing.assert_allclose(a, [1.0, 0.0], rtol=1e-6)  # A onto l0, 0.1 away: one step
    # B: onto l0 (claim, a collision) or l1 (the matching), both out of reach
    np.testing.assert_allclose(b, [-1.0, 0.0])


def test_every_agent_works_out_the_same_matching() -> None:
    """Each agent, from its own relative view, heads for its match in the matching of the
    true positions: one landmark each."""
    task = _task(8)
    ln = _learners("greedy_match", 8)
    rng = np.random.default_rng(1)
    for _ in range(50):
        states = task.reset(rng)
        want = greedy_matching(agent_landmark_distances(task.agents, task.landmarks))
        assert sorted(want.tolist()) == list(range(8))
        for i, a in enumerate(ln.act(states, explore=False)):
            offset = task.landmarks[want[i]] - task.agents[i]
            np.testing.assert_allclose(a, move_onto(offset, 10.0), atol=1e-5)


def test_greedy_match_covers_fixed_stations_from_any_start() -> None:
    bottom, top = (-0.75, -0.5, -0.25, -0.5, 0.25, -0.5, 0.75, -0.5), (-0.75, 0.5, -0.25, 0.5)
    pos = (*bottom, *top, 0.25, 0.5, 0.75, 0.5)
    task = _task(8, horizon=30, landmark_positions=pos)
    ln = _learners("greedy_match", 8)
    rng = np.random.default_rng(3)
    for _ in range(10):
        states = task.reset(rng)
        for _ in range(30):  # 30 steps of 0.1 per axis cross the square
            res = task.step(ln.act(states, explore=False))
            states = res.next_states
        assert res.rewards[0] == pytest.approx(1.0, abs=1e-9)  # every station has an agent


@pytest.mark.parametrize("policy", ["closest_claim", "greedy_match"])
def test_matching_policies_conform(policy: str) -> None:
    check_learners(
        ScriptedConfig(policy=policy, n_landmarks=2, others_offset=4),
        obs_dims=(6, 8),
        act_dims=(2, 3),
    )


def test_too_small_a_state_is_refused() -> None:
    cfg = ScriptedConfig(policy="greedy_match", n_landmarks=2, others_offset=4)
    with pytest.raises(ValueError, match=r"^others_offset: "):
        build_learners(cfg, (6, 6, 6), (2, 2, 2), seed=0)  # 2 others need 4 numbers from 4
    with pytest.raises(ValueError, match=r"^policy: "):
        build_learners(cfg, (8,), (2,), seed=0)


@pytest.mark.parametrize(
    ("learner", "task", "field"),
    [
        ({"others_offset": 6}, {"observation": ["landmarks"]}, "learner.policy"),
        ({"others_offset": 5}, {"observation": ["landmarks", "others"]}, "learner.others_offset"),
        (
            {"others_offset": 6},
            {"observation": ["landmarks", "others"], "n_agents": 1},
            "learner.policy",
        ),
    ],
)
def test_scenario_errors_name_the_field(learner, task, field) -> None:
    data = {
        "steps": 50,
        "task": {"kind": "spread", "n_agents": 2, "coordination": False, **task},
        "learner": {"kind": "scripted", "policy": "greedy_match", **learner},
    }
    with pytest.raises(ConfigError) as exc:
        scenario_from_dict(data)
    assert exc.value.path.split("[")[0] == field, str(exc.value)


def test_a_scripted_matching_run_from_a_scenario(tmp_path) -> None:
    from cosim.runner import run_to_dir

    data = {
        "steps": 50,
        "network": {"topology": {"kind": "line", "n_agents": 3}},
        "task": {
            "kind": "spread",
            "n_agents": 3,
            "n_landmarks": 3,
            "coordination": False,
            "observation": ["landmarks", "others"],
        },
        "learner": {"kind": "scripted", "policy": "greedy_match", "others_offset": 6},
    }
    run_to_dir(scenario_from_dict(data), tmp_path / "run", progress=False)
    assert (tmp_path / "run" / "epochs.parquet").exists()
