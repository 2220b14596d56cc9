"""Scripted baselines: shapes, determinism, the rules themselves, and their config checks."""

from __future__ import annotations

import numpy as np
import pytest

from cosim.configload import ConfigError
from cosim.netrun import seeds
from cosim.runner import run_to_dir
from cosim.scenario import scenario_from_dict
from cosim.tasks.spread import SpreadConfig, SpreadTask
from learners import build_learners
from learners.conformance import check_learners
from learners.scripted import ScriptedConfig


def test_constant_conforms_with_unequal_agents() -> None:
    check_learners(ScriptedConfig(policy="constant", action=(0.5, -0.25)))


def test_nearest_landmark_conforms() -> None:
    check_learners(ScriptedConfig(policy="nearest_landmark"), obs_dims=(6, 8), act_dims=(2, 2))


def test_constant_repeats_the_vector_whatever_the_state() -> None:
    ln = build_learners(ScriptedConfig(action=(0.3, -0.7, 0.1)), (4, 2), (3, 2), seed=0)
    rng = np.random.default_rng(0)
    for explore in (True, False):
        acts = ln.act([rng.normal(size=4), rng.normal(size=2)], explore=explore)
        np.testing.assert_array_equal(acts[0], np.float32([0.3, -0.7, 0.1]))
        np.testing.assert_array_equal(acts[1], np.float32([0.3, -0.7]))
        assert all(a.dtype == np.float32 for a in acts)


def test_nearest_landmark_heads_for_the_closest_one() -> None:
    cfg = ScriptedConfig(policy="nearest_landmark", n_landmarks=3, landmark_offset=2, gain=10.0)
    ln = build_learners(cfg, (8, 8), (2, 2), seed=0)
    # agent 0: landmarks at (0.5, 0.5), (0.02, -0.03), (-0.9, 0) relative: the second is nearest
    s0 = np.float32([9, 9, 0.5, 0.5, 0.02, -0.03, -0.9, 0.0])
    # agent 1: the nearest is far, so the action saturates at the box
    s1 = np.float32([0, 0, 0.6, -0.8, 0.9, 0.9, -1.0, 1.0])
    a0, a1 = ln.act([s0, s1], explore=True)
    np.testing.assert_allclose(a0, [0.2, -0.3], rtol=1e-6)
    np.testing.assert_allclose(a1, [1.0, -1.0])


def test_own_landmark_heads_for_the_agents_own_index_whatever_is_nearer() -> None:
    cfg = ScriptedConfig(policy="own_landmark", n_landmarks=2, gain=10.0)
    ln = build_learners(cfg, (4, 4, 4), (2, 2, 2), seed=0)
    s = np.float32([0.01, 0.02, 0.5, -0.05])  # landmark 0 right here, landmark 1 farther
    a0, a1, a2 = ln.act([s, s, s], explore=False)
    np.testing.assert_allclose(a0, [0.1, 0.2], rtol=1e-6)  # agent 0: landmark 0
    np.testing.assert_allclose(a1, [1.0, -0.5], rtol=1e-6)  # agent 1: landmark 1 (clipped x)
    np.testing.assert_allclose(a2, a0)  # agent 2: landmark 2 mod 2 = 0
    check_learners(cfg, obs_dims=(4, 6), act_dims=(2, 2))


def test_own_landmark_covers_fixed_stations_without_collisions() -> None:
    """With as many fixed landmarks as agents, the convention ends on every landmark."""
    pos = (-0.5, -0.5, 0.5, -0.5, -0.5, 0.5, 0.5, 0.5)
    tcfg = SpreadConfig(
        n_agents=4, n_landmarks=4, coordination=False, horizon=40, landmark_positions=pos
    )
    task = SpreadTask(tcfg)
    ln = build_learners(ScriptedConfig(policy="own_landmark", n_landmarks=4), (8,) * 4, (2,) * 4, 0)
    states = task.reset(np.random.default_rng(2))
    for _ in range(40):  # 40 steps of 0.1 cross the square
        res = task.step(ln.act(states, explore=False))
        states = res.next_states
    np.testing.assert_allclose(task.agents, np.reshape(pos, (4, 2)), atol=1e-9)
    assert res.rewards[0] == pytest.approx(1.0)


def test_same_seed_same_actions_and_no_training() -> None:
    cfg = ScriptedConfig(policy="nearest_landmark")
    runs = []
    for _ in range(2):
        ln = build_learners(cfg, (6, 6), (2, 2), seed=3)
        rng = np.random.default_rng(1)
        runs.append([ln.act([rng.normal(size=6) for _ in range(2)], True) for _ in range(5)])
        assert ln.train_step() == {} and ln.n_policy_params(0) == 0
    for x, y in zip(runs[0], runs[1], strict=True):
        for a, b in zip(x, y, strict=True):
            np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize(
    ("cfg", "obs", "act", "field"),
    [
        (ScriptedConfig(action=(0.1,)), (3, 3), (2, 2), "action"),
        (ScriptedConfig(policy="nearest_landmark"), (4, 6), (2, 2), "n_landmarks"),
        (ScriptedConfig(policy="nearest_landmark", n_landmarks=1), (2, 2), (1, 1), "policy"),
    ],
)
def test_sizes_that_cannot_work_are_refused(cfg, obs, act, field) -> None:
    with pytest.raises(ValueError, match=rf"^{field}: "):
        build_learners(cfg, obs, act, seed=0)


@pytest.mark.parametrize(
    ("learner", "task", "field"),
    [
        ({"action": [2.0, 0.0]}, {}, "learner.action"),
        ({"action": []}, {}, "learner.action"),
        ({"action": "up"}, {}, "learner.action"),
        (
            {"policy": "nearest_landmark"},
            {"observation": ["others", "landmarks"]},
            "learner.landmark_offset",
        ),
        ({"policy": "nearest_landmark"}, {"observation": ["others"]}, "learner.policy"),
        ({"policy": "nearest_landmark", "n_landmarks": 2}, {}, "learner.n_landmarks"),
        ({"policy": "own_landmark"}, {"observation": ["others"]}, "learner.policy"),
        ({"policy": "own_landmark", "n_landmarks": 2}, {}, "learner.n_landmarks"),
        ({"policy": "teleport"}, {}, "learner.policy"),
    ],
)
def test_scenario_errors_name_the_field(learner, task, field) -> None:
    data = {
        "steps": 50,
        "task": {"kind": "spread", **task},
        "learner": {"kind": "scripted", **learner},
    }
    with pytest.raises(ConfigError) as exc:
        scenario_from_dict(data)
    assert exc.value.path.split("[")[0] == field, str(exc.value)


def _direct_loop(cfg: SpreadConfig, action: np.ndarray, rng: np.random.Generator, epochs: int):
    task = SpreadTask(cfg)
    out = []
    for _ in range(epochs):
        task.reset(rng)
        rewards = [task.step([action] * cfg.n_agents).rewards.mean() for _ in range(cfg.horizon)]
        out.append(float(np.mean(rewards)))
    return np.array(out)


def test_constant_scores_what_a_direct_loop_over_the_task_scores(tmp_path) -> None:
    action = [0.2, -0.05]
    data = {
        "name": "still",
        "seed": 11,
        "steps": 6 * 25,
        "task": {"kind": "spread"},
        "learner": {"kind": "scripted", "policy": "constant", "action": action},
        "train": {"eval_every": 3, "eval_episodes": 4},
    }
    sc = scenario_from_dict(data)
    run_to_dir(sc, tmp_path / "run", progress=False)
    import pandas as pd

    ep = pd.read_parquet(tmp_path / "run" / "epochs.parquet")
    ss = seeds(sc.seed)
    a = np.float32(action)
    train = _direct_loop(sc.task, a, np.random.default_rng(ss["task"]), 6)
    np.testing.assert_allclose(ep["reward"].to_numpy(), train, rtol=0, atol=1e-12)
    # the two evaluations draw 4 episodes each from the evaluation stream, in order
    ev = _direct_loop(sc.task, a, np.random.default_rng(ss["extra"]), 8).reshape(2, 4).mean(1)
    np.testing.assert_allclose(ep["eval_reward"].dropna().to_numpy(), ev, rtol=0, atol=1e-12)
