"""The one config kit (``channels.fields``): every config family uses it, built in code or
from YAML, and errors carry their field as data."""

from __future__ import annotations

from dataclasses import dataclass, field

import pytest

from channels.config import BernoulliChannelConfig, GridTopology, NetworkConfig, TopologyConfig
from channels.fields import ConfigBase, ConfigError, FieldError, check_bounds, meta, param, register
from cosim.configload import build
from cosim.scenario import scenario_from_dict
from cosim.tasks.base import TaskConfig
from cosim.tasks.spread import SpreadConfig
from learners.config import ActorCriticConfig, LearnerConfig, NetConfig


@dataclass(frozen=True)
class _Probe(ConfigBase):
    count: int = param(1, doc="a count", ge=1)
    rate: float = param(0.5, doc="a rate", gt=0.0, le=1.0)
    widths: tuple[int, ...] = param((4, 4), doc="widths", gt=0)
    mode: str = param("a", doc="a mode", choices=("a", "b"))
    net: NetConfig = field(default_factory=NetConfig, metadata=meta("a nested config"))

    def _check(self) -> None:
        if self.count > 3 and self.mode == "b":
            raise FieldError("mode", "b allows at most 3")


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"count": 0}, "count: must be >= 1, got 0"),
        ({"count": 2.5}, "count: must be an integer, got 2.5"),
        ({"count": True}, "count: must be an integer, got True"),
        ({"rate": 0.0}, "rate: must be > 0.0, got 0.0"),
        ({"rate": float("nan")}, "rate: must be a finite number, got nan"),
        ({"widths": (4, 0)}, "widths[1]: must be > 0, got 0"),
        ({"widths": (4, "x")}, "widths[1]: must be an integer, got 'x'"),
        ({"mode": "c"}, "mode: must be one of a, b, got 'c'"),
        ({"count": 4, "mode": "b"}, "mode: b allows at most 3"),
        ({"net": {"hidden": (8, -1)}}, "net.hidden[1]: must be > 0, got -1"),
        ({"net": 3}, "net: must be a NetConfig, got 3"),
    ],
)
def test_code_built_configs_are_checked_with_the_field_named(kwargs: dict, message: str) -> None:
    with pytest.raises(FieldError) as info:
        _Probe(**kwargs)
    assert str(info.value) == message
    field, _, problem = message.partition(": ")
    assert (info.value.path, info.value.problem) == (field, problem)


def test_values_are_normalised_on_construction() -> None:
    p = _Probe(rate=1, widths=[2, 3], net={"hidden": [5]})  # type: ignore[arg-type]
    assert isinstance(p.rate, float) and p.widths == (2, 3) and p.net.hidden == (5,)


def test_every_config_family_shares_the_kit() -> None:
    for family in (TopologyConfig, BernoulliChannelConfig, NetworkConfig, TaskConfig, NetConfig):
        assert issubclass(family, ConfigBase)
    with pytest.raises(FieldError, match=r"^p: must be <= 1.0, got 1.5$"):
        BernoulliChannelConfig(p=1.5)  # built in code, not through the loader
    with pytest.raises(FieldError, match=r"^rows: 6 agents do not fill 4 rows$"):
        GridTopology(n_agents=6, rows=4)
    with pytest.raises(FieldError, match=r"^batch_size: must be <= replay_capacity"):
        ActorCriticConfig(batch_size=64, replay_capacity=32, learning_starts=32)


def test_the_loader_prefixes_a_configs_own_field_error_with_its_path() -> None:
    with pytest.raises(ConfigError) as info:
        build(NetworkConfig, {"topology": {"kind": "grid", "n_agents": 6, "rows": 4}}, "network")
    assert not isinstance(info.value, FieldError)
    assert (info.value.path, info.value.problem) == (
        "network.topology.rows",
        "6 agents do not fill 4 rows",
    )
    with pytest.raises(ConfigError, match=r"^task\.observation: needs at least one component$"):
        scenario_from_dict({"task": {"kind": "spread", "observation": []}})
    with pytest.raises(ConfigError, match=r"^learner\.exploration\.sigma_min: must be <= sigma"):
        scenario_from_dict(
            {
                "task": {"kind": "spread"},
                "learner": {"kind": "3dpg", "exploration": {"sigma": 0.1, "sigma_min": 0.2}},
            }
        )


def test_bounds_on_sequences_name_the_element() -> None:
    with pytest.raises(FieldError, match=r"^xs\[2\]: must be one of a, b, got 'z'$"):
        check_bounds(("a", "b", "z"), {"choices": ("a", "b")}, "xs")
    check_bounds(("a", "b"), {"choices": ("a", "b")}, "xs")


def test_one_registry_rule_for_every_family() -> None:
    reg: dict[str, type] = {}

    class A:
        pass

    class B:
        pass

    register(reg, "k", A)
    register(reg, "k", A)  # the same definition again (a module reloaded) is fine
    with pytest.raises(TypeError, match=r"^KIND: 'k' is already registered by .*A; .*B defines"):
        register(reg, "k", B)
    for family in (TaskConfig, LearnerConfig, TopologyConfig):
        taken = next(iter(family.registry))
        with pytest.raises(TypeError, match="is already registered by"):
            type(f"Again_{family.__name__}", (family,), {"KIND": taken, "__module__": __name__})
    assert SpreadConfig is TaskConfig.registry["spread"]


def test_errors_cross_process_boundaries_intact() -> None:
    import pickle

    from cosim.checkpoints import DamagedCheckpoint

    for err in (
        ConfigError("a.b", "bad"),
        FieldError("x", "y"),
        DamagedCheckpoint("--resume", "z"),
    ):
        back = pickle.loads(pickle.dumps(err))
        assert type(back) is type(err) and (back.path, back.problem) == (err.path, err.problem)


def test_nested_configs_given_as_dicts_take_their_kind() -> None:
    net = NetworkConfig(topology={"kind": "ring", "n_agents": 3}, channel={"p": 0.5})  # type: ignore[arg-type]
    assert net.topology.kind == "ring" and isinstance(net.channel, BernoulliChannelConfig)
    with pytest.raises(FieldError, match=r"^topology\.kind: unknown kind 'moebius'"):
        NetworkConfig(topology={"kind": "moebius"})  # type: ignore[arg-type]
    with pytest.raises(FieldError, match=r"^topology: .*unexpected keyword argument 'rows'"):
        NetworkConfig(topology={"kind": "ring", "n_agents": 3, "rows": 2})  # type: ignore[arg-type]
    with pytest.raises(FieldError, match=r"^topology: must not be None$"):
        NetworkConfig(topology=None)  # type: ignore[arg-type]


def test_unknown_metadata_is_a_definition_error() -> None:
    with pytest.raises(TypeError, match="unknown field metadata keys"):
        param(1, doc="x", minimum=0)
