"""The deterministic actor-critic mechanism shared by 3DPG, MADDPG and DDPG.

Storage (leading axes, then a flat parameter row per network; see :class:`MlpLayout`):

- ``actors``  ``[2, D, D, n_actor]``: online (0) and target (1) joint actor of each holder
  i: ``[., i, i]`` is agent i's own tower, ``[., i, j]`` its local copy of agent j's policy
  (the aged ``phi^j_{n - tau_ij(n)}`` of the paper).
- ``critics`` ``[2, D, n_critic]``: online and target critic of each agent.

The kinds differ only in two class attributes: ``GLOBAL_CRITIC`` (the critic sees the global
state and joint action, or only the agent's own local state and action) and
``ACTOR_OTHERS`` (in the actor's loss the other agents' actions are recomputed from the
local copies of their policies, "policies" = 3DPG, or taken from the replay sample,
"replay" = MADDPG). The critic target always uses the target joint actor (own target tower
and target copies, all Polyak-averaged).

A training step is a fixed sequence of batched kernels over preallocated buffers. The
replay rows of all agents' minibatches and the outputs of all actor towers live in one flat
``scratch`` tensor, so that each network input (the towers', the fused online/target
critics', the actor loss's critic) is one ``index_select`` with a precomputed index.
Gradients are written out by hand (:class:`MlpPass`), checked against autograd in the tests.

A seed axis fits the same scheme: S seeds of one config are S*D independent "agents" whose
joint actors only look at the towers of their own seed, i.e. the same stacks with a longer
leading axis and block-diagonal index tables; nothing in the kernels is agent-specific.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, ClassVar

import numpy as np
import torch
from torch import Tensor

from .base import Learners, derive_seed
from .config import ActorCriticConfig
from .entity import EntityLayout, EntityPass
from .nets import MlpLayout, MlpPass
from .noise import Exploration
from .optim import make_optimizer
from .schedules import actor_lr, critic_lr, discount

__all__ = ["ActorCriticLearners"]


class ActorCriticLearners(Learners):
    """Deterministic actor-critic learners of all agents of one run."""

    GLOBAL_CRITIC: ClassVar[bool] = True
    ACTOR_OTHERS: ClassVar[str] = "policies"  # or "replay"; unused by a local critic
    cfg: ActorCriticConfig

    def __init__(
        self,
        cfg: ActorCriticConfig,
        obs_dims: Sequence[int],
        act_dims: Sequence[int],
        seed: int,
    ) -> None:
        super().__init__(cfg, obs_dims, act_dims, seed)
        d, dev, b = self.n_agents, self.device, cfg.batch_size
        obs, act = self.obs_dims, self.act_dims
        self.actor_layout: MlpLayout | EntityLayout
        if cfg.actor.kind == "entity":
            a = cfg.actor
            self.actor_layout = EntityLayout(a.set_pairs, a.width, a.layers, a.heads, self.max_act)
            short = [o for o in obs if o < self.actor_layout.n_inputs]
            if short:
                raise ValueError(
                    f"actor.sets: the last set ends at column {self.actor_layout.n_inputs}, "
                    f"beyond a local state of {min(short)} numbers"
                )
        else:
            self.actor_layout = MlpLayout((self.max_obs, *cfg.actor.hidden, self.max_act))
        if self.GLOBAL_CRITIC:
            cols = cfg.critic_state_columns
            self.critic_state_cols = tuple(range(self.state_dim)) if cols is None else cols
            if max(self.critic_state_cols) >= self.state_dim:
                raise ValueError(
                    f"critic_state_columns: index {max(self.critic_state_cols)} out of range "
                    f"for a global state of {self.state_dim}"
                )
            critic_in = [len(self.critic_state_cols) + self.action_dim] * d
        else:
            critic_in = [o + a for o, a in zip(obs, act, strict=True)]
        self.critic_layout = MlpLayout((max(critic_in), *cfg.critic.hidden, 1))
        self._init_params(critic_in)

        # own towers: the diagonal of the online joint actors, as a [D, n_actor] view
        self.own = self.actors[0].diagonal(dim1=0, dim2=1).T
        self.actor_opt = make_optimizer(cfg.optimizer, self.own)
        self.critic_opt = make_optimizer(cfg.optimizer, self.critics[0])
        self.noise = Exploration(cfg.exploration, (d, self.max_act))
        self.real_index = [
            self._actor_real_index(o, a).to(dev) for o, a in zip(obs, act, strict=True)
        ]
        # agents whose policy fills the padded row exactly (all of them when sizes agree)
        whole = torch.arange(self.actor_layout.n_params)
        self._unpadded = [torch.equal(ix.cpu(), whole) for ix in self.real_index]
        # acting: every agent's own current tower on its own local state, one pass
        self._act_pass = self._actor_pass_of(self.own, 1)
        self._act_x = np.zeros((d, 1, self.max_obs + 1), dtype=np.float32)
        self._act_x[..., -1] = 1.0
        self.train_calls = 0

        # the fixed training pipeline
        self._plan_towers()
        n_towers = len(self._towers)
        amax = self.max_act
        row = self.replay.width + 1
        self._row = row
        self._tower_base = d * b * row
        self._zero = self._tower_base + n_towers * b * amax
        self.scratch = torch.zeros(self._zero + 2, device=dev)
        self.scratch[self._zero + 1] = 1.0
        self._batch = self.scratch[: self._tower_base].view(d, b, row)
        self._tower_w = torch.empty(n_towers, self.actor_layout.n_params, device=dev)
        cact = cfg.critic.activation
        self._tower_pass = self._actor_pass_of(
            self._tower_w,
            b,
            n_back=d,
            grads=self.actor_opt.grad,
            out=self.scratch[self._tower_base : self._zero].view(n_towers, b, amax),
            keep_pre=cfg.actor_preact_reg > 0,
        )
        self._critic_pass = MlpPass(
            self.critic_layout,
            self.critics.view(2 * d, -1),
            b,
            cact,
            None,
            n_back=d,
            grads=self.critic_opt.grad,
        )
        self._actor_pass = MlpPass(
            self.critic_layout,
            self.critics[0],
            b,
            cact,
            None,
            n_back=d,
            input_grad=True,
            like=self._critic_pass,
            out=torch.empty(d, b, 1, device=dev),
        )

        self._build_indices()
        q = self._critic_pass.out
        self._q_online, self._q_target = q[:d, :, 0], q[d:, :, 0]
        self._q_actor = self._actor_pass.out[:, :, 0]
        self._reward = self._batch[:, :, self.state_dim + self.action_dim]
        self._bootstrap = self._batch[:, :, self.bootstrap_column]
        self._q_next = torch.empty(d, b, device=dev)
        self._target = torch.empty(d, b, device=dev)
        self._diff = torch.empty(d, b, device=dev)
        self._dq = torch.empty(d, b, 1, device=dev)
        self._d_own = torch.empty(d, b, amax, device=dev)
        self._coef_cache: dict[tuple[bool, ...], tuple[Tensor, ...]] = {}
        # flat views the step's index_selects read and write
        self._batch_rows = self._batch.view(-1, row)
        self._actor_rows = self.actors.view(-1, self.actor_layout.n_params)
        self._flat_x = (
            self._tower_pass.x.view(-1),
            self._critic_pass.x.view(-1),
            self._actor_pass.x.view(-1),
            self._d_own.view(-1),
        )
        self._host = self.device.type == "cpu"

    # ----------------------------------------------------------------- construction
    def _actor_real_index(self, obs: int, act: int) -> Tensor:
        layout = self.actor_layout
        if isinstance(layout, EntityLayout):
            return layout.real_index(act)
        return layout.real_index(obs, act)

    def _actor_pass_of(self, weights: Tensor, batch: int, **kw: Any) -> MlpPass | EntityPass:
        """The pass that runs the actor rows ``weights`` on batches of ``batch`` states."""
        layout, out = self.actor_layout, self.cfg.actor_output
        if isinstance(layout, EntityLayout):
            return EntityPass(layout, weights, batch, self.max_obs, out_act=out, **kw)
        return MlpPass(layout, weights, batch, self.cfg.actor.activation, out, **kw)

    def _init_params(self, critic_in: list[int]) -> None:
        """Draw all networks from the run's init stream, on the CPU, then move them."""
        cfg, d = self.cfg, self.n_agents
        gen = torch.Generator().manual_seed(derive_seed(self.seed, 0))
        al, cl = self.actor_layout, self.critic_layout

        def actor_row(j: int) -> Tensor:
            if isinstance(al, EntityLayout):
                return al.init(gen, self.act_dims[j], cfg.actor.out_init)
            return al.init(
                gen, self.obs_dims[j], self.act_dims[j], cfg.actor.init, cfg.actor.out_init
            )

        actors = torch.zeros(2, d, d, al.n_params)
        for j in range(d):
            actors[0, j, j] = actor_row(j)
        # the paper's Algorithm 1: other agents' actors start as independent random draws
        for i in range(d):
            for j in range(d):
                if i != j:
                    actors[0, i, j] = actor_row(j)
        actors[1] = actors[0]
        critics = torch.zeros(2, d, cl.n_params)
        for i in range(d):
            critics[0, i] = cl.init(gen, critic_in[i], 1, cfg.critic.init, cfg.critic.out_init)
        critics[1] = critics[0]
        self.actors = actors.to(self.device)
        self.critics = critics.to(self.device)

    def _plan_towers(self) -> None:
        """Which actor towers a step evaluates: ``(online 0 / target 1, holder, agent)``.

        The own online towers come first (the only ones differentiated); 3DPG also needs the
        online copies; the target joint actor is needed whole by a global critic.
        """
        d = self.n_agents
        policies = self.GLOBAL_CRITIC and self.ACTOR_OTHERS == "policies"
        towers = [(0, i, i) for i in range(d)]
        if policies:
            towers += [(0, i, j) for i in range(d) for j in range(d) if j != i]
        towers += [(1, i, j) for i in range(d) for j in range(d) if self.GLOBAL_CRITIC or j == i]
        self._towers = towers
        self._tower_pos = {t: n for n, t in enumerate(towers)}
        self._tower_perm = torch.tensor(
            [k * d * d + i * d + j for k, i, j in towers], device=self.device
        )

    def _build_indices(self) -> None:
        """Flat ``scratch`` indices of every network input of a step."""
        d, b, row = self.n_agents, self.cfg.batch_size, self._row
        obs, act, oo, ao = self.obs_dims, self.act_dims, self.obs_offsets, self.act_offsets
        s_dim, a_dim = self.state_dim, self.action_dim
        amax, p = self.max_act, self.max_obs
        col_a, col_s2 = s_dim, s_dim + a_dim + 1
        zero, one = self._zero, self._zero + 1
        policies = self.GLOBAL_CRITIC and self.ACTOR_OTHERS == "policies"
        pos = self._tower_pos
        cin = self.critic_layout.sizes[0]

        def batch_col(h: int, c: int) -> np.ndarray:  # [B] indices of column c of h's batch
            return (h * b + np.arange(b)) * row + c

        def tower_out(t: int, c: int) -> np.ndarray:
            return self._tower_base + (t * b + np.arange(b)) * amax + c

        def const(v: int) -> np.ndarray:
            return np.full(b, v)

        def assemble(columns: list[np.ndarray], width: int) -> np.ndarray:
            """[B, width + 1] index of one network's input: columns, zero pads, a one."""
            cols = columns + [const(zero)] * (width - len(columns)) + [const(one)]
            return np.stack(cols, axis=1)

        # towers: local state of agent j from holder h's sample (s online, s' target)
        xt = []
        for k, h, j in self._towers:
            base = 0 if k == 0 else col_s2
            xt.append(assemble([batch_col(h, base + oo[j] + c) for c in range(obs[j])], p))
        self._idx_tower = torch.from_numpy(np.stack(xt).reshape(-1)).to(self.device)

        def critic_state(h: int, base: int) -> list[np.ndarray]:
            cols = (
                self.critic_state_cols if self.GLOBAL_CRITIC else [oo[h] + c for c in range(obs[h])]
            )
            return [batch_col(h, base + c) for c in cols]

        def joint_from_towers(h: int, k: int) -> list[np.ndarray]:
            return [tower_out(pos[(k, h, j)], c) for j in range(d) for c in range(act[j])]

        def own_from_tower(h: int, k: int) -> list[np.ndarray]:
            return [tower_out(pos[(k, h, h)], c) for c in range(act[h])]

        online, target, actor, own_grad = [], [], [], []
        for h in range(d):
            if self.GLOBAL_CRITIC:
                replay_a = [batch_col(h, col_a + k) for k in range(a_dim)]
                t_act = joint_from_towers(h, 1)
                if policies:
                    a_act = joint_from_towers(h, 0)
                else:  # MADDPG: own action from the actor, the others' from the replay
                    a_act = list(replay_a)
                    a_act[ao[h] : ao[h] + act[h]] = own_from_tower(h, 0)
                first = len(self.critic_state_cols) + ao[h]
            else:
                replay_a = [batch_col(h, col_a + ao[h] + c) for c in range(act[h])]
                t_act, a_act = own_from_tower(h, 1), own_from_tower(h, 0)
                first = obs[h]
            online.append(assemble(critic_state(h, 0) + replay_a, cin))
            target.append(assemble(critic_state(h, col_s2) + t_act, cin))
            actor.append(assemble(critic_state(h, 0) + a_act, cin))
            g = [(h * b + np.arange(b)) * cin + first + c for c in range(act[h])]
            g += [np.full(b, d * b * cin)] * (amax - act[h])  # the zero after dx
            own_grad.append(np.stack(g, axis=1))

        def flat(parts: list[np.ndarray]) -> Tensor:
            return torch.from_numpy(np.stack(parts).reshape(-1)).to(self.device)

        self._idx_critic = flat(online + target)
        self._idx_actor = flat(actor)
        self._idx_own_grad = flat(own_grad)
        self._replay_offsets = (np.arange(d) * self.cfg.replay_capacity)[:, None]

    # ----------------------------------------------------------------- policies
    def n_policy_params(self, agent: int) -> int:
        return int(self.real_index[self._check_agent("agent", agent)].numel())

    def policy_params(self, agent: int) -> np.ndarray:
        agent = self._check_agent("agent", agent)
        flat = self.actors[0, agent, agent, self.real_index[agent]]
        return flat.to("cpu", torch.float32).numpy().copy()

    def peer_policy(self, receiver: int, origin: int) -> np.ndarray:
        receiver = self._check_agent("receiver", receiver)
        origin = self._check_agent("origin", origin)
        flat = self.actors[0, receiver, origin, self.real_index[origin]]
        return flat.to("cpu", torch.float32).numpy().copy()

    def set_peer_policy(self, receiver: int, origin: int, params: np.ndarray) -> None:
        self.set_peer_policies([(receiver, origin, params)])

    def set_peer_policies(self, updates: Sequence[tuple[int, int, np.ndarray]]) -> None:
        """All copies that arrived in one step, written with one indexed copy per origin.

        With many agents a step can deliver D*(D-1) versions (the ideal channel does), and
        a write each would cost more than the training step; so the checks, too, run once
        per origin rather than per entry. For a (receiver, origin) pair listed twice the
        later entry wins, as with single calls. Everything is checked before anything is
        written, so a bad entry leaves every copy as it was.
        """
        d = self.n_agents
        latest: dict[tuple[int, int], Any] = {}
        for receiver, origin, params in updates:
            latest[(receiver, origin)] = params
        by_origin: dict[int, list[int]] = {}
        for receiver, origin in latest:
            by_origin.setdefault(origin, []).append(receiver)
        blocks = []
        for origin, receivers in by_origin.items():
            origin = self._check_agent("origin", origin)
            for receiver in receivers:
                if not 0 <= receiver < d:
                    self._check_agent("receiver", receiver)
                if receiver == origin:
                    raise ValueError(
                        "origin: an agent's own policy is trained, not set from a peer"
                    )
            n = self.n_policy_params(origin)
            # receivers of one broadcast version share its snapshot: check each object once
            payloads = [latest[(r, origin)] for r in receivers]
            distinct = {id(p): p for p in payloads}
            checked = {}
            for key, p in distinct.items():
                vec = np.asarray(p, dtype=np.float32).reshape(-1)
                if vec.shape[0] != n:
                    raise ValueError(
                        f"params: expected {n} numbers for agent {origin}, got {vec.shape[0]}"
                    )
                if not np.isfinite(vec).all():
                    raise ValueError("params: contains non-finite values")
                checked[key] = vec
            if len(checked) == 1:  # one row, broadcast to every receiver
                block = next(iter(checked.values()))[None, :]
            else:
                block = np.stack([checked[id(p)] for p in payloads])
            blocks.append((origin, [int(r) for r in receivers], block))
        for origin, receivers, block in blocks:
            if self._host and self._unpadded[origin]:  # whole rows: one copy per receiver
                self.actors.numpy()[0, receivers, origin, :] = block
            elif self._host:  # numpy's fancy assignment beats torch's index_put on the CPU
                cols = self.real_index[origin].numpy()[None, :]
                self.actors.numpy()[0, np.asarray(receivers)[:, None], origin, cols] = block
            else:
                recv = torch.tensor(receivers, device=self.device).unsqueeze(1)
                cols_t = self.real_index[origin].unsqueeze(0)
                self.actors[0, recv, origin, cols_t] = torch.from_numpy(block).to(self.device)

    # ----------------------------------------------------------------- acting
    def act(self, local_states: Sequence[np.ndarray], explore: bool) -> list[np.ndarray]:
        """Each agent's own current actor on its own local state, plus its noise if exploring."""
        d = self.n_agents
        if len(local_states) != d:
            raise ValueError(f"local_states: expected {d} arrays, got {len(local_states)}")
        x = self._act_x  # [D, 1, max_obs + 1]; the last column is the folded bias's 1
        for i, s in enumerate(local_states):
            v = np.asarray(s, dtype=np.float32).reshape(-1)
            if v.shape[0] != self.obs_dims[i]:
                raise ValueError(
                    f"local_states: agent {i} expects {self.obs_dims[i]} numbers, got {v.shape[0]}"
                )
            x[i, 0, : v.shape[0]] = v
        with torch.no_grad():
            self._act_pass.x.copy_(torch.from_numpy(x))
            a = self._act_pass.forward()[:, 0, :].to("cpu", copy=True)
            if explore:
                a = a.add_(self.noise.sample(self.gen_noise)).clamp_(-1.0, 1.0)
            out = a.numpy()
        return [out[i, : self.act_dims[i]].copy() for i in range(d)]

    def reset_noise(self) -> None:
        self.noise.reset()

    # ----------------------------------------------------------------- training
    def ready(self) -> list[bool]:
        """Which agents train at the next :meth:`train_step` (replay >= learning_starts)."""
        return [n >= self.cfg.learning_starts for n in self.replay.size]

    def matmul_ops(self) -> list[Callable[[], Any]]:
        """The training step's matrix products alone, on the step's own buffers: the actor
        towers, the fused online and target critic, the actor-loss critic pass, each forward
        and backward (``learners.bench`` times them as the step's floor)."""
        return [
            *self._tower_pass.matmuls(),
            *self._critic_pass.matmuls(),
            *self._actor_pass.matmuls(),
        ]

    def activation_ops(self) -> list[Callable[[], Any]]:
        """The training step's activation functions alone, on buffers shaped like the step's
        (the same passes as :meth:`matmul_ops`, forward and backward)."""
        return [
            *self._tower_pass.activations(),
            *self._critic_pass.activations(),
            *self._actor_pass.activations(),
        ]

    def discount(self) -> float:
        """The discount the next train step's critic target uses (``learner.gamma_final``)."""
        return discount(self.cfg, self.train_calls)

    def train_step(self) -> dict[str, float]:
        """``updates_per_step`` gradient steps, each a critic step, then an actor step (with
        the updated critic), then Polyak; the metrics are the last gradient step's.

        This is the order of the authors' code. Agents whose replay is below
        ``learning_starts`` are masked: nothing of theirs changes. The step sizes, the
        discount schedule and ``train_calls`` count gradient steps, not calls.
        """
        mask = self.ready()
        if not any(mask):
            return {}
        with torch.no_grad():
            for _ in range(self.cfg.updates_per_step - 1):
                self._train(mask)
            return self._train(mask)

    def _coefs(self, mask: list[bool]) -> tuple[Tensor, ...]:
        """Per-agent constants of a step with this mask (cached: masks rarely change)."""
        key = tuple(mask)
        hit = self._coef_cache.get(key)
        if hit is None:
            cfg, d, b = self.cfg, self.n_agents, self.cfg.batch_size
            m = [1.0 if on else 0.0 for on in mask]
            dq = torch.tensor([x * 2.0 / b for x in m], device=self.device).view(d, 1, 1)
            tau = torch.tensor([x * cfg.tau for x in m], device=self.device)
            grad_q = torch.tensor([-x / b for x in m], device=self.device).view(d, 1, 1)
            # d/dz of c * mean over the batch and the agent's own action numbers of z^2
            # (zero on the padded outputs of agents with fewer actions)
            c, amax = cfg.actor_preact_reg, self.max_act
            reg = [
                [x * 2.0 * c / (b * a) if k < a else 0.0 for k in range(amax)]
                for x, a in zip(m, self.act_dims, strict=True)
            ]
            reg_t = torch.tensor(reg, device=self.device).view(d, 1, amax)
            hit = (
                dq,
                grad_q.expand(d, b, 1).contiguous(),
                tau.view(d, 1),
                tau.view(d, 1, 1),
                reg_t,
            )
            self._coef_cache[key] = hit
        return hit

    def _train(self, mask: list[bool]) -> dict[str, float]:
        cfg, d, b = self.cfg, self.n_agents, self.cfg.batch_size
        lr_c = [critic_lr(cfg.optimizer, n) for n in self.critic_opt.steps]
        lr_a = [actor_lr(cfg.optimizer, n) for n in self.actor_opt.steps]
        dq_scale, grad_q, tau_c, tau_a, reg = self._coefs(mask)
        scratch, (x_tower, x_critic, x_actor, d_own) = self.scratch, self._flat_x
        tp, cp, ap = self._tower_pass, self._critic_pass, self._actor_pass

        rows = self.replay.sample_indices(b, mask, self.gen_sample)
        self.replay.gather_flat((rows + self._replay_offsets).reshape(-1), out=self._batch_rows)

        # every actor tower the step needs, one bmm per layer; the actor parameters do not
        # change before the actor step, so these outputs serve both steps
        torch.index_select(self._actor_rows, 0, self._tower_perm, out=self._tower_w)
        torch.index_select(scratch, 0, self._idx_tower, out=x_tower)
        tp.forward()

        # critic step: online critic on (s, a) and target critic on (s', pi'(s')), fused
        torch.index_select(scratch, 0, self._idx_critic, out=x_critic)
        cp.forward()
        # r + gamma * Q'(s', pi'(s')), with Q' zeroed after terminal steps (x * 1.0 == x,
        # so a task that never terminates gets the same numbers as without the factor)
        torch.mul(self._q_target, self._bootstrap, out=self._q_next)
        torch.add(self._reward, self._q_next, alpha=self.discount(), out=self._target)
        diff = torch.sub(self._q_online, self._target, out=self._diff)
        torch.mul(diff.unsqueeze(-1), dq_scale, out=self._dq)
        cp.backward(self._dq)
        self.critic_opt.step(lr_c, mask)

        # actor step through the updated critic; the gradient reaches only the own tower
        torch.index_select(scratch, 0, self._idx_actor, out=x_actor)
        ap.forward()
        ap.backward(grad_q)
        assert ap.dx is not None
        torch.index_select(ap.dx, 0, self._idx_own_grad, out=d_own)
        if tp.pre is not None:
            tp.pre_grad_scale = reg
        tp.backward(self._d_own)
        self.actor_opt.step(lr_a, mask)

        # Polyak over the whole joint actor (own tower and copies) and the critic
        self.critics[1].lerp_(self.critics[0], tau_c)
        self.actors[1].lerp_(self.actors[0], tau_a)
        self.train_calls += 1

        c_loss, q_mean, a_loss = (
            torch.stack([diff.square(), self._q_online, self._q_actor]).mean(-1).tolist()
        )
        out: dict[str, float] = {}
        for i in range(d):
            if mask[i]:
                out[f"losses/critic/{i}"] = c_loss[i]
                out[f"losses/actor/{i}"] = -a_loss[i]
                out[f"values/q/{i}"] = q_mean[i]
                out[f"lr/critic/{i}"] = lr_c[i]
                out[f"lr/actor/{i}"] = lr_a[i]
        return out

    # ----------------------------------------------------------------- persistence
    def state_dict(self) -> dict[str, Any]:
        return {
            **super().state_dict(),
            "actors": self.actors.clone(),
            "critics": self.critics.clone(),
            "actor_opt": self.actor_opt.state_dict(),
            "critic_opt": self.critic_opt.state_dict(),
            "noise": self.noise.state_dict(),
            "train_calls": int(self.train_calls),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        super().load_state_dict(state)
        for name in ("actors", "critics"):
            dst, src = getattr(self, name), state[name]
            if tuple(src.shape) != tuple(dst.shape):
                raise ValueError(
                    f"{name}: expected shape {tuple(dst.shape)}, got {tuple(src.shape)}"
                )
            dst.copy_(src)
        self.actor_opt.load_state_dict(state["actor_opt"])
        self.critic_opt.load_state_dict(state["critic_opt"])
        self.noise.load_state_dict(state["noise"])
        self.train_calls = int(state["train_calls"])
