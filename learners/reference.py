"""The paper's update for one agent, written out plainly with autograd.

A reading aid and an oracle for the batched learners (:class:`ActorCriticLearners`): it
works on the same flat parameter rows (``actors[online|target, owner, whose]``,
``critics[online|target, owner]``) but computes one agent at a time and one layer at a
time, and lets autograd take the gradients. The gradient tests compare the learners with
it; ``cosim bench train`` times :class:`PlainLoop`, a per-agent training loop built on it.

For agent ``i`` with minibatch ``(s, a, r, s', b)`` (``b`` = 0 after a real termination):

- critic target ``y = r + gamma * b * Q'_i(s', pi'_i1(s'_1), ..., pi'_iD(s'_D))`` with the
  target critic and agent i's target copies of every actor (DDPG: its own action only);
- critic loss ``mean (Q_i(s, a) - y)^2``;
- actor loss ``-mean Q_i(s, joint)`` through the *updated* critic, where ``joint`` is agent
  i's own action from its online actor and, for the others, 3DPG: their actions recomputed
  by agent i's (aged) local copies of their policies, MADDPG: their sampled actions;
  plus ``actor_preact_reg * mean(pre-activation output^2)`` when that penalty is on (the
  pre-activation is what the actor's ``output``, tanh or clip, squashes onto the box);
- Polyak: every target row moves ``tau`` of the way to its online row.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import torch
import torch.nn.functional as F
from torch import Tensor

from .entity import EntityLayout
from .nets import MlpLayout, squash
from .schedules import actor_lr, critic_lr, discount

if TYPE_CHECKING:
    from .actor_critic import ActorCriticLearners

__all__ = ["Batch", "PlainLoop", "ReferenceUpdate", "mlp"]

_ACTIVATIONS: dict[str, Callable[[Tensor], Tensor]] = {
    "gelu": F.gelu,
    "relu": F.relu,
    "tanh": torch.tanh,
}


def mlp(layout: MlpLayout, row: Tensor, x: Tensor, activation: str, out: str | None) -> Tensor:
    """``x @ W + b`` per layer, ``activation`` between layers, ``out`` (an actor output, tanh
    or clip, or None: linear) last."""
    layers = layout.layers(row.unsqueeze(0))
    h = x
    for k, (w, b) in enumerate(layers):
        h = h @ w[0] + b[0, 0]
        if k < len(layers) - 1:
            h = _ACTIVATIONS[activation](h)
        elif out is not None:
            h = squash(out, h)
    return h


@dataclass(frozen=True)
class Batch:
    """One agent's minibatch: global states, joint actions, rewards, next states and the
    bootstrap mask (1 where the episode goes on, 0 after a real termination)."""

    s: Tensor
    a: Tensor
    r: Tensor
    s2: Tensor
    bootstrap: Tensor


class ReferenceUpdate:
    """The losses and gradients of one agent's update, for the learners ``ln`` (their
    layouts, sizes and config); ``kind`` defaults to the learners' own. ``step`` is the
    train step it reproduces (its discount, ``learner.gamma_final``); by default the
    learners' next one."""

    def __init__(
        self, ln: ActorCriticLearners, kind: str | None = None, step: int | None = None
    ) -> None:
        self.ln = ln
        self.kind = kind or ln.cfg.KIND
        self.step = ln.train_calls if step is None else step

    # -- networks ----------------------------------------------------------------------
    def local(self, s: Tensor, j: int) -> Tensor:
        """Agent j's local observation inside the global state, padded to the actor's input."""
        ln = self.ln
        x = s[:, ln.obs_offsets[j] : ln.obs_offsets[j] + ln.obs_dims[j]]
        return F.pad(x, (0, ln.max_obs - ln.obs_dims[j]))

    def pre_output(self, row: Tensor, s: Tensor, j: int) -> Tensor:
        """The actor ``row``'s output before its squashing for agent j's observation in ``s``."""
        ln, layout = self.ln, self.ln.actor_layout
        x = self.local(s, j)
        if isinstance(layout, EntityLayout):
            return layout.pre_output(row.unsqueeze(0), x.unsqueeze(0))[0]
        return mlp(layout, row, x, ln.cfg.actor.activation, None)

    def tower(self, row: Tensor, s: Tensor, j: int) -> Tensor:
        """The action the actor ``row`` takes for agent j's observation in ``s``."""
        pre = self.pre_output(row, s, j)
        return squash(self.ln.cfg.actor_output, pre)[:, : self.ln.act_dims[j]]

    def q(self, row: Tensor, s: Tensor, a: Tensor, i: int) -> Tensor:
        """Agent i's critic ``row`` at (state, action): the global state's critic columns and
        the joint action (DDPG: its own observation and action)."""
        ln = self.ln
        if self.kind == "ddpg":
            x = torch.cat([self.local(s, i)[:, : ln.obs_dims[i]], a], 1)
        else:
            x = torch.cat([s[:, list(ln.critic_state_cols)], a], 1)
        x = F.pad(x, (0, ln.critic_layout.sizes[0] - x.shape[1]))
        return mlp(ln.critic_layout, row, x, ln.cfg.critic.activation, None)[:, 0]

    def own_action(self, a: Tensor, i: int) -> Tensor:
        o = self.ln.act_offsets[i]
        return a[:, o : o + self.ln.act_dims[i]]

    # -- data --------------------------------------------------------------------------
    def replay_batch(self, i: int, rows: Tensor | None = None) -> Batch:
        """Agent i's replay rows ``rows`` (indices; None: all stored rows) as a batch."""
        ln = self.ln
        data = ln.replay.agent_rows(i, None if rows is None else rows.cpu().numpy())
        sd, ad = ln.state_dim, ln.action_dim
        return Batch(
            s=data[:, :sd],
            a=data[:, sd : sd + ad],
            r=data[:, sd + ad],
            s2=data[:, sd + ad + 1 : 2 * sd + ad + 1],
            bootstrap=data[:, ln.bootstrap_column],
        )

    # -- losses ------------------------------------------------------------------------
    def target(self, actors: Tensor, critics: Tensor, i: int, b: Batch) -> Tensor:
        """The critic target y (no gradient), from the target rows ``actors[1]``, ``critics[1]``."""
        with torch.no_grad():
            if self.kind == "ddpg":
                a2 = self.tower(actors[1, i, i], b.s2, i)
            else:  # own target tower and target copies of the others
                n = self.ln.n_agents
                a2 = torch.cat([self.tower(actors[1, i, j], b.s2, j) for j in range(n)], 1)
            gamma = discount(self.ln.cfg, self.step)
            return b.r + gamma * b.bootstrap * self.q(critics[1, i], b.s2, a2, i)

    def critic_loss(self, theta: Tensor, y: Tensor, i: int, b: Batch) -> Tensor:
        a = self.own_action(b.a, i) if self.kind == "ddpg" else b.a
        return ((self.q(theta, b.s, a, i) - y) ** 2).mean()

    def actor_loss(
        self,
        phi: Tensor,
        copies: Tensor,
        critic_row: Tensor,
        i: int,
        b: Batch,
    ) -> Tensor:
        """-mean Q(s, joint action) for agent i's actor ``phi``; ``copies[j]``: the row agent
        i uses for agent j's policy (3DPG)."""
        ln = self.ln
        own = self.tower(phi, b.s, i)
        if self.kind == "ddpg":
            joint = own
        else:
            parts = []
            for j in range(ln.n_agents):
                if j == i:
                    parts.append(own)
                elif self.kind == "3dpg":
                    parts.append(self.tower(copies[j], b.s, j).detach())
                else:  # maddpg: the other agents' actions from the replay sample
                    parts.append(self.own_action(b.a, j))
            joint = torch.cat(parts, 1)
        loss = -self.q(critic_row, b.s, joint, i).mean()
        c = ln.cfg.actor_preact_reg
        if c > 0:  # c * mean of the squared pre-activation outputs over the batch and own actions
            pre = self.pre_output(phi, b.s, i)
            loss = loss + c * pre[:, : ln.act_dims[i]].square().mean()
        return loss

    # -- gradients (the oracle of the gradient tests) -----------------------------------
    def critic_grad(
        self, actors: Tensor, critics: Tensor, i: int, b: Batch | None = None
    ) -> Tensor:
        """d/d theta of the critic loss at the parameters ``actors``/``critics``."""
        b = b or self.replay_batch(i)
        theta = critics[0, i].clone().requires_grad_()
        loss = self.critic_loss(theta, self.target(actors, critics, i, b), i, b)
        return torch.autograd.grad(loss, theta)[0]

    def actor_grad(
        self,
        actors: Tensor,
        critic_row: Tensor,
        i: int,
        copies: dict[int, Tensor] | None = None,
        b: Batch | None = None,
    ) -> Tensor:
        """d/d phi^i of the actor loss; ``copies`` overrides agent i's copies of others."""
        b = b or self.replay_batch(i)
        phi = actors[0, i, i].clone().requires_grad_()
        rows = actors[0, i].clone()
        for j, row in (copies or {}).items():
            rows[j] = row
        loss = self.actor_loss(phi, rows, critic_row, i, b)
        return torch.autograd.grad(loss, phi)[0]


class PlainLoop:
    """A per-agent training loop on :class:`ReferenceUpdate`: each agent's own parameter
    tensors and ``torch.optim.Adam`` per network, autograd, a Python loop over agents, the
    way MADDPG code is usually written. It starts from a copy of the learners' parameters
    and samples from their replay (which it does not change)."""

    def __init__(self, ln: ActorCriticLearners, seed: int = 0) -> None:
        self.ref, self.cfg = ReferenceUpdate(ln), ln.cfg
        self.gen = torch.Generator().manual_seed(seed)
        oc = self.cfg.optimizer
        self.actors = ln.actors.detach().clone()  # [2, owner, whose, P]
        self.critics = ln.critics.detach().clone()  # [2, owner, P]
        self.phi = [self.actors[0, i, i].clone().requires_grad_() for i in range(ln.n_agents)]
        self.theta = [self.critics[0, i].clone().requires_grad_() for i in range(ln.n_agents)]
        self.actor_opt = [torch.optim.Adam([p], lr=oc.actor_lr, eps=oc.eps) for p in self.phi]
        self.critic_opt = [torch.optim.Adam([p], lr=oc.critic_lr, eps=oc.eps) for p in self.theta]
        self.n = 0

    def train_step(self) -> None:
        ref, cfg, ln = self.ref, self.cfg, self.ref.ln
        for i in range(ln.n_agents):
            size = int(ln.replay.size[i])
            rows = torch.randperm(size, generator=self.gen)[: cfg.batch_size]
            b = ref.replay_batch(i, rows)
            for g in self.critic_opt[i].param_groups:
                g["lr"] = critic_lr(cfg.optimizer, self.n)
            for g in self.actor_opt[i].param_groups:
                g["lr"] = actor_lr(cfg.optimizer, self.n)
            ref.step = self.n
            y = ref.target(self.actors, self.critics, i, b)
            self.critic_opt[i].zero_grad()
            ref.critic_loss(self.theta[i], y, i, b).backward()
            self.critic_opt[i].step()
            critic_now = self.theta[i].detach()
            self.actor_opt[i].zero_grad()
            ref.actor_loss(self.phi[i], self.actors[0, i], critic_now, i, b).backward()
            self.actor_opt[i].step()
            with torch.no_grad():
                self.critics[0, i] = self.theta[i]
                self.actors[0, i, i] = self.phi[i]
                self.critics[1, i].lerp_(self.critics[0, i], cfg.tau)
                self.actors[1, i].lerp_(self.actors[0, i], cfg.tau)
        self.n += 1
