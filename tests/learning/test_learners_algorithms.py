"""3DPG / MADDPG / DDPG training steps against a plain autograd reimplementation.

The replay of each agent holds exactly one minibatch, so the sampled set is known (the
order does not matter for means). After one ``train_step`` the optimisers' gradient buffers
hold the critic gradient (from the pre-step parameters) and the actor gradient (through the
updated critic, as in the authors' code); both are compared with autograd on the plain,
per-agent reference update of ``learners.reference``, written from the paper's formulas.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from learner_batches import KINDS, assert_clip_step_matches_reference, make

from learners import (
    MaddpgConfig,
    OptimizerConfig,
    ThreeDpgConfig,
)
from learners.reference import PlainLoop, ReferenceUpdate


@pytest.mark.parametrize("kind", list(KINDS))
@pytest.mark.parametrize(("obs", "act"), [([3, 3], [2, 2]), ([2, 4, 3], [1, 2, 2])])
def test_gradients_match_the_plain_reference(kind: str, obs: list[int], act: list[int]) -> None:
    ln = make(KINDS[kind], obs, act)
    ref = ReferenceUpdate(ln, kind)
    actors, critics = ln.actors.clone(), ln.critics.clone()
    ln.train_step()
    for i in range(ln.n_agents):
        gc = ref.critic_grad(actors, critics, i)
        ga = ref.actor_grad(actors, ln.critics[0, i], i)  # through the updated critic
        assert torch.allclose(ln.critic_opt.grad[i], gc, rtol=1e-4, atol=1e-6), (kind, i)
        assert torch.allclose(ln.actor_opt.grad[i], ga, rtol=1e-4, atol=1e-6), (kind, i)
        assert gc.abs().sum() > 0 and ga.abs().sum() > 0
        # the authors' order: the actor step sees the critic after its update, not before
        stale = ref.actor_grad(actors, critics[0, i], i)
        assert not torch.allclose(ln.actor_opt.grad[i], stale, rtol=1e-3, atol=1e-6)


@pytest.mark.parametrize("kind", list(KINDS))
def test_actor_preact_penalty_gradient_matches_the_reference(kind: str) -> None:
    obs, act = [2, 4, 3], [1, 2, 2]
    # outputs far into the tanh's flat part, where the penalty is what moves them
    ln = make(KINDS[kind], obs, act, actor_preact_reg=0.3)
    with torch.no_grad():
        ln.actors[:, :, :, -ln.actor_layout.sizes[-1] :] += 2.0
    ref = ReferenceUpdate(ln, kind)
    actors = ln.actors.clone()
    ln.train_step()
    plain = make(KINDS[kind], obs, act)
    with torch.no_grad():
        plain.actors[:, :, :, -plain.actor_layout.sizes[-1] :] += 2.0
    plain.train_step()
    for i in range(ln.n_agents):
        ga = ref.actor_grad(actors, ln.critics[0, i], i)
        assert torch.allclose(ln.actor_opt.grad[i], ga, rtol=1e-4, atol=1e-6), (kind, i)
        assert not torch.allclose(ln.actor_opt.grad[i], plain.actor_opt.grad[i], atol=1e-4)


@pytest.mark.parametrize("kind", list(KINDS))
def test_a_clip_output_trains_as_the_reference_says(kind: str) -> None:
    """With ``actor_output: clip`` the towers' outputs, the gradients (on the box's edge
    only those pointing back inside) and the penalty all follow the plain reference."""
    obs, act = [2, 4, 3], [1, 2, 2]
    ln = make(KINDS[kind], obs, act, actor_output="clip", actor_preact_reg=0.1)
    with torch.no_grad():  # outputs on both sides of the box's edge
        ln.actors[:, :, :, -ln.actor_layout.sizes[-1] :] += 0.8
    actors = ln.actors.clone()
    assert_clip_step_matches_reference(ln, kind, atol=1e-6)
    tanh = make(KINDS[kind], obs, act, actor_preact_reg=0.1)
    with torch.no_grad():
        tanh.actors.copy_(actors)
    tanh.train_step()
    assert not torch.allclose(tanh.actor_opt.grad, ln.actor_opt.grad, atol=1e-4)


@pytest.mark.parametrize("kind", ["3dpg", "maddpg"])
def test_critic_state_columns_select_what_the_critic_sees(kind: str) -> None:
    ln = make(KINDS[kind], [3, 3], [2, 2], seed=7, critic_state_columns=(0, 2, 3, 5))
    assert ln.critic_layout.sizes[0] == 4 + 4
    ref = ReferenceUpdate(ln, kind)
    actors, critics = ln.actors.clone(), ln.critics.clone()
    ln.train_step()
    for i in range(2):
        assert torch.allclose(
            ln.critic_opt.grad[i], ref.critic_grad(actors, critics, i), rtol=1e-4, atol=1e-6
        )
        assert torch.allclose(
            ln.actor_opt.grad[i], ref.actor_grad(actors, ln.critics[0, i], i), rtol=1e-4, atol=1e-6
        )


def test_a_single_agent_3dpg_is_ddpg_with_its_own_state() -> None:
    ln = make(ThreeDpgConfig, [4], [2], seed=8)
    ref = ReferenceUpdate(ln, "3dpg")
    actors, critics = ln.actors.clone(), ln.critics.clone()
    ln.train_step()
    assert torch.allclose(
        ln.critic_opt.grad[0], ref.critic_grad(actors, critics, 0), rtol=1e-4, atol=1e-6
    )
    assert torch.allclose(
        ln.actor_opt.grad[0], ref.actor_grad(actors, ln.critics[0, 0], 0), rtol=1e-4, atol=1e-6
    )


def test_3dpg_and_maddpg_actor_gradients_differ_and_each_matches_its_reference() -> None:
    """Replay actions are uniform noise, unlike the copies' outputs: the two rules differ."""
    grads = {}
    for kind in ("3dpg", "maddpg"):
        ln = make(KINDS[kind], [3, 3], [2, 2], seed=4)
        ref = ReferenceUpdate(ln, kind)
        actors = ln.actors.clone()
        ln.train_step()
        grads[kind] = ln.actor_opt.grad.clone()
        for i in range(2):
            assert torch.allclose(
                grads[kind][i], ref.actor_grad(actors, ln.critics[0, i], i), rtol=1e-4, atol=1e-6
            )
        # the other rule's reference does not fit
        other = ReferenceUpdate(ln, "maddpg" if kind == "3dpg" else "3dpg")
        assert not torch.allclose(
            grads[kind][0], other.actor_grad(actors, ln.critics[0, 0], 0), rtol=1e-3, atol=1e-6
        )
    assert not torch.allclose(grads["3dpg"], grads["maddpg"], rtol=1e-3, atol=1e-6)


def test_3dpg_actor_step_uses_the_local_copy_not_the_true_peer_policy() -> None:
    ln = make(ThreeDpgConfig, [3, 3], [2, 2], seed=1)
    ref = ReferenceUpdate(ln, "3dpg")
    rng = np.random.default_rng(5)
    new = rng.normal(scale=0.5, size=ln.n_policy_params(1)).astype(np.float32)
    ln.set_peer_policy(0, 1, new)
    assert np.array_equal(ln.peer_policy(0, 1), new)
    assert not np.array_equal(ln.peer_policy(0, 1), ln.policy_params(1))
    actors = ln.actors.clone()
    true_peer = actors[0, 1, 1].clone()
    ln.train_step()
    with_copy = ref.actor_grad(actors, ln.critics[0, 0], 0)
    with_true = ref.actor_grad(actors, ln.critics[0, 0], 0, copies={1: true_peer})
    assert torch.allclose(ln.actor_opt.grad[0], with_copy, rtol=1e-4, atol=1e-6)
    assert not torch.allclose(ln.actor_opt.grad[0], with_true, rtol=1e-3, atol=1e-6)
    # the copy is a frozen input: the peer's own actor is untouched by agent 0's step
    assert torch.equal(ln.actors[0, 0, 1], actors[0, 0, 1])


def test_maddpg_actor_gradient_ignores_the_copies() -> None:
    a = make(MaddpgConfig, [3, 3], [2, 2], seed=2)
    b = make(MaddpgConfig, [3, 3], [2, 2], seed=2)
    b.set_peer_policy(0, 1, np.ones(b.n_policy_params(1), dtype=np.float32))
    a.train_step()
    b.train_step()
    assert torch.equal(a.actor_opt.grad[0], b.actor_opt.grad[0])
    # a received copy enters the critic target only through the slowly tracking target
    # copy: identical at the first step, different after one Polyak update
    assert torch.equal(a.critic_opt.grad[0], b.critic_opt.grad[0])
    a.train_step()
    b.train_step()
    assert not torch.equal(a.critic_opt.grad[0], b.critic_opt.grad[0])


def test_critic_target_uses_the_target_networks() -> None:
    ln = make(ThreeDpgConfig, [3, 3], [2, 2], seed=3)
    gen = torch.Generator().manual_seed(0)
    ln.actors[1] += 0.3 * torch.randn(ln.actors[1].shape, generator=gen)
    ln.critics[1] += 0.3 * torch.randn(ln.critics[1].shape, generator=gen)
    ref = ReferenceUpdate(ln, "3dpg")
    actors, critics = ln.actors.clone(), ln.critics.clone()
    ln.train_step()
    with_targets = ref.critic_grad(actors, critics, 0)
    online_only = torch.stack([actors[0], actors[0]]), torch.stack([critics[0], critics[0]])
    with_online = ref.critic_grad(*online_only, 0)
    assert torch.allclose(ln.critic_opt.grad[0], with_targets, rtol=1e-4, atol=1e-6)
    assert not torch.allclose(ln.critic_opt.grad[0], with_online, rtol=1e-3, atol=1e-6)


@pytest.mark.parametrize("kind", list(KINDS))
def test_polyak_update_of_critic_and_whole_joint_actor(kind: str) -> None:
    ln = make(KINDS[kind], [3, 3], [2, 2], seed=6)
    ln.set_peer_policy(0, 1, np.full(ln.n_policy_params(1), 0.1, dtype=np.float32))
    before = ln.actors[1].clone(), ln.critics[1].clone()
    ln.train_step()
    tau = ln.cfg.tau
    expect_a = before[0] + tau * (ln.actors[0] - before[0])
    expect_c = before[1] + tau * (ln.critics[0] - before[1])
    assert torch.allclose(ln.actors[1], expect_a, atol=1e-6)
    assert torch.allclose(ln.critics[1], expect_c, atol=1e-6)
    # the target copy moved a fraction tau towards the newly received copy
    assert not torch.equal(ln.actors[1, 0, 1], before[0][0, 1])


def test_agents_below_learning_starts_do_not_change_at_all() -> None:
    ln = make(ThreeDpgConfig, [3, 3], [2, 2], fill=False, replay_capacity=32, learning_starts=16)
    rng = np.random.default_rng(0)
    for i, n in ((0, 20), (1, 15)):
        ln.store(
            i,
            rng.normal(size=(n, 6)),
            rng.uniform(-1, 1, (n, 4)),
            rng.normal(size=n),
            rng.normal(size=(n, 6)),
        )
    assert ln.ready() == [True, False]
    opt_keys = ("exp_avg", "exp_avg_sq")
    snap = {
        "actors": ln.actors[:, 1].clone(),
        "critics": ln.critics[:, 1].clone(),
        **{f"a_{k}": getattr(ln.actor_opt, k)[1].clone() for k in opt_keys},
        **{f"c_{k}": getattr(ln.critic_opt, k)[1].clone() for k in opt_keys},
    }
    a0 = ln.actors[:, 0].clone()
    metrics = {}
    for _ in range(3):
        metrics = ln.train_step()
    assert torch.equal(ln.actors[:, 1], snap["actors"])
    assert torch.equal(ln.critics[:, 1], snap["critics"])
    for k in opt_keys:
        assert torch.equal(getattr(ln.actor_opt, k)[1], snap[f"a_{k}"])
        assert torch.equal(getattr(ln.critic_opt, k)[1], snap[f"c_{k}"])
    assert ln.actor_opt.steps == [3, 0] and ln.critic_opt.steps == [3, 0]
    assert not torch.equal(ln.actors[:, 0], a0)
    assert "losses/critic/0" in metrics and "losses/critic/1" not in metrics
    # once agent 1 is ready it starts at step 0 (the largest step size)
    ln.store(1, rng.normal(size=(1, 6)), rng.uniform(-1, 1, (1, 4)), [0.0], rng.normal(size=6))
    metrics = ln.train_step()
    assert metrics["lr/critic/1"] == pytest.approx(0.05) and ln.actor_opt.steps == [4, 1]


def test_nothing_ready_is_a_no_op() -> None:
    ln = make(ThreeDpgConfig, [3, 3], [2, 2], fill=False)
    state = ln.gen_sample.get_state()
    assert ln.train_step() == {}
    assert torch.equal(ln.gen_sample.get_state(), state)


def test_metrics_are_namespaced_per_agent_and_use_the_paper_schedule() -> None:
    ln = make(ThreeDpgConfig, [3, 3], [2, 2], optimizer=OptimizerConfig())
    m = ln.train_step()
    c = float(np.exp(-6))
    for i in range(2):
        assert m[f"lr/actor/{i}"] == pytest.approx(c)
        assert m[f"lr/critic/{i}"] == pytest.approx(2 * c)
        assert np.isfinite(m[f"losses/critic/{i}"]) and np.isfinite(m[f"losses/actor/{i}"])
        assert f"values/q/{i}" in m
    m = ln.train_step()
    assert m["lr/actor/0"] == pytest.approx(c / (1 / 1000 + 1))


@pytest.mark.parametrize("kind", list(KINDS))
def test_the_plain_loop_takes_the_same_steps_as_the_learners(kind: str) -> None:
    """The benchmark's baseline is a faithful per-agent loop: from the same parameters and
    the same minibatch (the whole replay), Adam, the schedules and Polyak included, its
    parameters after three steps are the batched learners' parameters."""
    ln = make(KINDS[kind], [3, 3], [2, 2], seed=9)
    plain = PlainLoop(ln, seed=0)
    for _ in range(3):
        ln.train_step()
        plain.train_step()
    assert torch.allclose(plain.critics, ln.critics, atol=1e-5)
    assert torch.allclose(plain.actors, ln.actors, atol=1e-5)
    start = make(KINDS[kind], [3, 3], [2, 2], seed=9)
    assert not torch.allclose(plain.critics[0], start.critics[0])
    assert not torch.allclose(plain.actors[0], start.actors[0])


@pytest.mark.parametrize("kind", list(KINDS))
def test_a_switched_discount_trains_as_the_final_one(kind: str) -> None:
    """A ramp that is over before the first step gives the very steps of a constant
    ``gamma_final``; a ramp not yet begun those of the first ``gamma``."""
    switched = make(KINDS[kind], [3, 3], [2, 2], seed=4, gamma=0.3, gamma_final=0.9)
    not_yet = make(KINDS[kind], [3, 3], [2, 2], seed=4, gamma_final=0.3, gamma_ramp=[50, 60])
    plain = make(KINDS[kind], [3, 3], [2, 2], seed=4)  # gamma 0.9
    for _ in range(3):
        switched.train_step()
        not_yet.train_step()
        plain.train_step()
    assert torch.equal(switched.critics, plain.critics)
    assert torch.equal(switched.actors, plain.actors)
    assert torch.equal(not_yet.critics, plain.critics)
    low = make(KINDS[kind], [3, 3], [2, 2], seed=4, gamma=0.3)
    low.train_step()
    assert not torch.allclose(low.critics, plain.critics)


@pytest.mark.parametrize("kind", list(KINDS))
def test_a_ramped_discount_enters_the_critic_target(kind: str) -> None:
    """Mid-ramp, the critic gradient is the reference's at that step's discount (0.6 here),
    and not the one at either end of the ramp."""
    ln = make(KINDS[kind], [3, 3], [2, 2], seed=5, gamma=0.3, gamma_final=0.9, gamma_ramp=[4, 6])
    ln.train_calls = 5
    assert ln.discount() == pytest.approx(0.6)
    actors, critics = ln.actors.clone(), ln.critics.clone()
    ref = ReferenceUpdate(ln, kind)
    ln.train_step()
    for i in range(ln.n_agents):
        gc = ref.critic_grad(actors, critics, i)
        assert torch.allclose(ln.critic_opt.grad[i], gc, rtol=1e-4, atol=1e-6), (kind, i)
        for end in (4, 6):
            other = ReferenceUpdate(ln, kind, step=end).critic_grad(actors, critics, i)
            assert not torch.allclose(ln.critic_opt.grad[i], other, rtol=1e-3, atol=1e-6)


@pytest.mark.parametrize("kind", list(KINDS))
def test_updates_per_step_are_that_many_gradient_steps(kind: str) -> None:
    """One call with ``updates_per_step: 3`` is three calls with 1, bit for bit (sampler
    draws, step sizes, the discount ramp and Polyak), and counts three train calls."""
    ramp = {"gamma": 0.3, "gamma_final": 0.9, "gamma_ramp": [1, 5]}
    triple = make(KINDS[kind], [3, 3], [2, 2], seed=6, updates_per_step=3, **ramp)
    single = make(KINDS[kind], [3, 3], [2, 2], seed=6, **ramp)
    for _ in range(2):
        metrics = triple.train_step()
        for _ in range(3):
            last = single.train_step()
        assert metrics == last
    assert triple.train_calls == single.train_calls == 6
    assert torch.equal(triple.critics, single.critics)
    assert torch.equal(triple.actors, single.actors)
    once = make(KINDS[kind], [3, 3], [2, 2], seed=6, **ramp)
    once.train_step()
    assert not torch.equal(once.critics, triple.critics)
