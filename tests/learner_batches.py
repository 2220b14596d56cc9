"""Tiny actor-critic learners whose replay holds exactly one minibatch (import as
``from learner_batches import ...``: pytest puts ``tests/`` on the path), shared by the
gradient tests of every actor kind."""

from __future__ import annotations

import numpy as np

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


def assert_clip_step_matches_reference(
    ln: ActorCriticLearners, kind: str, atol: float, samples: int = 64
) -> None:
    """One ``train_step`` of learners with ``actor_output: clip`` gives each agent the
    reference's actor gradient, and the own actors put some actions on the box's edge and
    some inside it (so both sides of the clip's gradient are exercised)."""
    import torch

    from learners.reference import ReferenceUpdate

    ref = ReferenceUpdate(ln, kind)
    actors = ln.actors.clone()
    ln.train_step()
    edge = inside = 0
    for i in range(ln.n_agents):
        ga = ref.actor_grad(actors, ln.critics[0, i], i)
        assert torch.allclose(ln.actor_opt.grad[i], ga, rtol=1e-4, atol=atol), (kind, i)
        assert ga.abs().sum() > 0
        a = ref.tower(actors[0, i, i], torch.randn(samples, ln.state_dim), i)
        edge, inside = edge + int((a.abs() == 1).sum()), inside + int((a.abs() < 1).sum())
    assert edge > 0 and inside > 0


KINDS = {"3dpg": ThreeDpgConfig, "maddpg": MaddpgConfig, "ddpg": DdpgConfig}
