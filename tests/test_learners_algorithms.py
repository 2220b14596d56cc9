"""3DPG / MADDPG / DDPG training steps against a plain autograd reimplementation.

The replay of each agent holds exactly one minibatch, so the sampled set is known (the
order does not matter for means). After one ``train_step`` the optimisers' gradient buffers
hold the critic gradient (from the pre-step parameters) and the actor gradient (through the
updated critic, as in the authors' code); both are compared with autograd on a plain,
per-agent reimplementation written here from the paper's formulas.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from learners import (
    ActorCriticLearners,
    DdpgConfig,
    MaddpgConfig,
    NetConfig,
    OptimizerConfig,
    ThreeDpgConfig,
    build_learners,
)

B = 8


def tiny(cls: type, **kw: object) -> object:
    base = dict(
        actor=NetConfig(hidden=(5,), out_init=0.0, init="torch_default"),
        critic=NetConfig(hidden=(7, 4)),
        batch_size=B,
        learning_starts=B,
        replay_capacity=B,
        tau=0.3,
        gamma=0.9,
        optimizer=OptimizerConfig(schedule="constant", actor_lr=0.05, critic_lr=0.05),
    )
    base.update(kw)
    return cls(**base)


def make(
    cls: type, obs: list[int], act: list[int], seed: int = 0, fill: bool = True, **kw: object
) -> ActorCriticLearners:
    learners = build_learners(tiny(cls, **kw), obs, act, seed)
    assert isinstance(learners, ActorCriticLearners)
    if fill:
        rng = np.random.default_rng(seed + 100)
        s, a = sum(obs), sum(act)
        for i in range(len(obs)):
            learners.store(
                i,
                rng.normal(size=(B, s)),
                rng.uniform(-1, 1, size=(B, a)),
                rng.normal(size=B),
                rng.normal(size=(B, s)),
                terminal=np.arange(B) % 3 == 2,  # every third tuple ends its episode
            )
    return learners


def mlp(layout: object, row: torch.Tensor, x: torch.Tensor, out_act: str | None) -> torch.Tensor:
    """x @ W + b per layer, GELU between layers; differentiable in ``row``."""
    layers = layout.layers(row.unsqueeze(0))  # type: ignore[attr-defined]
    h = x
    for k, (w, b) in enumerate(layers):
        h = h @ w[0] + b[0, 0]
        if k < len(layers) - 1:
            h = F.gelu(h)
        elif out_act == "tanh":
            h = torch.tanh(h)
    return h


class Reference:
    """The paper's per-agent updates, written out with autograd for agent ``i``."""

    def __init__(self, ln: ActorCriticLearners, kind: str) -> None:
        self.ln, self.kind = ln, kind

    def local(self, s: torch.Tensor, j: int) -> torch.Tensor:
        ln = self.ln
        x = s[:, ln.obs_offsets[j] : ln.obs_offsets[j] + ln.obs_dims[j]]
        return F.pad(x, (0, ln.max_obs - ln.obs_dims[j]))

    def tower(self, row: torch.Tensor, s: torch.Tensor, j: int) -> torch.Tensor:
        return mlp(self.ln.actor_layout, row, self.local(s, j), "tanh")[:, : self.ln.act_dims[j]]

    def q(self, row: torch.Tensor, s: torch.Tensor, a: torch.Tensor, i: int) -> torch.Tensor:
        ln = self.ln
        if self.kind == "ddpg":
            x = torch.cat([self.local(s, i)[:, : ln.obs_dims[i]], a], 1)
        else:
            x = torch.cat([s[:, list(ln.critic_state_cols)], a], 1)
        x = F.pad(x, (0, ln.critic_layout.sizes[0] - x.shape[1]))
        return mlp(ln.critic_layout, row, x, None)[:, 0]

    def batch(self, i: int) -> tuple[torch.Tensor, ...]:
        ln = self.ln
        rows = ln.replay.data[i, : ln.replay.size[i]]
        sd, ad = ln.state_dim, ln.action_dim
        s2 = rows[:, sd + ad + 1 : 2 * sd + ad + 1]
        return rows[:, :sd], rows[:, sd : sd + ad], rows[:, sd + ad], s2

    def bootstrap(self, i: int) -> torch.Tensor:
        """1 where the stored tuple continues its episode, 0 where it was terminal."""
        ln = self.ln
        return ln.replay.data[i, : ln.replay.size[i], ln.bootstrap_column]

    def own_action(self, a: torch.Tensor, i: int) -> torch.Tensor:
        o = self.ln.act_offsets[i]
        return a[:, o : o + self.ln.act_dims[i]]

    def critic_grad(self, actors: torch.Tensor, critics: torch.Tensor, i: int) -> torch.Tensor:
        """d/d theta of mean (Q(s,a) - r - gamma Q'(s', pi'(s')))^2, pre-step parameters."""
        ln = self.ln
        s, a, r, s2 = self.batch(i)
        with torch.no_grad():
            if self.kind == "ddpg":
                a2 = self.tower(actors[1, i, i], s2, i)
            else:  # own target tower and target copies of the others
                a2 = torch.cat([self.tower(actors[1, i, j], s2, j) for j in range(ln.n_agents)], 1)
            y = r + ln.cfg.gamma * self.bootstrap(i) * self.q(critics[1, i], s2, a2, i)
        theta = critics[0, i].clone().requires_grad_()
        a_in = self.own_action(a, i) if self.kind == "ddpg" else a
        loss = ((self.q(theta, s, a_in, i) - y) ** 2).mean()
        return torch.autograd.grad(loss, theta)[0]

    def actor_grad(
        self,
        actors: torch.Tensor,
        critic_row: torch.Tensor,
        i: int,
        copies: dict[int, torch.Tensor] | None = None,
    ) -> torch.Tensor:
        """d/d phi^i of -mean Q(s, joint action) with the kind's joint action."""
        ln = self.ln
        s, a, _, _ = self.batch(i)
        phi = actors[0, i, i].clone().requires_grad_()
        own = self.tower(phi, s, i)
        if self.kind == "ddpg":
            joint = own
        else:
            parts = []
            for j in range(ln.n_agents):
                if j == i:
                    parts.append(own)
                elif self.kind == "3dpg":
                    row = actors[0, i, j] if copies is None else copies[j]
                    parts.append(self.tower(row, s, j).detach())
                else:  # maddpg: the other agents' actions from the replay sample
                    parts.append(self.own_action(a, j))
            joint = torch.cat(parts, 1)
        loss = -self.q(critic_row, s, joint, i).mean()
        c = ln.cfg.actor_preact_reg
        if c > 0:  # c * mean of the squared pre-tanh outputs over the batch and own actions
            pre = mlp(ln.actor_layout, phi, self.local(s, i), None)[:, : ln.act_dims[i]]
            loss = loss + c * pre.square().mean()
        return torch.autograd.grad(loss, phi)[0]


KINDS = {"3dpg": ThreeDpgConfig, "maddpg": MaddpgConfig, "ddpg": DdpgConfig}


@pytest.mark.parametrize("kind", list(KINDS))
@pytest.mark.parametrize(("obs", "act"), [([3, 3], [2, 2]), ([2, 4, 3], [1, 2, 2])])
def test_gradients_match_the_plain_reference(kind: str, obs: list[int], act: list[int]) -> None:
    ln = make(KINDS[kind], obs, act)
    ref = Reference(ln, kind)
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
    ref = Reference(ln, kind)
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


@pytest.mark.parametrize("kind", ["3dpg", "maddpg"])
def test_critic_state_columns_select_what_the_critic_sees(kind: str) -> None:
    ln = make(KINDS[kind], [3, 3], [2, 2], seed=7, critic_state_columns=(0, 2, 3, 5))
    assert ln.critic_layout.sizes[0] == 4 + 4
    ref = Reference(ln, kind)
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
    ref = Reference(ln, "3dpg")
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
        ref = Reference(ln, kind)
        actors = ln.actors.clone()
        ln.train_step()
        grads[kind] = ln.actor_opt.grad.clone()
        for i in range(2):
            assert torch.allclose(
                grads[kind][i], ref.actor_grad(actors, ln.critics[0, i], i), rtol=1e-4, atol=1e-6
            )
        # the other rule's reference does not fit
        other = Reference(ln, "maddpg" if kind == "3dpg" else "3dpg")
        assert not torch.allclose(
            grads[kind][0], other.actor_grad(actors, ln.critics[0, 0], 0), rtol=1e-3, atol=1e-6
        )
    assert not torch.allclose(grads["3dpg"], grads["maddpg"], rtol=1e-3, atol=1e-6)


def test_3dpg_actor_step_uses_the_local_copy_not_the_true_peer_policy() -> None:
    ln = make(ThreeDpgConfig, [3, 3], [2, 2], seed=1)
    ref = Reference(ln, "3dpg")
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
    ref = Reference(ln, "3dpg")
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
