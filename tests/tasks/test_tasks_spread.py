"""Oracle tests of the spread task on hand-placed configurations."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from cosim.tasks import AUTHORS_LAYOUT, PAPER_TEXT_LAYOUT, SpreadConfig, SpreadTask, build_task
from cosim.tasks.spread import coverage_distance, mean_pairwise_angle, spread_reward

ZERO = [np.zeros(2), np.zeros(2)]


def make(seed: int = 0, **kw: object) -> SpreadTask:
    task = SpreadConfig(**kw).build()  # type: ignore[arg-type]
    task.reset(np.random.default_rng(seed))
    return task


def test_coverage_uses_closest_agent_per_landmark() -> None:
    task = make(coordination=False)
    agents = [[0.0, 0.0], [0.5, 0.0]]
    landmarks = [[0.0, 0.3], [0.5, -0.4], [-1.0, 0.0]]
    task.set_state(agents, landmarks)
    # closest distances: 0.3 (agent 0), 0.4 (agent 1), 1.0 (agent 0)
    expected = math.exp(-(0.3 + 0.4 + 1.0) / 3)
    res = task.step(ZERO)
    np.testing.assert_allclose(res.rewards, [expected, expected], rtol=1e-12)
    assert res.rewards.shape == (2,)


def test_one_agent_can_be_closest_to_all_landmarks() -> None:
    agents = np.array([[0.0, 0.0], [1.0, 1.0]])
    landmarks = np.array([[0.1, 0.0], [0.0, -0.2], [-0.3, 0.0]])
    assert coverage_distance(agents, landmarks) == pytest.approx(0.2)
    assert spread_reward(agents, landmarks, np.array([[1.0, 0.0]] * 2), False) == pytest.approx(
        math.exp(-0.2)
    )


def test_reward_is_taken_after_the_move() -> None:
    task = make(coordination=False)
    task.set_state([[0.0, 0.0], [0.5, 0.5]], [[0.1, 0.0], [0.5, 0.5], [0.5, 0.5]])
    res = task.step([np.array([1.0, 0.0]), np.zeros(2)])  # agent 0 lands on landmark 0
    assert res.rewards[0] == pytest.approx(1.0)


@pytest.mark.parametrize(
    ("a0", "a1", "angle"),
    [
        ((1.0, 0.5), (1.0, 0.5), 0.0),  # parallel
        ((0.2, 0.1), (1.0, 0.5), 0.0),  # parallel, different lengths
        ((1.0, 0.0), (-1.0, 0.0), math.pi),  # opposite
        ((1.0, 0.0), (0.0, 1.0), math.pi / 2),  # perpendicular
        ((1.0, 1.0), (1.0, 0.0), math.pi / 4),
    ],
)
def test_coordination_factor_from_headings(a0: tuple, a1: tuple, angle: float) -> None:
    task = make(coordination=True)
    agents = [[0.0, 0.0], [0.0, 0.0]]
    landmarks = [[0.0, 0.0]] * 3
    task.set_state(agents, landmarks)
    res = task.step([np.array(a0), np.array(a1)])
    coverage = coverage_distance(task.agents, task.landmarks)
    assert res.rewards[0] == pytest.approx(math.exp(-coverage) * math.exp(-angle), rel=1e-9)


def test_heading_starts_at_zero_and_zero_move_keeps_it() -> None:
    task = make(coordination=True)
    np.testing.assert_array_equal(task.headings, [[1.0, 0.0], [1.0, 0.0]])
    res = task.step(ZERO)  # no move: both keep heading 0 rad -> factor 1
    cov = coverage_distance(task.agents, task.landmarks)
    assert res.rewards[0] == pytest.approx(math.exp(-cov))
    task.set_state(task.agents, task.landmarks, headings=[0.0, math.pi / 2])
    res = task.step(ZERO)
    assert res.rewards[0] == pytest.approx(math.exp(-cov - math.pi / 2))
    res = task.step([np.array([0.0, 1.0]), np.zeros(2)])  # agent 0 turns to pi/2 as well
    cov = coverage_distance(task.agents, task.landmarks)
    assert res.rewards[0] == pytest.approx(math.exp(-cov))


def test_heading_follows_commanded_not_realised_move() -> None:
    task = make(coordination=True)
    task.set_state([[1.0, 0.0], [0.0, 0.0]], [[0.0, 0.0]] * 3, headings=[math.pi, 0.0])
    task.step([np.array([1.0, 0.0]), np.array([1.0, 0.0])])  # agent 0 is stuck at the wall
    np.testing.assert_allclose(task.agents[0], [1.0, 0.0])
    np.testing.assert_allclose(task.headings, [[1.0, 0.0], [1.0, 0.0]])


def test_mean_pairwise_angle_wraps_and_averages() -> None:
    def unit(*angles: float) -> np.ndarray:
        return np.array([[math.cos(a), math.sin(a)] for a in angles])

    assert mean_pairwise_angle(unit(0.1, 2 * math.pi - 0.1)) == pytest.approx(0.2)
    assert mean_pairwise_angle(unit(0.0, math.pi / 2, math.pi)) == pytest.approx(
        (math.pi / 2 + math.pi + math.pi / 2) / 3
    )
    assert mean_pairwise_angle(unit(1.0)) == 0.0


def test_displacement_is_clipped_and_scaled() -> None:
    task = make(coordination=False)
    task.set_state([[0.0, 0.0], [0.0, 0.0]], [[0.0, 0.0]] * 3)
    task.step([np.array([5.0, -3.0]), np.array([0.5, -0.25])])
    np.testing.assert_allclose(task.agents, [[0.1, -0.1], [0.05, -0.025]], atol=1e-15)
    small = make(coordination=False, max_displacement=0.05)
    small.set_state([[0.0, 0.0], [0.0, 0.0]], [[0.0, 0.0]] * 3)
    small.step([np.array([1.0, -1.0]), np.array([2.0, 0.0])])
    np.testing.assert_allclose(small.agents, [[0.05, -0.05], [0.05, 0.0]], atol=1e-15)


def test_positions_are_clipped_to_the_square() -> None:
    task = make(coordination=False)
    task.set_state([[0.95, -0.97], [-1.0, 1.0]], [[0.0, 0.0]] * 3)
    task.step([np.array([1.0, -1.0]), np.array([-1.0, 1.0])])
    np.testing.assert_allclose(task.agents, [[1.0, -1.0], [-1.0, 1.0]])
    task.step([np.array([-1.0, 1.0]), np.array([0.0, 0.0])])
    np.testing.assert_allclose(task.agents, [[0.9, -0.9], [-1.0, 1.0]])


def test_default_observation_is_six_relative_landmark_positions() -> None:
    cfg = SpreadConfig()
    assert cfg.observation == AUTHORS_LAYOUT
    task = make()
    assert task.spec.obs_dims == (6, 6) and task.spec.act_dims == (2, 2)
    obs = task.set_state([[0.1, 0.2], [-0.5, 0.5]], [[0.0, 0.0], [1.0, 1.0], [-1.0, 0.5]])
    assert all(o.dtype == np.float32 and o.shape == (6,) for o in obs)
    np.testing.assert_allclose(obs[0], [-0.1, -0.2, 0.9, 0.8, -1.1, 0.3], atol=1e-6)
    np.testing.assert_allclose(obs[1], [0.5, -0.5, 1.5, 0.5, -0.5, 0.0], atol=1e-6)


def test_default_actor_has_986_parameters() -> None:
    obs, hidden, act = SpreadConfig().obs_dim(), (64, 8), 2
    sizes = (obs, *hidden, act)
    n = sum(i * o + o for i, o in itertools.pairwise(sizes))
    assert n == 986


def test_paper_text_observation_adds_the_other_agent() -> None:
    task = make(observation=PAPER_TEXT_LAYOUT)
    assert task.spec.obs_dims == (8, 8)
    obs = task.set_state([[0.1, 0.2], [-0.5, 0.5]], [[0.0, 0.0], [1.0, 1.0], [-1.0, 0.5]])
    np.testing.assert_allclose(obs[0][6:], [-0.6, 0.3], atol=1e-6)
    np.testing.assert_allclose(obs[1][6:], [0.6, -0.3], atol=1e-6)


def test_all_components_in_given_order() -> None:
    task = make(n_agents=3, n_landmarks=4, observation=("heading", "position", "others"))
    assert task.spec.obs_dims == (2 + 2 + 4,) * 3
    obs = task.set_state(
        [[0.1, 0.2], [-0.5, 0.5], [0.0, -1.0]],
        [[0.0, 0.0]] * 4,
        headings=[math.pi / 2, 0.0, math.pi],
    )
    np.testing.assert_allclose(obs[2], [-1.0, 0.0, 0.0, -1.0, 0.1, 1.2, -0.5, 1.5], atol=1e-6)
    full = SpreadConfig(
        n_agents=3, n_landmarks=4, observation=("landmarks", "others", "position", "heading")
    )
    assert full.obs_dim() == 8 + 4 + 2 + 2


def test_epoch_ends_after_horizon_steps() -> None:
    rng = np.random.default_rng(3)
    task = build_task(SpreadConfig(horizon=25))
    task.reset(rng)
    dones = [task.step(ZERO).done for _ in range(25)]
    assert dones == [False] * 24 + [True]
    with pytest.raises(RuntimeError, match="call reset"):
        task.step(ZERO)
    assert isinstance(task, SpreadTask)
    old = task.landmarks
    task.reset(rng)
    assert task.t == 0 and not np.allclose(task.landmarks, old)
    assert task.step(ZERO).done is False


def test_reset_agents_false_keeps_agents_and_headings() -> None:
    rng = np.random.default_rng(5)
    task = SpreadConfig(reset_agents=False, horizon=2).build()
    task.reset(rng)
    task.step([np.array([0.0, 1.0]), np.array([-1.0, 0.0])])
    task.step(ZERO)
    agents, headings, landmarks = task.agents, task.headings, task.landmarks
    task.reset(rng)
    np.testing.assert_array_equal(task.agents, agents)
    np.testing.assert_array_equal(task.headings, headings)
    assert not np.allclose(task.landmarks, landmarks)
    moving = SpreadConfig(horizon=2).build()
    moving.reset(np.random.default_rng(5))
    first = moving.agents
    moving.reset(np.random.default_rng(6))
    assert not np.allclose(moving.agents, first)


def rollout(seed: int) -> list[np.ndarray]:
    task = SpreadConfig(horizon=5).build()
    rng = np.random.default_rng(seed)
    out = list(task.reset(rng))
    for k in range(12):
        if task.t == 5:
            out += task.reset(rng)
        act = [np.array([math.sin(k), math.cos(k)]), np.array([0.3, -0.7])]
        res = task.step(act)
        out += [*res.next_states, res.rewards]
    return out


def test_same_seed_same_trajectory() -> None:
    a, b, c = rollout(11), rollout(11), rollout(12)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    assert not all(np.array_equal(x, y) for x, y in zip(a, c, strict=True))


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"n_agents": 0}, "n_agents"),
        ({"n_landmarks": 0}, "n_landmarks"),
        ({"horizon": 0}, "horizon"),
        ({"max_displacement": 0.0}, "max_displacement"),
        ({"observation": ("landmarks", "velocity")}, "observation"),
        ({"observation": ("landmarks", "landmarks")}, "observation"),
        ({"observation": ()}, "observation"),
        ({"observation": ("others",), "n_agents": 1}, "observation"),
        ({"landmark_positions": (0.0, 0.0)}, "landmark_positions"),
        ({"landmark_positions": (0.0,) * 5}, "landmark_positions"),
        ({"landmark_positions": (0.0, 0.0, 1.5, 0.0, 0.0, 0.0)}, "landmark_positions"),
    ],
)
def test_bad_config_names_the_field(kwargs: dict, field: str) -> None:
    with pytest.raises(ValueError, match=rf"^{field}(\[\d+\])?: "):
        SpreadConfig(**kwargs)


def test_step_before_reset_and_bad_actions() -> None:
    task = SpreadConfig().build()
    with pytest.raises(RuntimeError):
        task.step(ZERO)
    task.reset(np.random.default_rng(0))
    with pytest.raises(ValueError, match="expected 2 actions"):
        task.step([np.zeros(2)])
    with pytest.raises(ValueError, match="set_state: positions"):
        task.set_state([[0.0, 2.0], [0.0, 0.0]], [[0.0, 0.0]] * 3)


def test_the_coverage_scale_sharpens_the_coverage_factor() -> None:
    agents = np.array([[0.0, 0.0], [1.0, 1.0]])
    landmarks = np.array([[0.1, 0.0], [0.0, -0.2], [-0.3, 0.0]])
    heads = np.array([[1.0, 0.0]] * 2)
    paper = spread_reward(agents, landmarks, heads, False)
    assert spread_reward(agents, landmarks, heads, False, 1.0) == paper  # the default, exactly
    assert spread_reward(agents, landmarks, heads, False, 0.25) == pytest.approx(math.exp(-0.8))
    task = SpreadTask(SpreadConfig(coordination=False, coverage_scale=0.25))
    task.reset(np.random.default_rng(3))
    res = task.step([np.zeros(2), np.zeros(2)])
    d = coverage_distance(task.agents, task.landmarks)
    np.testing.assert_allclose(res.rewards, math.exp(-d / 0.25), rtol=1e-12)
    with pytest.raises(ValueError, match=r"^coverage_scale: must be > 0.0"):
        SpreadConfig(coverage_scale=0.0)


def test_fixed_landmarks_stay_put_and_agents_still_draw_from_the_rng() -> None:
    pos = (-0.5, -0.5, 0.5, -0.5, 0.0, 0.75)
    fixed = SpreadConfig(horizon=2, landmark_positions=pos).build()
    rng = np.random.default_rng(9)
    starts = []
    for _ in range(3):
        fixed.reset(rng)
        np.testing.assert_array_equal(fixed.landmarks, np.reshape(pos, (3, 2)))
        starts.append(fixed.agents)
        fixed.step(ZERO)
    assert not np.allclose(starts[0], starts[1])
    # the agents are the reset rng's first draw, as without fixed landmarks
    drawn = SpreadConfig(horizon=2).build()
    drawn.reset(np.random.default_rng(9))
    np.testing.assert_array_equal(starts[0], drawn.agents)
    # the reward and observation use the fixed points
    obs = fixed.reset(np.random.default_rng(4))
    expected = (np.reshape(pos, (3, 2))[None] - fixed.agents[:, None]).reshape(2, -1)
    np.testing.assert_allclose(np.stack(obs), expected, rtol=1e-6)


# --------------------------------------------------------------------- difference rewards
def test_difference_rewards_take_away_the_team_reward_without_each_agent() -> None:
    """Agent 0 sits on landmark 0, agent 1 on landmark 1, agent 2 covers nothing."""
    task = make(n_agents=3, n_landmarks=2, coordination=False, reward="difference")
    task.set_state([[0.0, 0.0], [0.6, 0.0], [0.0, -0.8]], [[0.0, 0.0], [0.6, 0.0]])
    res = task.step([np.zeros(2)] * 3)
    team = math.exp(-(0.0 + 0.0) / 2)
    # without agent 0, landmark 0's closest is agent 1 (0.6); agent 2 is 0.8 away
    without_0 = math.exp(-(0.6 + 0.0) / 2)
    # without agent 1, landmark 1's closest is agent 0 (0.6); agent 2 is 1.0 away
    without_1 = math.exp(-(0.0 + 0.6) / 2)
    np.testing.assert_allclose(res.rewards, [team - without_0, team - without_1, 0.0], atol=1e-12)
    assert res.score == pytest.approx(team)


def test_difference_rewards_include_the_heading_term_without_each_agent() -> None:
    task = make(n_agents=3, n_landmarks=1, coordination=True, reward="difference")
    task.set_state([[0.0, 0.0], [0.5, 0.0], [0.9, 0.9]], [[0.2, 0.0]], headings=[0, math.pi, 0])
    res = task.step([np.zeros(2)] * 3)  # no move: the headings stay as set
    angle_all = (math.pi + 0.0 + math.pi) / 3
    team = math.exp(-0.2) * math.exp(-angle_all)
    without = [
        math.exp(-0.3) * math.exp(-math.pi),  # agents 1, 2: opposite headings
        math.exp(-0.2) * math.exp(-0.0),  # agents 0, 2: the same heading
        math.exp(-0.2) * math.exp(-math.pi),  # agents 0, 1
    ]
    np.testing.assert_allclose(res.rewards, team - np.array(without), atol=1e-12)
    assert res.score == pytest.approx(team)
    assert res.rewards[1] < 0  # agent 1 faces away from the others: the team is better without it


def test_difference_and_global_rewards_play_the_same_game() -> None:
    """Same draws and actions: the same states and the same score, step by step; what the
    others add without agent i does not depend on agent i's own move."""
    kw = {"n_agents": 4, "n_landmarks": 4, "coordination": False, "observation": PAPER_TEXT_LAYOUT}
    glob, diff = make(5, **kw), make(5, **kw, reward="difference")
    rng = np.random.default_rng(1)
    for _ in range(25):
        actions = [rng.uniform(-1, 1, 2) for _ in range(4)]
        g, d = glob.step(actions), diff.step(actions)
        for x, y in zip(g.next_states, d.next_states, strict=True):
            np.testing.assert_array_equal(x, y)
        assert g.score is None and d.score == g.rewards[0]
        assert np.all(d.rewards >= 0) and np.all(d.rewards <= d.score)
    lone = make(2, **kw, reward="difference")
    before = lone.step([np.zeros(2)] * 4)
    moved = lone.agents
    moved[0] = lone.landmarks[0]
    lone.set_state(moved, lone.landmarks)
    after = lone.step([np.zeros(2)] * 4)
    np.testing.assert_allclose(
        (after.score - after.rewards)[0], (before.score - before.rewards)[0], atol=1e-12
    )
    assert after.score > before.score and after.rewards[0] > before.rewards[0]


def test_difference_rewards_need_a_team() -> None:
    from channels.fields import FieldError

    with pytest.raises(FieldError, match="reward"):
        SpreadConfig(n_agents=1, reward="difference")
    with pytest.raises(FieldError, match="reward"):
        SpreadConfig(reward="shaped")


def test_distances_give_own_and_the_closest_other_agents_distance_per_landmark() -> None:
    task = make(n_agents=3, n_landmarks=2, coordination=False, observation=("distances",))
    obs = task.set_state([[0.0, 0.0], [0.5, 0.0], [0.0, -0.8]], [[0.0, 0.0], [0.6, 0.0]])
    # per landmark: (own distance, closest other agent's distance)
    np.testing.assert_allclose(obs[0], [0.0, 0.5, 0.6, 0.1], atol=1e-7)
    np.testing.assert_allclose(obs[1], [0.5, 0.0, 0.1, 0.6], atol=1e-7)
    np.testing.assert_allclose(obs[2], [0.8, 0.0, 1.0, 0.1], atol=1e-7)
    cfg = SpreadConfig(n_agents=3, n_landmarks=2, observation=("landmarks", "distances"))
    assert cfg.obs_dim() == 8 and cfg.column_of("distances") == 4


def test_distances_agree_with_the_relative_positions_they_are_made_of() -> None:
    kw = {"n_agents": 5, "n_landmarks": 4, "coordination": False}
    task = make(3, **kw, observation=("landmarks", "others", "distances"))
    obs = task.step([np.full(2, 0.3)] * 5).next_states
    for i, o in enumerate(obs):
        to_landmarks, others = o[:8].reshape(4, 2), o[8:16].reshape(4, 2)
        own = np.linalg.norm(to_landmarks, axis=1)
        # landmark k seen from agent j: (l_k - p_i) - (p_j - p_i)
        from_others = np.linalg.norm(to_landmarks[None, :, :] - others[:, None, :], axis=2)
        expected = np.stack([own, from_others.min(axis=0)], axis=1).ravel()
        np.testing.assert_allclose(o[16:], expected, atol=1e-6, err_msg=f"agent {i}")
    from channels.fields import FieldError

    with pytest.raises(FieldError, match="observation"):
        SpreadConfig(n_agents=1, observation=("distances",))
