"""Set-based actors: attention over the entities of a local state, batched over towers.

A local state that lists 2-D points (the landmarks' offsets, the other agents' offsets) is a
set of entities whose order carries no meaning, and a task can ask an agent for a function
of the whole set, such as which landmark it wins in a matching of agents to landmarks. A
flat MLP has to learn that function once per ordering; an attention actor computes it the
same way for every ordering. Each point ``q`` becomes a token ``(q, |q|^2)`` embedded by
its set's linear map (the squared length lets a bilinear attention score rank the distance
between any two points, ``|u - v|^2 = |u|^2 + |v|^2 - 2 u.v``), a learnt token stands for
the agent itself, pre-norm transformer layers mix them, and the agent's token, normalised,
goes through a linear layer and the actor's output squashing (tanh or clip) to the action.
The keys have no bias: it would add the same number to every score of a query, which the
softmax ignores, so its gradient is zero and an optimiser would only move it by rounding
noise.

Parameters live in a flat row per network, as for :mod:`learners.nets`, so that the
learners' stacks (``[2, D, D, n_params]``), the policy messages and the Polyak updates
need no change. :class:`EntityPass` has the interface of :class:`~learners.nets.MlpPass`
that the actor towers use (an ``x`` buffer with a trailing ones column, ``forward``,
``backward`` of the first ``n_back`` towers into ``grads``, an optional penalty on the
pre-activation), and runs T towers as batched matrix products. Its backward recomputes the
differentiated towers under autograd, which at these sizes costs less than writing
attention's backward out by hand would save.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import torch
import torch.nn.functional as F
from torch import Tensor

from .nets import squash

__all__ = ["EntityLayout", "EntityPass"]

_FEATURES = 3  # (x, y, x^2 + y^2) per point


@dataclass(frozen=True)
class EntityLayout:
    """Parameter layout of one attention actor.

    ``sets``: ``(first column, number of points)`` of each set of 2-D points in the local
    state; ``width``: token width; ``layers``: transformer layers; ``heads``: attention
    heads (dividing ``width``); ``n_out``: (padded) action size.
    """

    sets: tuple[tuple[int, int], ...]
    width: int
    layers: int
    heads: int
    n_out: int
    blocks: dict[str, tuple[int, tuple[int, ...]]] = field(init=False, repr=False)
    n_params: int = field(init=False)

    def __post_init__(self) -> None:
        if not self.sets or any(c <= 0 or o < 0 for o, c in self.sets):
            raise ValueError(f"sets: need >= 1 (first column >= 0, points > 0), got {self.sets}")
        if self.layers < 1:
            raise ValueError(f"layers: the agent's token needs >= 1 layer, got {self.layers}")
        if self.width <= 0 or self.heads <= 0 or self.width % self.heads:
            raise ValueError(
                f"width {self.width} must be a positive multiple of heads {self.heads}"
            )
        w = self.width
        shapes: list[tuple[str, tuple[int, ...]]] = []
        for s in range(len(self.sets)):
            shapes += [(f"embed{s}.w", (_FEATURES, w)), (f"embed{s}.b", (w,))]
        shapes.append(("me", (w,)))
        for k in range(self.layers):
            shapes += [
                (f"l{k}.ln1.g", (w,)),
                (f"l{k}.ln1.b", (w,)),
                (f"l{k}.qkv.w", (w, 3 * w)),
                (f"l{k}.q.b", (w,)),
                (f"l{k}.v.b", (w,)),
                (f"l{k}.proj.w", (w, w)),
                (f"l{k}.proj.b", (w,)),
                (f"l{k}.ln2.g", (w,)),
                (f"l{k}.ln2.b", (w,)),
                (f"l{k}.ff1.w", (w, 2 * w)),
                (f"l{k}.ff1.b", (2 * w,)),
                (f"l{k}.ff2.w", (2 * w, w)),
                (f"l{k}.ff2.b", (w,)),
            ]
        shapes += [
            ("out.ln.g", (w,)),
            ("out.ln.b", (w,)),
            ("head.w", (w, self.n_out)),
            ("head.b", (self.n_out,)),
        ]
        blocks, o = {}, 0
        for name, shape in shapes:
            blocks[name] = (o, shape)
            o += math.prod(shape)
        object.__setattr__(self, "blocks", blocks)
        object.__setattr__(self, "n_params", o)

    @property
    def n_inputs(self) -> int:
        """Local-state columns the actor reads: up to the end of the last set."""
        return max(o + 2 * c for o, c in self.sets)

    def views(self, flat: Tensor) -> dict[str, Tensor]:
        """``{name: [T, *shape]}`` views of a ``[T, n_params]`` tensor (biases and gains
        as ``[T, 1, n]`` so that they broadcast over a batch)."""
        if flat.dim() != 2 or flat.shape[1] != self.n_params:
            raise ValueError(f"flat: expected [T, {self.n_params}], got {tuple(flat.shape)}")
        out = {}
        for name, (o, shape) in self.blocks.items():
            v = flat[:, o : o + math.prod(shape)]
            out[name] = v.unflatten(1, shape) if len(shape) == 2 else v.unsqueeze(1)
        return out

    def real_index(self, out_real: int) -> Tensor:
        """Positions of the parameters of an actor with ``out_real`` actions, in row order
        (the exchanged policy vector): everything but the padded action columns."""
        if not 0 < out_real <= self.n_out:
            raise ValueError(f"out_real: {out_real} does not fit {self.n_out} actions")
        parts = []
        for name, (o, shape) in self.blocks.items():
            if name == "head.w":
                rows = torch.arange(shape[0]).unsqueeze(1) * shape[1]
                parts.append(o + (rows + torch.arange(out_real)).flatten())
            elif name == "head.b":
                parts.append(o + torch.arange(out_real))
            else:
                parts.append(o + torch.arange(math.prod(shape)))
        return torch.cat(parts)

    def init(self, gen: torch.Generator, out_real: int, out_init: float) -> Tensor:
        """One parameter row: linear maps ~ U(+-sqrt(6 / (fan_in + fan_out))), biases and the
        agent's token 0, layer-norm gains 1; ``out_init > 0`` draws the head from
        U(+-out_init). Padded action columns stay 0."""
        row = torch.zeros(self.n_params)
        for name, (o, shape) in self.blocks.items():
            n = math.prod(shape)
            if name.endswith(".g"):
                row[o : o + n] = 1.0
            elif name.endswith(".w"):
                fan_in, fan_out = shape
                if name == "head.w":
                    fan_out = out_real
                bound = math.sqrt(6.0 / (fan_in + fan_out))
                if name == "head.w" and out_init > 0.0:
                    bound = out_init
                w = (torch.rand(fan_in, fan_out, generator=gen) * 2.0 - 1.0) * bound
                block = torch.zeros(shape)
                block[:, :fan_out] = w
                row[o : o + n] = block.flatten()
        return row

    def pre_output(self, flat: Tensor, x: Tensor) -> Tensor:
        """The actions before the output squashing, ``[T, B, n_out]``, of the T actors in
        ``flat`` on their local states ``x`` (``[T, B, >= n_inputs]``)."""
        p = self.views(flat)
        t, b = x.shape[0], x.shape[1]
        w, h = self.width, self.heads
        tokens = [p["me"].unsqueeze(1).expand(t, b, 1, w)]
        for s, (o, c) in enumerate(self.sets):
            pts = x[:, :, o : o + 2 * c].reshape(t, b * c, 2)
            feats = torch.cat([pts, pts.square().sum(-1, keepdim=True)], dim=-1)
            emb = torch.baddbmm(p[f"embed{s}.b"], feats, p[f"embed{s}.w"])
            tokens.append(emb.view(t, b, c, w))
        z = torch.cat(tokens, dim=2)  # [T, B, N, W]
        n = z.shape[2]
        for k in range(self.layers):
            # the last layer's output is read at the agent's own token only, so only that
            # token queries there (and only it goes through the feed-forward)
            last = k == self.layers - 1
            u = _norm(z.view(t, b * n, w), p[f"l{k}.ln1.g"], p[f"l{k}.ln1.b"])
            wq, wkv = p[f"l{k}.qkv.w"].split((w, 2 * w), dim=2)
            kk, v = torch.bmm(u, wkv).chunk(2, -1)
            v = v + p[f"l{k}.v.b"]
            if last:
                u = u.view(t, b, n, w)[:, :, 0]
                z = z[:, :, :1]
            q = torch.baddbmm(p[f"l{k}.q.b"], u, wq)
            nq = 1 if last else n
            att = F.scaled_dot_product_attention(
                q.reshape(t * b, nq, h, w // h).transpose(1, 2),
                kk.reshape(t * b, n, h, w // h).transpose(1, 2),
                v.reshape(t * b, n, h, w // h).transpose(1, 2),
            )  # [T*B, H, nq, W/H]
            att = att.transpose(1, 2).reshape(t, b * nq, w)
            z = z + torch.baddbmm(p[f"l{k}.proj.b"], att, p[f"l{k}.proj.w"]).view(t, b, nq, w)
            u = _norm(z.view(t, b * nq, w), p[f"l{k}.ln2.g"], p[f"l{k}.ln2.b"])
            hid = F.gelu(torch.baddbmm(p[f"l{k}.ff1.b"], u, p[f"l{k}.ff1.w"]))
            z = z + torch.baddbmm(p[f"l{k}.ff2.b"], hid, p[f"l{k}.ff2.w"]).view(t, b, nq, w)
        me = _norm(z[:, :, 0], p["out.ln.g"], p["out.ln.b"])
        return torch.baddbmm(p["head.b"], me, p["head.w"])


def _norm(z: Tensor, gain: Tensor, bias: Tensor) -> Tensor:
    """Layer norm over the last axis with one gain and bias per tower ([T, 1, W])."""
    return torch.addcmul(bias, F.layer_norm(z, z.shape[-1:]), gain)


class EntityPass:
    """T attention actors over preallocated input and output buffers (the tower interface
    of :class:`~learners.nets.MlpPass`: ``x`` ``[T, batch, in + 1]`` with a ones column the
    actor ignores, ``out`` ``[T, batch, n_out]``, ``backward`` writing the weight gradients
    of the first ``n_back`` towers into ``grads``)."""

    def __init__(
        self,
        layout: EntityLayout,
        weights: Tensor,
        batch: int,
        n_inputs: int,
        n_back: int = 0,
        grads: Tensor | None = None,
        out: Tensor | None = None,
        keep_pre: bool = False,
        out_act: str = "tanh",
    ) -> None:
        t, dev = weights.shape[0], weights.device
        self.layout, self.weights, self.n_back, self.grads = layout, weights, n_back, grads
        self.out_act = out_act
        self.x = torch.empty(t, batch, n_inputs + 1, device=dev)
        self._out = out if out is not None else torch.empty(t, batch, layout.n_out, device=dev)
        self.pre = torch.empty(t, batch, layout.n_out, device=dev) if keep_pre else None
        self.pre_grad_scale: Tensor | None = None
        """If set ([n_back, 1, 1 or out]): ``backward`` adds ``scale * pre`` to the gradient at
        the pre-activation output, the gradient of ``scale / 2 * sum(pre^2)``."""

    @property
    def out(self) -> Tensor:
        return self._out

    def forward(self) -> Tensor:
        """Run on the current contents of ``x``; returns the output buffer."""
        with torch.no_grad():
            z = self.layout.pre_output(self.weights, self.x)
            if self.pre is not None:
                self.pre.copy_(z)
            squash(self.out_act, z, out=self._out)
        return self._out

    def backward(self, grad_out: Tensor) -> None:
        """Write d loss / d parameters of the first ``n_back`` towers into ``grads``, given
        d loss / d output (``[n_back, batch, n_out]``) at the inputs of the last forward."""
        n = self.n_back
        if self.grads is None or n == 0:
            raise ValueError("backward: this pass has no gradients to write")
        with torch.enable_grad():
            w = self.weights[:n].detach().requires_grad_(True)
            z = self.layout.pre_output(w, self.x[:n])
            loss = (squash(self.out_act, z) * grad_out).sum()
            if self.pre_grad_scale is not None:
                loss = loss + 0.5 * (self.pre_grad_scale * z.square()).sum()
            (g,) = torch.autograd.grad(loss, w)
        self.grads[:n].copy_(g)

    def matmuls(self) -> list[Callable[[], Tensor]]:
        """No separate matrix-product floor: the attention pass is timed whole."""
        return []

    def activations(self) -> list[Callable[[], Tensor]]:
        """No separate activation work (see :meth:`matmuls`)."""
        return []
