"""Persistence and determinism: resume bit-identically, same seed gives the same run."""

from __future__ import annotations

import io

import numpy as np
import pytest
import torch

from learners import (
    LearnerConfig,
    Learners,
    NetConfig,
    OptimizerConfig,
    RandomConfig,
    build_learners,
)

OBS, ACT = [3, 4], [2, 1]


def tiny(kind: str) -> LearnerConfig:
    cls = LearnerConfig.registry[kind]
    if cls is RandomConfig:
        return cls(replay_capacity=40)
    return cls(
        actor=NetConfig(hidden=(6, 3), out_init=0.01),
        critic=NetConfig(hidden=(9, 5)),
        batch_size=8,
        learning_starts=16,
        replay_capacity=40,
        optimizer=OptimizerConfig(actor_lr=0.05, critic_lr=0.05),
    )


class Env:
    """A tiny random-walk task whose state survives across learner objects."""

    def __init__(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)
        self.s = [self.rng.normal(size=o) for o in OBS]


def episode(ln: Learners, env: Env, steps: int) -> list[object]:
    """A closed loop: act, store the global tuple at every agent, train."""
    log: list[object] = []
    rng, s = env.rng, env.s
    for _ in range(steps):
        acts = ln.act(s, explore=True)
        s2 = [x + 0.1 * rng.normal(size=x.shape) for x in s]
        g_s, g_a, g_s2 = np.concatenate(s), np.concatenate(acts), np.concatenate(s2)
        for i in range(ln.n_agents):
            ln.store(i, g_s, g_a, [float(-np.abs(g_s2).sum())], g_s2)
        log.append([a.tolist() for a in acts])
        log.append(sorted(ln.train_step().items()))
        s = s2
    env.s = s
    return log


def tensors(state: object, prefix: str = "") -> dict[str, object]:
    """Flatten a state dict into {path: leaf}."""
    out: dict[str, object] = {}
    if isinstance(state, dict):
        for k, v in state.items():
            out.update(tensors(v, f"{prefix}/{k}"))
    elif isinstance(state, (list, tuple)):
        for k, v in enumerate(state):
            out.update(tensors(v, f"{prefix}/{k}"))
    else:
        out[prefix] = state
    return out


def assert_same_state(a: Learners, b: Learners) -> None:
    ta, tb = tensors(a.state_dict()), tensors(b.state_dict())
    assert ta.keys() == tb.keys()
    for k, va in ta.items():
        vb = tb[k]
        if isinstance(va, torch.Tensor):
            assert torch.equal(va, vb), k  # type: ignore[arg-type]
        else:
            assert va == vb, k


@pytest.mark.parametrize("kind", ["3dpg", "maddpg", "ddpg", "random"])
def test_resume_is_bit_identical(kind: str) -> None:
    cfg = tiny(kind)
    straight = build_learners(cfg, OBS, ACT, seed=11)
    log_straight = episode(straight, Env(0), 30)

    first = build_learners(cfg, OBS, ACT, seed=11)
    env = Env(0)
    log = episode(first, env, 20)
    buf = io.BytesIO()
    torch.save(first.state_dict(), buf)
    buf.seek(0)
    state = torch.load(buf, weights_only=True)
    resumed = build_learners(cfg, OBS, ACT, seed=999)  # the state overrides everything
    resumed.load_state_dict(state)
    log += episode(resumed, env, 10)

    assert log == log_straight
    assert_same_state(resumed, straight)


@pytest.mark.parametrize("kind", ["3dpg", "maddpg", "ddpg", "random"])
def test_same_seed_same_run_other_seed_other_run(kind: str) -> None:
    cfg = tiny(kind)
    logs = [episode(build_learners(cfg, OBS, ACT, seed=s), Env(0), 25) for s in (5, 5, 6)]
    assert logs[0] == logs[1]
    assert logs[0] != logs[2]


def test_load_rejects_a_state_of_other_sizes_or_kind() -> None:
    a = build_learners(tiny("3dpg"), OBS, ACT, seed=0)
    b = build_learners(tiny("3dpg"), [3, 5], ACT, seed=0)
    with pytest.raises(ValueError, match=r"^obs_dims: "):
        b.load_state_dict(a.state_dict())
    c = build_learners(tiny("maddpg"), OBS, ACT, seed=0)
    with pytest.raises(ValueError, match=r"^kind: "):
        c.load_state_dict(a.state_dict())
