"""One registry rule for every kind: a second definition under a taken key is an error
naming both; the first definition stays."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import pytest

from channels.config import (
    AlternateScheduleConfig,
    BernoulliChannelConfig,
    ChannelConfig,
    ScheduleConfig,
)
from learners.config import LearnerConfig
from learners.random_learner import RandomConfig, RandomLearners


def _message(key: str, first: str) -> str:
    return rf"^KIND: '{key}' is already registered by {first}; .* defines it again$"


def test_a_channel_kind_defined_twice_is_refused() -> None:
    with pytest.raises(
        TypeError, match=_message("bernoulli", r"channels\.config\.BernoulliChannelConfig")
    ):

        @dataclass(frozen=True)
        class _Mine(BernoulliChannelConfig):
            KIND: ClassVar[str] = "bernoulli"

    assert ChannelConfig.registry["bernoulli"] is BernoulliChannelConfig


def test_a_subclass_without_its_own_kind_registers_nothing() -> None:
    before = dict(ChannelConfig.registry)

    @dataclass(frozen=True)
    class _Tuned(BernoulliChannelConfig):
        pass

    assert ChannelConfig.registry == before


def test_a_schedule_kind_defined_twice_is_refused() -> None:
    with pytest.raises(
        TypeError, match=_message("alternate", r"channels\.config\.AlternateScheduleConfig")
    ):

        @dataclass(frozen=True)
        class _Mine(ScheduleConfig):
            KIND: ClassVar[str] = "alternate"

    assert ScheduleConfig.registry["alternate"] is AlternateScheduleConfig


def test_a_learner_kind_defined_twice_is_refused() -> None:
    with pytest.raises(TypeError, match=_message("random", r"learners\.config\.RandomConfig")):

        @dataclass(frozen=True)
        class _Mine(LearnerConfig):
            KIND: ClassVar[str] = "random"

    assert LearnerConfig.registry["random"] is RandomConfig


def test_a_second_learner_class_for_one_config_is_refused() -> None:
    with pytest.raises(TypeError, match=r"^CONFIG: RandomConfig is already registered by "):

        class _Again(RandomLearners):
            CONFIG = RandomConfig
