"""Schedules: the paper's step sizes (authors' code) and their critic/actor relation, and
the discount's ramp (``learner.gamma_final``)."""

from __future__ import annotations

import math

import pytest

from channels.fields import FieldError
from learners import OptimizerConfig, ThreeDpgConfig
from learners.schedules import actor_lr, critic_lr, discount, paper_actor_lr, paper_critic_lr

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


def test_discount_is_gamma_without_a_final_one() -> None:
    cfg = ThreeDpgConfig(gamma=0.7, gamma_ramp=[10, 20])
    assert {discount(cfg, n) for n in (0, 15, 10**6)} == {0.7}


def test_discount_ramps_linearly_then_holds() -> None:
    cfg = ThreeDpgConfig(gamma=0.7, gamma_final=0.9, gamma_ramp=[100, 200])
    assert discount(cfg, 0) == discount(cfg, 100) == 0.7
    assert discount(cfg, 125) == pytest.approx(0.75)
    assert discount(cfg, 150) == pytest.approx(0.8)
    assert discount(cfg, 200) == discount(cfg, 10**6) == 0.9
    # downward ramps too, and an empty ramp is a switch at its step
    down = ThreeDpgConfig(gamma=0.9, gamma_final=0.5, gamma_ramp=[0, 4])
    assert [discount(down, n) for n in range(6)] == pytest.approx([0.9, 0.8, 0.7, 0.6, 0.5, 0.5])
    switch = ThreeDpgConfig(gamma=0.7, gamma_final=0.9, gamma_ramp=[3, 3])
    assert [discount(switch, n) for n in range(5)] == [0.7, 0.7, 0.7, 0.9, 0.9]


@pytest.mark.parametrize(
    ("ramp", "field"), [([5, 1], "gamma_ramp"), ([1], "gamma_ramp"), ([-1, 3], "gamma_ramp[0]")]
)
def test_bad_ramps_name_the_field(ramp: list[int], field: str) -> None:
    with pytest.raises(FieldError) as err:
        ThreeDpgConfig(gamma_final=0.9, gamma_ramp=ramp)
    assert err.value.path == field
