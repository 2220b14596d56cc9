"""cosim diagnose's reach probe: where a policy stops, and what its critic says of closing
the gap, against hand-computed returns and the task's own geometry."""

from __future__ import annotations

import numpy as np
import pytest

from cosim.diagnose import _reach_actions, returns_from
from cosim.tasks.spread import SpreadConfig, coverage_distance


def test_returns_from_a_step_hold_the_last_reward_after_the_horizon() -> None:
    r = np.array([[1.0, 2.0, 3.0], [0.0, 0.0, 1.0]])
    gamma = 0.5
    # from step 1: 2 + 0.5 * 3, then 3 held: 0.25 * 3 / (1 - 0.5)
    assert returns_from(r, 1, gamma) == pytest.approx([2 + 1.5 + 1.5, 0 + 0.5 + 0.5])
    # from step 0 over a constant reward c the return is c / (1 - gamma)
    assert returns_from(np.full((1, 4), 2.0), 0, 0.9) == pytest.approx([20.0])
    # per agent ([episodes, horizon, agents]): each agent's column on its own
    both = np.stack([r, 2 * r], axis=2)
    np.testing.assert_allclose(returns_from(both, 1, gamma)[:, 0], returns_from(r, 1, gamma))
    np.testing.assert_allclose(returns_from(both, 1, gamma)[:, 1], 2 * returns_from(r, 1, gamma))


def test_reach_actions_land_on_the_nearest_landmark_or_head_for_it() -> None:
    cfg = SpreadConfig(
        n_agents=2,
        n_landmarks=2,
        coordination=False,
        landmark_positions=(0.0, 0.0, 0.9, 0.9),
    )
    task = cfg.build()
    task.reset(np.random.default_rng(3))
    task._agents = np.array([[0.04, -0.07], [-0.6, 0.9]])  # 0: within reach of (0, 0)
    before = task.agents.copy()
    policy = [np.array([0.3, 0.3], np.float32), np.array([-1.0, 0.0], np.float32)]
    reach = _reach_actions(task, policy, cfg.max_displacement)
    assert policy[0].tolist() == pytest.approx([0.3, 0.3])  # the policy's actions untouched
    task.step(reach)
    assert task.agents[0] == pytest.approx([0.0, 0.0], abs=1e-6)
    # agent 1's nearest landmark (0, 0) is out of reach: a full step along each axis
    assert reach[1].tolist() == pytest.approx([1.0, -1.0])
    assert task.agents[1] == pytest.approx(before[1] + [0.1, -0.1])
    assert coverage_distance(task.agents, task.landmarks) < coverage_distance(
        before, task.landmarks
    )
