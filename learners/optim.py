"""Optimisers over agent-stacked parameters ``[agent, n]`` with per-agent step counts.

``torch.optim`` keeps one step count per parameter tensor and moves every parameter it
holds, so an agent whose replay is still too small would see its moments decay and its bias
correction advance. These optimisers take a per-agent ``mask``: a masked agent's parameters,
moments and step count stay bit-for-bit unchanged. Each optimiser owns the gradient buffer
``grad`` (same shape as the parameters) that the learner writes before calling ``step``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import torch
from torch import Tensor

from .config import OptimizerConfig

__all__ = ["BatchedAdam", "BatchedOptimizer", "BatchedSGD", "make_optimizer"]


def _copy_into(dst: Tensor, src: Tensor, name: str) -> None:
    if tuple(src.shape) != tuple(dst.shape):
        raise ValueError(f"{name}: expected shape {tuple(dst.shape)}, got {tuple(src.shape)}")
    dst.copy_(src)


class BatchedOptimizer:
    """Base class: the parameter stack, its gradient buffer and per-agent step counts."""

    def __init__(self, param: Tensor) -> None:
        if param.dim() != 2:
            raise ValueError(f"param: expected [agent, n], got shape {tuple(param.shape)}")
        self.param = param
        self.grad = torch.zeros(param.shape, dtype=param.dtype, device=param.device)
        self.steps: list[int] = [0] * param.shape[0]

    def _column(self, values: Sequence[float]) -> Tensor:
        return torch.tensor(values, dtype=self.param.dtype, device=self.param.device).unsqueeze(-1)

    def step(self, lr: Sequence[float], mask: Sequence[bool]) -> None:
        """Update the agents with ``mask[i]`` from ``self.grad``; ``lr[i]``: agent i's step."""
        raise NotImplementedError

    def state_dict(self) -> dict[str, Any]:
        """Moments and step counts (the parameters belong to the caller)."""
        return {"steps": list(self.steps)}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        steps = [int(s) for s in state["steps"]]
        if len(steps) != len(self.steps):
            raise ValueError(f"steps: expected {len(self.steps)} agents, got {len(steps)}")
        self.steps = steps


class BatchedAdam(BatchedOptimizer):
    """Adam (PyTorch's formulation, no weight decay) with a per-agent mask.

    Where PyTorch's fused Adam kernel exists (``torch._fused_adam_``, CPU and CUDA), the
    updating agents' rows go through it: one pass over memory with each agent's own step
    count, and one call for all of them when their step sizes agree (the usual case). That
    is about 2x faster than the portable path, which applies
    ``lr*sqrt(bc2)/bc1 * m / (sqrt(v) + eps*sqrt(bc2))`` (algebraically PyTorch's
    ``lr/bc1 * m / (sqrt(v)/sqrt(bc2) + eps)``) to the whole stack with ``[agent, 1]``
    scalars. The two paths agree to rounding, not bit for bit; a run always uses one.
    """

    def __init__(
        self, param: Tensor, beta1: float, beta2: float, eps: float, fused: bool | None = None
    ) -> None:
        super().__init__(param)
        self.beta1, self.beta2, self.eps = beta1, beta2, eps
        self.exp_avg = torch.zeros_like(self.grad)
        self.exp_avg_sq = torch.zeros_like(self.grad)
        if fused is None:
            fused = hasattr(torch, "_fused_adam_") and param.device.type in ("cpu", "cuda")
        self.fused = fused
        d = param.shape[0]
        # per-agent rows (views, made once) and step counts in the form the kernel reads:
        # 0-d views of one vector, so that all agents' counts advance with one op
        self._rows = [
            (param[i], self.grad[i], self.exp_avg[i], self.exp_avg_sq[i]) for i in range(d)
        ]
        self._step_vec = torch.zeros(d, device=param.device)
        self._step_t = [self._step_vec[i] for i in range(d)]
        self._all = [list(r) for r in zip(*self._rows, strict=True)]

    def _fused_call(self, agents: list[int], lr: float) -> None:
        if len(agents) == len(self._rows):
            params, grads, m, v = self._all
            steps = self._step_t
        else:
            rows = [self._rows[i] for i in agents]
            params, grads, m, v = ([r[k] for r in rows] for k in range(4))
            steps = [self._step_t[i] for i in agents]
        torch._fused_adam_(
            params,
            grads,
            m,
            v,
            [],
            steps,
            lr=lr,
            beta1=self.beta1,
            beta2=self.beta2,
            weight_decay=0.0,
            eps=self.eps,
            amsgrad=False,
            maximize=False,
        )

    def step(self, lr: Sequence[float], mask: Sequence[bool]) -> None:
        agents = [i for i, on in enumerate(mask) if on]
        if not agents:
            return
        for i in agents:
            self.steps[i] += 1
        if self.fused:
            if len(agents) == len(mask):
                self._step_vec.add_(1.0)
            else:
                self._step_vec.copy_(torch.tensor(self.steps, dtype=self._step_vec.dtype))
            if all(lr[i] == lr[agents[0]] for i in agents):
                self._fused_call(agents, float(lr[agents[0]]))
            else:
                for i in agents:
                    self._fused_call([i], float(lr[i]))
            return
        b1, b2 = self.beta1, self.beta2
        w1, w2, eps_i, scale = [], [], [], []
        for i, on in enumerate(mask):
            if on:
                t = self.steps[i]
                bc1, rbc2 = 1.0 - b1**t, math.sqrt(1.0 - b2**t)
                w1.append(1.0 - b1)
                w2.append(1.0 - b2)
                eps_i.append(self.eps * rbc2)
                scale.append(-lr[i] * rbc2 / bc1)
            else:
                w1.append(0.0)
                w2.append(0.0)
                eps_i.append(1.0)
                scale.append(0.0)
        coef = self._column(w1 + w2 + eps_i + scale).view(4, -1, 1)
        g = self.grad
        self.exp_avg.lerp_(g, coef[0])
        self.exp_avg_sq.lerp_(g * g, coef[1])
        denom = self.exp_avg_sq.sqrt().add_(coef[2])
        self.param.addcdiv_(self.exp_avg * coef[3], denom)

    def state_dict(self) -> dict[str, Any]:
        return {
            **super().state_dict(),
            "exp_avg": self.exp_avg.clone(),
            "exp_avg_sq": self.exp_avg_sq.clone(),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        super().load_state_dict(state)
        _copy_into(self.exp_avg, state["exp_avg"], "exp_avg")
        _copy_into(self.exp_avg_sq, state["exp_avg_sq"], "exp_avg_sq")
        self._step_vec.copy_(torch.tensor(self.steps, dtype=self._step_vec.dtype))


class BatchedSGD(BatchedOptimizer):
    """SGD with optional (PyTorch-style, dampening 0) momentum and a per-agent mask."""

    def __init__(self, param: Tensor, momentum: float) -> None:
        super().__init__(param)
        self.momentum = momentum
        self.buf = torch.zeros_like(self.grad)

    def step(self, lr: Sequence[float], mask: Sequence[bool]) -> None:
        if not any(mask):
            return
        for i, on in enumerate(mask):
            if on:
                self.steps[i] += 1
        scale = [-lr[i] if on else 0.0 for i, on in enumerate(mask)]
        if self.momentum == 0.0:
            self.param.addcmul_(self.grad, self._column(scale))
            return
        # PyTorch initialises the buffer with the first gradient; buf = mu*buf + g after that.
        decay = [
            (self.momentum if self.steps[i] > 1 else 0.0) if on else 1.0
            for i, on in enumerate(mask)
        ]
        gain = [1.0 if on else 0.0 for on in mask]
        coef = self._column(decay + gain + scale).view(3, -1, 1)
        self.buf.mul_(coef[0]).addcmul_(self.grad, coef[1])
        self.param.addcmul_(self.buf, coef[2])

    def state_dict(self) -> dict[str, Any]:
        return {**super().state_dict(), "buf": self.buf.clone()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        super().load_state_dict(state)
        _copy_into(self.buf, state["buf"], "buf")


def make_optimizer(cfg: OptimizerConfig, param: Tensor) -> BatchedOptimizer:
    """Build the configured optimiser over the parameter stack ``param`` ([agent, n])."""
    if cfg.name == "adam":
        return BatchedAdam(param, cfg.beta1, cfg.beta2, cfg.eps)
    if cfg.name == "sgd":
        return BatchedSGD(param, cfg.momentum)
    raise ValueError(f"name: unknown optimizer {cfg.name!r}")
