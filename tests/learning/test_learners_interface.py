"""The Learners interface: acting, policy exchange, replay, sizes, the random baseline."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from learners import (
    ActorCriticLearners,
    ExplorationConfig,
    LearnerConfig,
    NetConfig,
    RandomConfig,
    ThreeDpgConfig,
    build_learners,
)

KINDS = ["3dpg", "maddpg", "ddpg", "random"]


def tiny(kind: str, **kw: object) -> LearnerConfig:
    cls = LearnerConfig.registry[kind]
    if cls is RandomConfig:
        return cls(replay_capacity=64)
    base = dict(
        actor=NetConfig(hidden=(6, 3), out_init=0.01),
        critic=NetConfig(hidden=(8, 4)),
        batch_size=8,
        learning_starts=8,
        replay_capacity=64,
    )
    base.update(kw)
    return cls(**base)


def fill(ln: object, obs: list[int], act: list[int], n: int, seed: int = 0) -> None:
    rng = np.random.default_rng(seed)
    for i in range(len(obs)):
        ln.store(
            i,
            rng.normal(size=(n, sum(obs))),
            rng.uniform(-1, 1, (n, sum(act))),  # type: ignore[attr-defined]
            rng.normal(size=n),
            rng.normal(size=(n, sum(obs))),
        )


def test_paper_actor_vector_is_986_numbers() -> None:
    ln = build_learners(ThreeDpgConfig(), [6, 6], [2, 2], seed=0)
    assert ln.n_policy_params(0) == ln.n_policy_params(1) == 986
    p = ln.policy_params(0)
    assert p.dtype == np.float32 and p.shape == (986,)


@pytest.mark.parametrize("kind", ["3dpg", "maddpg", "ddpg"])
def test_heterogeneous_sizes_train_and_keep_padding_zero(kind: str) -> None:
    obs, act = [2, 5, 3], [3, 1, 2]
    ln = build_learners(tiny(kind), obs, act, seed=1)
    assert isinstance(ln, ActorCriticLearners)
    for i, (o, a) in enumerate(zip(obs, act, strict=True)):
        assert ln.n_policy_params(i) == o * 6 + 6 + 6 * 3 + 3 + 3 * a + a
    fill(ln, obs, act, 20)
    for _ in range(5):
        m = ln.train_step()
    assert all(np.isfinite(v) for v in m.values()) and len(m) == 5 * 3
    # padded parameters (beyond an agent's real sizes) stay exactly zero, all copies included
    for i in range(3):
        for j in range(3):
            row = ln.actors[:, i, j].clone()
            row[:, ln.real_index[j]] = 0.0
            assert torch.all(row == 0), (i, j)
    acts = ln.act([np.ones(o) for o in obs], explore=True)
    assert [a.shape for a in acts] == [(3,), (1,), (2,)]


def test_policy_copies_start_random_and_round_trip() -> None:
    obs, act = [2, 4], [1, 3]
    ln = build_learners(tiny("3dpg"), obs, act, seed=2)
    assert ln.peer_policy(0, 1).shape == (ln.n_policy_params(1),)
    # Algorithm 1: copies are independent random draws, not the peers' actors
    assert not np.allclose(ln.peer_policy(0, 1), ln.policy_params(1))
    assert not np.allclose(ln.peer_policy(1, 0), ln.policy_params(0))
    ln.set_peer_policy(1, 0, ln.policy_params(0))
    assert np.array_equal(ln.peer_policy(1, 0), ln.policy_params(0))
    with pytest.raises(ValueError, match=r"^params: "):
        ln.set_peer_policy(1, 0, np.zeros(3))
    with pytest.raises(ValueError, match=r"^origin: "):
        ln.set_peer_policy(1, 1, ln.policy_params(1))
    with pytest.raises(ValueError, match=r"^receiver: "):
        ln.set_peer_policy(2, 0, ln.policy_params(0))


@pytest.mark.parametrize("kind", ["3dpg", "maddpg", "random"])
@pytest.mark.parametrize("obs, act", [([2, 4, 3], [1, 3, 2]), ([3, 3, 3], [2, 2, 2])])
def test_batched_copies_equal_single_calls_in_order(
    kind: str, obs: list[int], act: list[int]
) -> None:
    one = build_learners(tiny(kind), obs, act, seed=4)
    many = build_learners(tiny(kind), obs, act, seed=4)
    rng = np.random.default_rng(0)
    updates = [
        (r, o, rng.normal(size=one.n_policy_params(o)).astype(np.float32))
        for r, o in [(0, 1), (2, 1), (1, 0), (0, 2), (0, 1)]  # (0, 1) twice: the later wins
    ]
    for r, o, p in updates:
        one.set_peer_policy(r, o, p)
    many.set_peer_policies(updates)
    for r in range(3):
        for o in range(3):
            if r != o:
                assert np.array_equal(one.peer_policy(r, o), many.peer_policy(r, o))
    if kind != "random":
        assert np.array_equal(many.peer_policy(0, 1), updates[-1][2])
        assert torch.equal(one.actors, many.actors)


@pytest.mark.parametrize("sizes", [([3, 3, 3, 3], [2, 2, 2, 2]), ([2, 4, 3, 3], [1, 3, 2, 2])])
def test_one_shared_version_reaches_every_receiver(sizes: tuple[list[int], list[int]]) -> None:
    """A broadcast version (one object for all receivers) is written as one row."""
    obs, act = sizes
    shared = build_learners(tiny("3dpg"), obs, act, seed=5)
    copies = build_learners(tiny("3dpg"), obs, act, seed=5)
    v = np.random.default_rng(1).normal(size=shared.n_policy_params(2)).astype(np.float32)
    shared.set_peer_policies([(r, 2, v) for r in (0, 1, 3)])
    copies.set_peer_policies([(r, 2, v.copy()) for r in (0, 1, 3)])
    assert torch.equal(shared.actors, copies.actors)
    assert all(np.array_equal(shared.peer_policy(r, 2), v) for r in (0, 1, 3))
    bad = np.full_like(v, np.inf)
    with pytest.raises(ValueError, match=r"^params: contains non-finite"):
        shared.set_peer_policies([(0, 2, v), (1, 2, bad), (3, 2, bad)])
    assert np.array_equal(shared.peer_policy(1, 2), v)


def test_batched_copies_reject_bad_input() -> None:
    ln = build_learners(tiny("3dpg"), [2, 4], [1, 3], seed=2)
    good = ln.policy_params(0)
    before = ln.peer_policy(1, 0)
    with pytest.raises(ValueError, match=r"^params: expected"):
        ln.set_peer_policies([(1, 0, good), (1, 0, np.zeros(3))])
    assert np.array_equal(ln.peer_policy(1, 0), before)  # nothing half-written
    with pytest.raises(ValueError, match=r"^params: contains non-finite"):
        ln.set_peer_policies([(1, 0, np.full_like(good, np.nan))])
    with pytest.raises(ValueError, match=r"^origin: "):
        ln.set_peer_policies([(1, 1, ln.policy_params(1))])
    with pytest.raises(ValueError, match=r"^receiver: "):
        ln.set_peer_policies([(5, 0, good)])


def test_policy_params_is_a_copy_of_the_current_actor() -> None:
    obs, act = [3, 3], [2, 2]
    ln = build_learners(tiny("3dpg"), obs, act, seed=3)
    fill(ln, obs, act, 16)
    p0 = ln.policy_params(0)
    p0[:] = 0.0  # modifying the returned array does not touch the learner
    assert not np.all(ln.policy_params(0) == 0)
    before = ln.policy_params(0)
    ln.train_step()
    assert not np.array_equal(before, ln.policy_params(0))


def test_act_uses_each_agents_own_actor_and_clips() -> None:
    obs, act = [3, 2], [2, 1]
    ln = build_learners(
        tiny("3dpg", exploration=ExplorationConfig(kind="gaussian", sigma=50.0)), obs, act, seed=4
    )
    s = [np.array([0.5, -1.0, 2.0]), np.array([1.0, 0.0])]
    greedy = ln.act(s, explore=False)
    assert all(a.dtype == np.float32 for a in greedy)
    with torch.no_grad():
        for i in range(2):
            w = ln.actors[0, i, i]
            x = torch.zeros(1, 1, ln.max_obs)
            x[0, 0, : obs[i]] = torch.as_tensor(s[i])
            layers = ln.actor_layout.layers(w.unsqueeze(0))
            h = x
            for k, (wk, bk) in enumerate(layers):
                h = torch.baddbmm(bk, h, wk)
                h = torch.tanh(h) if k == len(layers) - 1 else torch.nn.functional.gelu(h)
            assert np.allclose(greedy[i], h[0, 0, : act[i]].numpy(), atol=1e-6)
    noisy = ln.act(s, explore=True)
    assert all(np.all(np.abs(a) <= 1.0) for a in noisy)
    assert any(np.any(np.abs(a) == 1.0) for a in noisy)  # huge noise: clipped
    with pytest.raises(ValueError, match=r"^local_states: "):
        ln.act([np.zeros(3), np.zeros(3)], explore=False)


def test_reset_noise_restarts_the_ou_process() -> None:
    ln = build_learners(tiny("3dpg"), [3, 3], [2, 2], seed=5)
    s = [np.zeros(3), np.zeros(3)]
    first = ln.act(s, explore=True)
    for _ in range(5):
        ln.act(s, explore=True)
    assert isinstance(ln, ActorCriticLearners)
    assert not torch.all(ln.noise.x == 0)
    ln.reset_noise()
    assert torch.all(ln.noise.x == 0)
    assert not np.allclose(ln.act(s, explore=True)[0], first[0])  # fresh draws, same start


@pytest.mark.parametrize("kind", KINDS)
def test_store_shapes_and_replay_size(kind: str) -> None:
    ln = build_learners(tiny(kind), [3, 2], [1, 2], seed=0)
    ln.store(0, np.zeros((4, 5)), np.zeros((4, 3)), np.zeros(4), np.zeros((4, 5)))
    ln.store(0, np.zeros(5), np.zeros(3), 1.0, np.zeros(5))  # one tuple, no batch axis
    assert ln.replay_size(0) == 5 and ln.replay_size(1) == 0
    with pytest.raises(ValueError, match=r"^s: "):
        ln.store(1, np.zeros((4, 4)), np.zeros((4, 3)), np.zeros(4), np.zeros((4, 5)))
    with pytest.raises(ValueError, match=r"^s: "):
        ln.store(1, np.zeros((4, 5)), np.zeros((4, 3)), np.zeros(3), np.zeros((4, 5)))
    with pytest.raises(ValueError, match=r"^agent: "):
        ln.store(2, np.zeros(5), np.zeros(3), 0.0, np.zeros(5))


def test_random_baseline() -> None:
    ln = build_learners(RandomConfig(), [3, 2], [2, 4], seed=0)
    assert ln.n_policy_params(0) == 0 and ln.policy_params(1).size == 0
    ln.set_peer_policy(0, 1, np.zeros(0))
    assert ln.peer_policy(0, 1).size == 0
    acts = [ln.act([np.zeros(3), np.zeros(2)], explore=False) for _ in range(200)]
    flat = np.concatenate([np.concatenate(a) for a in acts])
    assert flat.min() >= -1 and flat.max() <= 1 and flat.std() == pytest.approx(1 / 3**0.5, 0.1)
    assert [a.shape for a in acts[0]] == [(2,), (4,)]
    fill(ln, [3, 2], [2, 4], 10)
    assert ln.train_step() == {} and ln.replay_size(0) == 10
