"""Config classes: defaults, metadata conventions, validation and the kind registry."""

from __future__ import annotations

import dataclasses
import math

import pytest

from learners import (
    DdpgConfig,
    ExplorationConfig,
    LearnerConfig,
    MaddpgConfig,
    NetConfig,
    OptimizerConfig,
    RandomConfig,
    ScriptedConfig,
    ThreeDpgConfig,
    build_learners,
)


def _all_config_classes() -> list[type]:
    return [NetConfig, OptimizerConfig, ExplorationConfig, *LearnerConfig.registry.values()]


def test_registry_keys_are_the_lower_case_kinds() -> None:
    assert LearnerConfig.registry == {
        "3dpg": ThreeDpgConfig,
        "maddpg": MaddpgConfig,
        "ddpg": DdpgConfig,
        "random": RandomConfig,
        "scripted": ScriptedConfig,
    }
    for kind, cls in LearnerConfig.registry.items():
        assert kind == cls.KIND


def test_duplicate_kind_is_rejected() -> None:
    with pytest.raises(TypeError, match="KIND: '3dpg' is already registered by"):

        @dataclasses.dataclass(frozen=True)
        class Other(LearnerConfig):
            KIND = "3dpg"


@pytest.mark.parametrize("cls", _all_config_classes())
def test_every_field_has_a_doc_and_a_default(cls: type) -> None:
    cfg = cls()
    for f in dataclasses.fields(cls):
        assert isinstance(f.metadata.get("doc"), str) and f.metadata["doc"], f.name
        assert set(f.metadata) <= {"doc", "ge", "gt", "le", "lt", "choices"}, f.name
        value = getattr(cfg, f.name)
        if "choices" in f.metadata:
            assert value in f.metadata["choices"]
        if dataclasses.is_dataclass(value):
            assert type(value) in _all_config_classes()


def test_paper_defaults() -> None:
    cfg = ThreeDpgConfig()
    assert cfg.actor.hidden == (64, 8) and cfg.actor.activation == "gelu"
    assert cfg.actor.out_init == 0.01
    assert cfg.critic.hidden == (1024, 64)
    assert (cfg.gamma, cfg.tau, cfg.replay_capacity, cfg.batch_size) == (0.9, 0.01, 20000, 128)
    assert cfg.learning_starts == 10 * cfg.batch_size
    assert cfg.optimizer.name == "adam" and cfg.optimizer.schedule == "paper"
    assert cfg.optimizer.actor_lr == cfg.optimizer.critic_lr == math.exp(-6)
    ex = cfg.exploration
    assert (ex.kind, ex.theta, ex.mu, ex.sigma, ex.dt) == ("ou", 0.1, 0.0, 0.25, 0.01)
    assert cfg.device == "cpu"


def test_configs_are_frozen() -> None:
    cfg = ThreeDpgConfig()
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.gamma = 0.5  # type: ignore[misc]


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"gamma": 1.5}, "gamma"),
        ({"tau": -0.1}, "tau"),
        ({"batch_size": 0}, "batch_size"),
        ({"device": "tpu"}, "device"),
        ({"batch_size": 256, "learning_starts": 128}, "learning_starts"),
        ({"replay_capacity": 100, "batch_size": 128}, "batch_size"),
        ({"replay_capacity": 1000}, "learning_starts"),
        ({"critic_state_columns": (1, 1)}, "critic_state_columns"),
        ({"critic_state_columns": (-1,)}, "critic_state_columns"),
        ({"gamma": "0.9"}, "gamma"),
        ({"batch_size": 12.0}, "batch_size"),
        ({"batch_size": True}, "batch_size"),
    ],
)
def test_invalid_values_name_the_field(kwargs: dict, field: str) -> None:
    with pytest.raises(ValueError, match=rf"^{field}(\[\d+\])?: "):
        ThreeDpgConfig(**kwargs)


@pytest.mark.parametrize(
    ("cls", "kwargs", "field"),
    [
        (NetConfig, {"hidden": (64, 0)}, "hidden"),
        (NetConfig, {"activation": "swish"}, "activation"),
        (NetConfig, {"hidden": (6.0,)}, "hidden"),
        (OptimizerConfig, {"name": "rmsprop"}, "name"),
        (OptimizerConfig, {"beta2": 1.0}, "beta2"),
        (OptimizerConfig, {"actor_lr": 0.0}, "actor_lr"),
        (ExplorationConfig, {"kind": "uniform"}, "kind"),
        (ExplorationConfig, {"sigma": 0.1, "sigma_min": 0.2}, "sigma_min"),
        (ExplorationConfig, {"decay": 1.5}, "decay"),
        (ExplorationConfig, {"theta": 300.0}, "theta"),
        (DdpgConfig, {"critic_state_columns": (0, 1)}, "critic_state_columns"),
    ],
)
def test_invalid_sub_configs_name_the_field(cls: type, kwargs: dict, field: str) -> None:
    with pytest.raises(ValueError, match=rf"^{field}(\[\d+\])?: "):
        cls(**kwargs)


def test_light_normalisation() -> None:
    cfg = ThreeDpgConfig(gamma=1, actor={"hidden": [16, 4]}, critic_state_columns=[2, 3])
    assert isinstance(cfg.gamma, float) and cfg.gamma == 1.0
    assert cfg.actor == NetConfig(hidden=(16, 4))
    assert cfg.critic_state_columns == (2, 3)


def test_build_learners_dispatches_on_the_config_class() -> None:
    for kind, cls in LearnerConfig.registry.items():
        learners = build_learners(cls(), [3, 3], [1, 1], seed=0)
        assert learners.CONFIG is cls and kind == learners.CONFIG.KIND
        assert learners.n_agents == 2


def test_cuda_requested_without_cuda_is_a_clear_error() -> None:
    import torch

    if torch.cuda.is_available():
        pytest.skip("a CUDA device is present")
    with pytest.raises(ValueError, match=r"^device: "):
        build_learners(ThreeDpgConfig(device="cuda"), [3, 3], [1, 1], seed=0)


def test_critic_state_columns_are_checked_against_the_state_size() -> None:
    with pytest.raises(ValueError, match=r"^critic_state_columns: "):
        build_learners(ThreeDpgConfig(critic_state_columns=(0, 6)), [3, 3], [1, 1], seed=0)
