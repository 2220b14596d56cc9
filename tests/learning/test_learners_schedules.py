"""Step-size schedules: the paper's (authors' code) values and the critic/actor relation."""

from __future__ import annotations

import math

import pytest

from learners import OptimizerConfig
from learners.schedules import actor_lr, critic_lr, paper_actor_lr, paper_critic_lr

C = math.exp(-6)


def test_paper_values_at_0_and_1000() -> None:
    cfg = OptimizerConfig()
    assert actor_lr(cfg, 0) == pytest.approx(C)
    assert critic_lr(cfg, 0) == pytest.approx(2 * C)
    assert actor_lr(cfg, 1000) == pytest.approx(C / 2)
    assert critic_lr(cfg, 1000) == pytest.approx(C / 2 + C / 4)


def test_critic_is_faster_and_the_ratio_tends_to_one() -> None:
    for n in (0, 10, 1000, 10**6):
        assert paper_critic_lr(n, C) > paper_actor_lr(n, C)
    assert paper_critic_lr(10**9, C) / paper_actor_lr(10**9, C) == pytest.approx(1.0, abs=1e-5)


def test_constant_schedule() -> None:
    cfg = OptimizerConfig(schedule="constant", actor_lr=1e-4, critic_lr=1e-3)
    assert actor_lr(cfg, 0) == actor_lr(cfg, 5000) == 1e-4
    assert critic_lr(cfg, 0) == critic_lr(cfg, 5000) == 1e-3
