"""Batched MLPs over flat parameter stacks, with hand-written backward passes.

A network of agent i is a row of a ``[..., n_params]`` tensor; :class:`MlpLayout` says where
each layer's ``W`` (``[in, out]``, used as ``x @ W``) and ``b`` live in the row and hands out
``[T, in, out]`` / ``[T, 1, out]`` views over ``T`` rows, so that T networks run as one
``baddbmm`` per layer. Sizes are padded to the widest agent; padded weights are zero and
receive zero gradient, so they stay zero.

The backward passes are written out instead of using autograd because a training step needs
only some of the gradients (weight gradients for the critic's own loss, input gradients for
the actor's loss through the critic) and because autograd's per-op bookkeeping costs about as
much as the arithmetic at these sizes. ``tests/learning/test_learners_nets.py`` checks them against
autograd.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import torch
import torch.nn.functional as F
from torch import Tensor

from .config import ACTOR_OUTPUTS

__all__ = [
    "Layers",
    "MlpCache",
    "MlpLayout",
    "MlpPass",
    "activation_backward",
    "clip_backward",
    "mlp_backward",
    "mlp_forward",
    "squash",
]

Layers = list[tuple[Tensor, Tensor]]


@dataclass(frozen=True)
class MlpLayout:
    """Parameter layout of one MLP with (padded) layer sizes ``sizes = (in, h_1, ..., out)``."""

    sizes: tuple[int, ...]
    offsets: tuple[tuple[int, int], ...] = field(init=False)
    n_params: int = field(init=False)

    def __post_init__(self) -> None:
        if len(self.sizes) < 2 or min(self.sizes) <= 0:
            raise ValueError(f"sizes: need >= 2 positive sizes, got {self.sizes}")
        offs, o = [], 0
        for i, j in zip(self.sizes[:-1], self.sizes[1:], strict=True):
            offs.append((o, o + i * j))
            o += i * j + j
        object.__setattr__(self, "offsets", tuple(offs))
        object.__setattr__(self, "n_params", o)

    def layers(self, flat: Tensor) -> Layers:
        """``[(W [T, in, out], b [T, 1, out]), ...]`` views of a ``[T, n_params]`` tensor."""
        if flat.dim() != 2 or flat.shape[1] != self.n_params:
            raise ValueError(f"flat: expected [T, {self.n_params}], got {tuple(flat.shape)}")
        out = []
        for (wo, bo), i, j in zip(self.offsets, self.sizes[:-1], self.sizes[1:], strict=True):
            w = flat[:, wo : wo + i * j].unflatten(1, (i, j))
            b = flat[:, bo : bo + j].unsqueeze(1)
            out.append((w, b))
        return out

    def real_index(self, in_real: int, out_real: int) -> Tensor:
        """Positions (in row order) of the parameters of an unpadded net ``in_real -> out_real``.

        This is the order of the exchanged policy vector: per layer, ``W`` row-major
        (``[in, out]``) then ``b``.
        """
        real = list(self.sizes)
        real[0], real[-1] = in_real, out_real
        if in_real > self.sizes[0] or out_real > self.sizes[-1] or min(in_real, out_real) <= 0:
            raise ValueError(f"real sizes ({in_real}, {out_real}) do not fit {self.sizes}")
        parts = []
        for (wo, bo), j, ri, rj in zip(
            self.offsets, self.sizes[1:], real[:-1], real[1:], strict=True
        ):
            rows = torch.arange(ri).unsqueeze(1) * j + torch.arange(rj).unsqueeze(0)
            parts.append(wo + rows.flatten())
            parts.append(bo + torch.arange(rj))
        return torch.cat(parts)

    def init(
        self,
        gen: torch.Generator,
        in_real: int,
        out_real: int,
        scheme: str,
        out_init: float,
    ) -> Tensor:
        """One padded parameter row drawn for the unpadded net ``in_real -> out_real``.

        ``glorot_uniform``: W ~ U(+-sqrt(6/(fan_in+fan_out))), b = 0 (Keras' Dense default,
        the authors' code); ``torch_default``: W, b ~ U(+-1/sqrt(fan_in)) (``nn.Linear``).
        ``out_init > 0`` replaces the last layer's W by U(+-out_init) (Keras' RandomUniform
        kernel initializer of the authors' actor output layer).
        """
        real = list(self.sizes)
        real[0], real[-1] = in_real, out_real
        row = torch.zeros(self.n_params)
        n_layers = len(self.offsets)
        layers = zip(self.offsets, self.sizes[:-1], self.sizes[1:], strict=True)
        for k, ((wo, bo), i, j) in enumerate(layers):
            ri, rj = real[k], real[k + 1]
            if scheme == "glorot_uniform":
                bound = math.sqrt(6.0 / (ri + rj))
                b = torch.zeros(rj)
            elif scheme == "torch_default":
                bound = 1.0 / math.sqrt(ri)
                b = (torch.rand(rj, generator=gen) * 2.0 - 1.0) * bound
            else:
                raise ValueError(f"init: unknown scheme {scheme!r}")
            if k == n_layers - 1 and out_init > 0.0:
                bound = out_init
            w = (torch.rand(ri, rj, generator=gen) * 2.0 - 1.0) * bound
            wpad = torch.zeros(i, j)
            wpad[:ri, :rj] = w
            row[wo : wo + i * j] = wpad.flatten()
            row[bo : bo + rj] = b
        return row


def clip_backward(grad: Tensor, post: Tensor, out: Tensor | None = None) -> Tensor:
    """The ``clip`` output's gradient: ``grad`` (d loss / d action) passes inside the box and,
    on its edge, where descent would move the action back inside; only a push further out
    is dropped. A plain hardtanh drops every gradient on the edge, and in a DDPG actor step
    that is a trap: once the critic's early slope has pushed the actions onto the edge, the
    critic can no longer call them back (a 3DPG run on the D = 4 split task had every
    action number at +-1 within 10,000 steps). ``out`` may alias ``grad``."""
    outward = (post.abs() >= 1.0) & (post * grad < 0.0)
    if out is None:
        return grad.masked_fill(outward, 0.0)
    if out.data_ptr() != grad.data_ptr():
        out.copy_(grad)
    return out.masked_fill_(outward, 0.0)


class _Clip(torch.autograd.Function):
    """``clamp(z, -1, 1)`` with :func:`clip_backward` as its gradient."""

    @staticmethod
    def forward(ctx: Any, z: Tensor) -> Tensor:
        post = z.clamp(-1.0, 1.0)
        ctx.save_for_backward(post)
        return post

    @staticmethod
    def backward(ctx: Any, grad: Tensor) -> Tensor:
        (post,) = ctx.saved_tensors
        return clip_backward(grad, post)


_ACT = {"gelu": F.gelu, "relu": torch.relu, "tanh": torch.tanh, "clip": _Clip.apply}


def squash(name: str, z: Tensor, out: Tensor | None = None) -> Tensor:
    """The actor output ``name`` (one of :data:`~learners.config.ACTOR_OUTPUTS`) of the
    pre-activation ``z``, into ``out`` when given; without ``out`` it is differentiable (the
    reference and the entity actor's autograd use it)."""
    if name not in ACTOR_OUTPUTS:
        raise ValueError(f"output: unknown {name!r}, expected one of {ACTOR_OUTPUTS}")
    return _activation(name, z, out)


def _activation(name: str, z: Tensor, out: Tensor | None) -> Tensor:
    if out is None:
        return _ACT[name](z)
    if name == "gelu":
        return torch.ops.aten.gelu.out(z, out=out)
    if name == "tanh":
        return torch.tanh(z, out=out)
    if name == "relu":
        return torch.clamp(z, min=0.0, out=out)
    if name == "clip":
        return torch.clamp(z, -1.0, 1.0, out=out)
    raise ValueError(f"activation: unknown {name!r}")


def activation_backward(
    name: str, grad: Tensor, pre: Tensor, post: Tensor, out: Tensor | None = None
) -> Tensor:
    """Gradient through an activation, given its input ``pre`` and output ``post``.

    ``out`` may alias ``grad`` (the update is elementwise). ``clip`` reads ``post`` only
    (:func:`clip_backward`), so an in-place output serves.
    """
    aten = torch.ops.aten
    if name == "gelu":
        if out is None:
            return aten.gelu_backward(grad, pre)
        return aten.gelu_backward.grad_input(grad, pre, grad_input=out)
    if name == "tanh":
        if out is None:
            return aten.tanh_backward(grad, post)
        return aten.tanh_backward.grad_input(grad, post, grad_input=out)
    if name == "relu":
        if out is None:
            return aten.threshold_backward(grad, post, 0)
        return aten.threshold_backward.grad_input(grad, post, 0, grad_input=out)
    if name == "clip":
        return clip_backward(grad, post, out)
    raise ValueError(f"activation: unknown {name!r}")


@dataclass
class MlpCache:
    """What the backward pass needs: each layer's input and each activation's in/out."""

    inputs: list[Tensor]
    pre: list[Tensor]
    out: Tensor

    def take(self, n: int) -> MlpCache:
        """The cache of the first ``n`` of the T networks (views, no copies)."""
        return MlpCache([x[:n] for x in self.inputs], [z[:n] for z in self.pre], self.out[:n])


def mlp_forward(layers: Layers, x: Tensor, act: str, out_act: str | None) -> MlpCache:
    """Run T networks on ``x`` ([T, batch, in]); the output is ``cache.out``.

    The allocating reference path (used for acting and in tests); training uses
    :class:`MlpPass`.
    """
    inputs, pre = [], []
    h = x
    last = len(layers) - 1
    for k, (w, b) in enumerate(layers):
        inputs.append(h)
        z = torch.baddbmm(b, h, w)
        if k < last:
            pre.append(z)
            h = _activation(act, z, None)
        else:
            h = z if out_act is None else _activation(out_act, z, None)
    return MlpCache(inputs, pre, h)


def mlp_backward(
    layers: Layers,
    cache: MlpCache,
    grad_out: Tensor,
    act: str,
    out_act: str | None,
    grads: Layers | None = None,
    input_rows: slice | None = None,
) -> Tensor | None:
    """Backpropagate ``grad_out`` (d loss / d output, [T, batch, out]) (reference path).

    Writes the weight gradients into ``grads`` (same layout as ``layers``) when given;
    returns d loss / d input restricted to ``input_rows`` when given (else None).
    """
    d = grad_out
    if out_act is not None:
        d = activation_backward(out_act, d, cache.out, cache.out)
    for k in range(len(layers) - 1, -1, -1):
        w, _ = layers[k]
        if grads is not None:
            gw, gb = grads[k]
            torch.bmm(cache.inputs[k].transpose(1, 2), d, out=gw)
            torch.sum(d, dim=1, keepdim=True, out=gb)
        if k == 0:
            if input_rows is None:
                return None
            return torch.bmm(d, w[:, input_rows, :].transpose(1, 2))
        d = torch.bmm(d, w.transpose(1, 2))
        d = activation_backward(act, d, cache.pre[k - 1], cache.inputs[k])
    return None


class MlpPass:
    """A fixed-shape forward/backward pass of T networks over preallocated buffers.

    A training step runs the same shapes every time, so every buffer and every view
    (weights, their transposes, the slices the backward pass reads) is made once here and
    each step is only the kernel calls; at these sizes the per-op Python/dispatcher cost
    would otherwise rival the arithmetic, and reused buffers stay warm in cache.

    The first layer's bias is folded into its weight: the input buffer ``x`` has a last
    column of ones (the caller's gather writes it) and ``W_1`` and ``b_1``, adjacent in the
    parameter row, are used as one ``[in + 1, out]`` matrix. That removes a broadcast add
    over the widest activation and the bias-gradient reduction over it. (Hidden layers are
    not folded: their activation would have to be written into a strided buffer, which is
    slow, and ``aten::gelu.out`` does not even honour a non-contiguous ``out`` in torch
    2.13; all activation outputs here are contiguous.)

    ``backward`` differentiates the first ``n_back`` networks only (e.g. the online half of
    a fused online/target critic pass).
    """

    def __init__(
        self,
        layout: MlpLayout,
        weights: Tensor,
        batch: int,
        act: str,
        out_act: str | None,
        n_back: int = 0,
        grads: Tensor | None = None,
        input_grad: bool = False,
        out: Tensor | None = None,
        like: MlpPass | None = None,
        keep_pre: bool = False,
    ) -> None:
        t, sizes = weights.shape[0], layout.sizes
        dev = weights.device
        self.act, self.out_act = act, out_act
        n_layers = len(layout.offsets)
        self.n_layers = n_layers
        wo0 = layout.offsets[0][0]
        self.w1 = weights[:, wo0 : wo0 + (sizes[0] + 1) * sizes[1]].unflatten(
            1, (sizes[0] + 1, sizes[1])
        )
        layers = layout.layers(weights)

        def buf(name: str, k: int, shape: tuple[int, ...]) -> Tensor:
            if like is not None:
                return getattr(like, name)[k][: shape[0]]
            return torch.empty(shape, device=dev)

        self.x = like.x[:t] if like is not None else torch.empty(t, batch, sizes[0] + 1, device=dev)
        self.z = []
        for k in range(n_layers):
            shape = (t, batch, sizes[k + 1])
            self.z.append(out if (k == n_layers - 1 and out is not None) else buf("z", k, shape))
        self.h = [buf("h", k, (t, batch, sizes[k + 1])) for k in range(n_layers - 1)]
        if not all(v.is_contiguous() for v in (*self.z, *self.h)):
            raise ValueError("out: activation buffers must be contiguous")
        self.w = [self.w1] + [w for w, _ in layers[1:]]
        self.b = [None] + [b for _, b in layers[1:]]
        # backward
        n = n_back
        self.n_back = n
        self.gw: list[Tensor] = []
        self.gb: list[Tensor | None] = []
        if grads is not None:
            glayers = layout.layers(grads[:n])
            self.gw = [
                grads[:n, wo0 : wo0 + (sizes[0] + 1) * sizes[1]].unflatten(
                    1, (sizes[0] + 1, sizes[1])
                )
            ] + [w for w, _ in glayers[1:]]
            self.gb = [None] + [b for _, b in glayers[1:]]
        self.d = [buf("d", k, (n, batch, sizes[k + 1])) for k in range(n_layers - 1)] if n else []
        self.inputs_t = [self.x[:n].transpose(1, 2)] + [h[:n].transpose(1, 2) for h in self.h]
        self.w_t = [self.w1[:n, : sizes[0], :].transpose(1, 2)] + [
            w[:n].transpose(1, 2) for w in self.w[1:]
        ]
        self.z_n = [z[:n] for z in self.z]
        self.h_n = [h[:n] for h in self.h]
        self.dx = torch.empty(n * batch * sizes[0] + 1, device=dev) if input_grad else None
        if self.dx is not None:
            self.dx[-1] = 0.0  # the pad source for gathers from dx
        self.dx_view = self.dx[:-1].view(n, batch, sizes[0]) if self.dx is not None else None
        # the output activation's input, kept for a penalty on it (``pre_grad_scale``)
        self.pre = torch.empty(t, batch, sizes[-1], device=dev) if keep_pre else None
        self.pre_grad_scale: Tensor | None = None
        """If set ([n_back, 1, 1 or out]): ``backward`` adds ``scale * pre`` to the gradient at the
        output activation's input, the gradient of ``scale / 2 * sum(pre^2)``."""

    @property
    def out(self) -> Tensor:
        return self.z[-1]

    def matmuls(self) -> list[Callable[[], Tensor]]:
        """The pass's matrix products alone, forward then backward, on its own buffers (same
        shapes, strides and dtype; no activations, no copies): what a benchmark times as the
        step's floor. Running them overwrites the pass's activation and gradient buffers."""
        ops: list[Callable[[], Tensor]] = [lambda: torch.bmm(self.x, self.w[0], out=self.z[0])]
        for k in range(1, self.n_layers):
            ops.append(
                lambda k=k: torch.baddbmm(self.b[k], self.h[k - 1], self.w[k], out=self.z[k])
            )
        if not self.n_back:
            return ops
        last = self.n_layers - 1
        grad = [*self.d, self.z_n[last]]  # the gradient at each layer's output
        for k in range(last, -1, -1):
            if self.gw:
                ops.append(lambda k=k: torch.bmm(self.inputs_t[k], grad[k], out=self.gw[k]))
            if k > 0:
                ops.append(lambda k=k: torch.bmm(grad[k], self.w_t[k], out=self.d[k - 1]))
        if self.dx_view is not None:
            ops.append(lambda: torch.bmm(grad[0], self.w_t[0], out=self.dx_view))
        return ops

    def activations(self) -> list[Callable[[], Tensor]]:
        """The pass's activation functions alone, forward then backward (the same calls,
        shapes and dtype as :meth:`forward` and :meth:`backward`): the elementwise work a
        benchmark puts beside the matmul floor. The backward calls write to scratch
        buffers of their own, so repeating them cannot drift into denormal values."""
        last = self.n_layers - 1
        ops: list[Callable[[], Tensor]] = [
            lambda k=k: _activation(self.act, self.z[k], self.h[k]) for k in range(last)
        ]
        if self.out_act is not None:
            out_act, z_last = self.out_act, self.z[last]
            scratch_out = torch.empty_like(z_last)
            ops.append(lambda: _activation(out_act, z_last, scratch_out))
        if not self.n_back:
            return ops
        if self.out_act is not None:
            out_act, z_n = self.out_act, self.z_n[last]
            ops.append(lambda: activation_backward(out_act, z_n, z_n, z_n))
        for k in range(last, 0, -1):
            scratch = torch.empty_like(self.d[k - 1])
            ops.append(
                lambda k=k, s=scratch: activation_backward(
                    self.act, self.d[k - 1], self.z_n[k - 1], self.h_n[k - 1], out=s
                )
            )
        return ops

    def forward(self) -> Tensor:
        """Run on the current contents of ``x``; returns the output buffer."""
        last = self.n_layers - 1
        torch.bmm(self.x, self.w[0], out=self.z[0])
        for k in range(1, self.n_layers):
            _activation(self.act, self.z[k - 1], self.h[k - 1])
            torch.baddbmm(self.b[k], self.h[k - 1], self.w[k], out=self.z[k])
        if self.out_act is not None:
            if self.pre is not None:
                self.pre.copy_(self.z[last])
            _activation(self.out_act, self.z[last], self.z[last])
        return self.z[last]

    def backward(self, grad_out: Tensor) -> Tensor | None:
        """Backpropagate d loss / d output of the first ``n_back`` networks.

        Writes weight gradients if the pass has ``grads``; returns d loss / d input
        ([n_back, batch, in], without the ones column) if it has ``input_grad``.
        """
        d = grad_out
        last = self.n_layers - 1
        if self.out_act is not None:
            d = activation_backward(self.out_act, d, self.z_n[last], self.z_n[last])
            if self.pre_grad_scale is not None and self.pre is not None:
                d.addcmul_(self.pre[: self.n_back], self.pre_grad_scale)
        for k in range(last, -1, -1):
            if self.gw:
                torch.bmm(self.inputs_t[k], d, out=self.gw[k])
                gb = self.gb[k]
                if gb is not None:
                    torch.sum(d, dim=1, keepdim=True, out=gb)
            if k == 0:
                break
            nd = torch.bmm(d, self.w_t[k], out=self.d[k - 1])
            d = activation_backward(self.act, nd, self.z_n[k - 1], self.h_n[k - 1], out=nd)
        if self.dx_view is not None:
            return torch.bmm(d, self.w_t[0], out=self.dx_view)
        return None
