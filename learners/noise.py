"""Exploration noise, batched over agents (one process per agent and action component).

The Ornstein-Uhlenbeck process is discretised exactly as in the authors' code,
``x <- x + theta*(mu - x)*dt + sigma*sqrt(dt)*N(0, 1)``. With rho = 1 - theta*dt it is an
AR(1) process whose variance after k steps from x_0 = mu is
``sigma^2*dt*(1 - rho^(2k)) / (1 - rho^2)`` (stationary: k -> infinity); see
:func:`ou_variance`.
"""

from __future__ import annotations

import math
from typing import Any

import torch
from torch import Tensor

from .config import ExplorationConfig

__all__ = ["Exploration", "ou_variance"]


def ou_variance(cfg: ExplorationConfig, steps: float = math.inf) -> float:
    """Variance of the discrete OU process ``steps`` updates after starting at ``mu``."""
    rho = 1.0 - cfg.theta * cfg.dt
    stationary = cfg.sigma**2 * cfg.dt / (1.0 - rho * rho)
    if math.isinf(steps):
        return stationary
    return stationary * (1.0 - rho ** (2 * steps))


class Exploration:
    """Noise of shape ``shape`` (e.g. ``[agent, action]``) drawn from a given generator."""

    def __init__(
        self, cfg: ExplorationConfig, shape: tuple[int, ...], device: torch.device | str = "cpu"
    ) -> None:
        self.cfg = cfg
        self.shape = tuple(shape)
        self.x = torch.full(self.shape, cfg.mu, dtype=torch.float32, device=device)
        self.sigma = cfg.sigma
        self.calls = 0

    def reset(self) -> None:
        """Restart the OU process at ``mu`` (called at epoch starts) unless ``reset`` is
        ``never``; the sigma decay keeps going either way."""
        if self.cfg.reset == "epoch":
            self.x.fill_(self.cfg.mu)

    def sample(self, gen: torch.Generator) -> Tensor:
        """Advance the process one step and return the noise (a fresh tensor)."""
        cfg = self.cfg
        if cfg.kind == "none":
            out = torch.zeros_like(self.x)
        else:
            eps = torch.randn(self.shape, generator=gen, dtype=self.x.dtype, device=self.x.device)
            if cfg.kind == "ou":
                drift = (cfg.mu - self.x) * (cfg.theta * cfg.dt)
                self.x.add_(drift + eps * (self.sigma * math.sqrt(cfg.dt)))
                out = self.x.clone()
            else:
                out = eps.mul_(self.sigma)
        self.calls += 1
        self.sigma = max(self.sigma * cfg.decay, cfg.sigma_min)
        return out

    def state_dict(self) -> dict[str, Any]:
        return {"x": self.x.clone(), "sigma": float(self.sigma), "calls": int(self.calls)}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        x = state["x"]
        if tuple(x.shape) != self.shape:
            raise ValueError(f"x: expected shape {self.shape}, got {tuple(x.shape)}")
        self.x.copy_(x)
        self.sigma = float(state["sigma"])
        self.calls = int(state["calls"])
