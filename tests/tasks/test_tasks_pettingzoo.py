"""Tests of the PettingZoo adapter on mpe2 simple_spread_v4 and on a small fake env."""

from __future__ import annotations

import sys
import types
from typing import Any

import numpy as np
import pytest

pytest.importorskip("mpe2")
from gymnasium import spaces

from cosim.tasks import PettingZooConfig, PettingZooTask, TaskConfig, build_task

SPREAD = {"env": "mpe2.simple_spread_v4", "kwargs": {"N": 2, "continuous_actions": True}}


def make(**kw: Any) -> PettingZooTask:
    task = build_task(PettingZooConfig(**{**SPREAD, **kw}))
    assert isinstance(task, PettingZooTask)
    return task


def test_registered_and_defaults_to_simple_spread() -> None:
    assert TaskConfig.registry["pettingzoo"] is PettingZooConfig
    cfg = PettingZooConfig()
    assert cfg.env == SPREAD["env"] and cfg.kwargs == SPREAD["kwargs"]


def test_spec_of_simple_spread() -> None:
    task = make()
    assert task.agent_ids == ("agent_0", "agent_1")
    assert task.spec.n_agents == 2
    assert task.spec.obs_dims == (12, 12)
    assert task.spec.act_dims == (5, 5)
    assert task.spec.horizon == 25
    task.close()


def test_action_mapping_onto_box_bounds() -> None:
    task = make()
    low = task.to_env_actions([-np.ones(5), np.ones(5)])
    assert low["agent_0"].dtype == np.float32
    np.testing.assert_array_equal(low["agent_0"], np.zeros(5))  # -1 -> low = 0
    np.testing.assert_array_equal(low["agent_1"], np.ones(5))  # 1 -> high = 1
    mid = task.to_env_actions([np.zeros(5), np.array([-0.5, 0.5, 3.0, -3.0, 0.0])])
    np.testing.assert_allclose(mid["agent_0"], np.full(5, 0.5))
    np.testing.assert_allclose(mid["agent_1"], [0.25, 0.75, 1.0, 0.0, 0.5])


def test_step_sends_the_mapped_actions(monkeypatch: pytest.MonkeyPatch) -> None:
    task = make()
    task.reset(np.random.default_rng(0))
    sent: list[dict[str, np.ndarray]] = []
    real_step = task.env.step

    def spy(actions: dict[str, np.ndarray]) -> Any:
        sent.append(actions)
        return real_step(actions)

    monkeypatch.setattr(task.env, "step", spy)
    task.step([-np.ones(5), np.ones(5)])
    np.testing.assert_array_equal(sent[0]["agent_0"], np.zeros(5))
    np.testing.assert_array_equal(sent[0]["agent_1"], np.ones(5))


def test_full_episode_runs_to_done() -> None:
    task = make()
    states = task.reset(np.random.default_rng(1))
    assert [s.shape for s in states] == [(12,), (12,)]
    assert all(s.dtype == np.float32 for s in states)
    rng = np.random.default_rng(2)
    dones = []
    for _ in range(25):
        res = task.step([rng.uniform(-1, 1, 5) for _ in range(2)])
        assert res.rewards.shape == (2,) and np.all(np.isfinite(res.rewards))
        assert [s.shape for s in res.next_states] == [(12,), (12,)]
        dones.append(res.done)
    assert dones == [False] * 24 + [True]
    with pytest.raises(RuntimeError, match="call reset"):
        task.step([np.zeros(5), np.zeros(5)])
    task.reset(np.random.default_rng(3))  # a new episode after done
    assert task.step([np.zeros(5), np.zeros(5)]).done is False


def test_configured_horizon_ends_episode_early() -> None:
    task = make(horizon=10)
    assert task.spec.horizon == 10
    task.reset(np.random.default_rng(0))
    dones = [task.step([np.zeros(5), np.zeros(5)]).done for _ in range(10)]
    assert dones == [False] * 9 + [True]
    with pytest.raises(ValueError, match=r"^horizon: 30 exceeds"):
        make(horizon=30)


def test_horizon_read_from_env() -> None:
    task = make(kwargs={"N": 2, "continuous_actions": True, "max_cycles": 7})
    assert task.spec.horizon == 7
    task.reset(np.random.default_rng(0))
    dones = [task.step([np.zeros(5), np.zeros(5)]).done for _ in range(7)]
    assert dones == [False] * 6 + [True]


def rollout(seed: int) -> list[np.ndarray]:
    task = make()
    out = list(task.reset(np.random.default_rng(seed)))
    for k in range(6):
        res = task.step([np.full(5, np.sin(k)), np.full(5, np.cos(k))])
        out += [*res.next_states, res.rewards]
    task.close()
    return out


def test_same_seed_same_episode() -> None:
    a, b, c = rollout(7), rollout(7), rollout(8)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    assert not np.array_equal(a[0], c[0])


def test_discrete_actions_are_rejected() -> None:
    with pytest.raises(ValueError, match=r"^env: agent 'agent_0' .* not a Box"):
        make(kwargs={"N": 2, "continuous_actions": False})


def test_missing_module_is_named() -> None:
    with pytest.raises(ValueError, match=r"^env: cannot import module 'no_such_pkg\.envs'"):
        make(env="no_such_pkg.envs")
    with pytest.raises(ValueError, match=r"^env: module 'json' has no parallel_env"):
        make(env="json")


class FakeEnv:
    """Two agents with different sizes and a non-unit Box; agent "b" ends at step 3."""

    possible_agents = ("a", "b")

    def __init__(self, unbounded: bool = False, truncate: bool = False) -> None:
        high = np.inf if unbounded else 3.0
        self.truncate = truncate
        self._act = {
            "a": spaces.Box(-2.0, high, (2, 2), np.float64),
            "b": spaces.Box(np.array([0.0, 10.0], np.float32), np.array([1.0, 20.0], np.float32)),
        }
        self._obs = {"a": spaces.Box(-1.0, 1.0, (3,)), "b": spaces.Discrete(4)}
        self.agents: list[str] = []
        self.t = 0

    def observation_space(self, agent: str) -> spaces.Space:
        return self._obs[agent]

    def action_space(self, agent: str) -> spaces.Space:
        return self._act[agent]

    def reset(self, seed: int | None = None, options: Any = None) -> tuple[dict, dict]:
        self.agents, self.t = list(self.possible_agents), 0
        return {"a": np.full(3, seed % 7 / 10.0), "b": 2}, {"a": {}, "b": {}}

    def step(self, actions: dict[str, np.ndarray]) -> tuple[dict, ...]:
        self.t += 1
        ended = self.t >= 3
        obs = {"a": np.clip(actions["a"].reshape(-1)[:3], -1, 1), "b": 1}
        rewards = {"a": float(actions["a"].sum()), "b": float(actions["b"][1])}
        terms = {"a": False, "b": ended and not self.truncate}
        truncs = {"a": False, "b": ended and self.truncate}
        return obs, rewards, terms, truncs, {"a": {}, "b": {}}

    def close(self) -> None:
        pass


@pytest.fixture
def fake_module(monkeypatch: pytest.MonkeyPatch) -> str:
    module = types.ModuleType("fake_pz_env")
    module.parallel_env = FakeEnv  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "fake_pz_env", module)
    return "fake_pz_env"


@pytest.mark.parametrize("truncate", [False, True])
def test_heterogeneous_agents_and_episode_end(fake_module: str, truncate: bool) -> None:
    cfg = PettingZooConfig(env=fake_module, kwargs={"truncate": truncate}, horizon=50)
    task = build_task(cfg)
    assert task.spec.obs_dims == (3, 4)  # Discrete(4) flattens to one-hot
    assert task.spec.act_dims == (4, 2)
    states = task.reset(np.random.default_rng(0))
    np.testing.assert_array_equal(states[1], np.array([0, 0, 1, 0], dtype=np.float32))
    res = task.step([np.array([-1.0, 1.0, 0.0, 1.0]), np.array([0.0, 1.0])])
    np.testing.assert_allclose(res.rewards, [-2.0 + 3.0 + 0.5 + 3.0, 20.0])
    assert res.done is False and res.terminated is False
    assert task.step([np.zeros(4), np.zeros(2)]).terminated is False
    last = task.step([np.zeros(4), np.zeros(2)])
    assert last.done is True  # agent "b" ended
    assert last.terminated is (not truncate)  # a time limit is not a terminal state


@pytest.mark.parametrize("truncate", [False, True])
def test_terminal_steps_reach_the_replay_as_no_bootstrap(fake_module: str, truncate: bool) -> None:
    """Over an ideal channel every agent stores every global tuple in step order; the fake
    env ends each episode at its third step, terminally or by truncation."""
    from cosim.lockstep import Lockstep
    from cosim.scenario import scenario_from_dict

    sc = scenario_from_dict(
        {
            "name": "terminal",
            "seed": 0,
            "steps": 30,
            "network": {"topology": {"kind": "full", "n_agents": 2}, "channel": {"kind": "ideal"}},
            "task": {
                "kind": "pettingzoo",
                "env": fake_module,
                "kwargs": {"truncate": truncate},
                "horizon": 50,
            },
            "learner": {
                "kind": "3dpg",
                "critic": {"hidden": [8]},
                "batch_size": 4,
                "learning_starts": 8,
                "replay_capacity": 100,
            },
            "train": {"eval_every": 0},
        }
    )
    ls = Lockstep(sc)
    ls.run(progress=False)
    ln = ls.learners
    for i in range(2):
        n = ln.replay_size(i)
        assert n >= 27
        boot = ln.replay.agent_rows(i)[:, ln.bootstrap_column].numpy()
        expected = np.where((np.arange(n) % 3 == 2) & (not truncate), 0.0, 1.0)
        np.testing.assert_array_equal(boot, expected)


def test_fake_env_action_mapping(fake_module: str) -> None:
    task = PettingZooConfig(env=fake_module, kwargs={}, horizon=5).build()
    mapped = task.to_env_actions([np.array([-1.0, 1.0, 0.0, -5.0]), np.array([1.0, 0.0])])
    assert mapped["a"].shape == (2, 2) and mapped["a"].dtype == np.float64
    np.testing.assert_allclose(mapped["a"], [[-2.0, 3.0], [0.5, -2.0]])
    np.testing.assert_allclose(mapped["b"], [1.0, 15.0])


def test_fake_env_needs_horizon_and_bounds(fake_module: str) -> None:
    with pytest.raises(ValueError, match=r"^horizon: 'fake_pz_env' exposes no max_cycles"):
        PettingZooConfig(env=fake_module, kwargs={}).build()
    with pytest.raises(ValueError, match=r"^env: agent 'a' .* unbounded Box"):
        PettingZooConfig(env=fake_module, kwargs={"unbounded": True}, horizon=5).build()
