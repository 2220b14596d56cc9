"""Step-size and discount schedules as functions of the number of gradient steps taken.

The paper's (A2) wants a critic step that is initially larger than the actor's and a ratio
that tends to 1; the authors' code realises it with the two harmonic schedules below. The
critic gets the larger one: the paper's Appendix B swaps the labels of the two formulas, its
Section 3.5 and the authors' code both make the critic the faster learner, and we follow them.

The functions are plain arithmetic, so they accept Python numbers (what the learners use: a
handful of per-agent scalars per step) as well as tensors.
"""

from __future__ import annotations

from typing import TypeVar

from .config import ActorCriticConfig, OptimizerConfig

__all__ = ["actor_lr", "critic_lr", "discount", "paper_actor_lr", "paper_critic_lr"]

N = TypeVar("N")


def paper_actor_lr(n: N, c: float, decay_steps: float = 1000.0) -> N:
    """``c / (n/T + 1)``: the actor's (slower) harmonic step size."""
    return c / (n / decay_steps + 1.0)  # type: ignore[operator, return-value]


def paper_critic_lr(n: N, c: float, decay_steps: float = 1000.0) -> N:
    """``c / (n/T + 1) + c / (n/T + 1)^2``: the critic's (faster) step size."""
    x = n / decay_steps + 1.0  # type: ignore[operator]
    return c / x + c / (x * x)  # type: ignore[return-value]


def actor_lr(cfg: OptimizerConfig, n: int) -> float:
    """The actor step size after ``n`` gradient steps of that agent."""
    if cfg.schedule == "paper":
        return float(paper_actor_lr(float(n), cfg.actor_lr, cfg.decay_steps))
    return cfg.actor_lr


def critic_lr(cfg: OptimizerConfig, n: int) -> float:
    """The critic step size after ``n`` gradient steps of that agent."""
    if cfg.schedule == "paper":
        return float(paper_critic_lr(float(n), cfg.critic_lr, cfg.decay_steps))
    return cfg.critic_lr


def discount(cfg: ActorCriticConfig, n: int) -> float:
    """The discount of the critic target at train step ``n`` (counted from 0).

    ``gamma`` up to ``gamma_ramp[0]``, then linear to ``gamma_final``, reached at
    ``gamma_ramp[1]`` and kept. A ramp lets a short-sighted critic first teach the actors
    which station to head for (the immediate coverage gain) and a far-sighted one then teach
    them to get there fast and stop on it.
    """
    if cfg.gamma_final is None:
        return cfg.gamma
    first, last = cfg.gamma_ramp
    if n >= last:
        return cfg.gamma_final
    if n <= first:
        return cfg.gamma
    return cfg.gamma + (cfg.gamma_final - cfg.gamma) * (n - first) / (last - first)
