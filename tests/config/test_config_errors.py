"""Scenario validation: every user mistake is a ConfigError naming the dotted field."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import pytest

from channels.config import AlohaChannelConfig, BernoulliChannelConfig, ErasureChannelConfig
from cosim.configload import ConfigError
from cosim.netrun import build_traffic_network
from cosim.scenario import dump_scenario, load_scenario, scenario_from_dict, scenario_to_dict


def net(**network: Any) -> dict[str, Any]:
    return {"steps": 10, "network": network, "traffic": {}}


CASES = [
    # unknown keys, at every level
    ({"stpes": 10}, "stpes", "unknown key"),
    (net(chanel={}), "network.chanel", "unknown key"),
    (net(channel={"kind": "bernoulli", "q": 0.5}), "network.channel.q", "unknown key"),
    (net(topology={"kind": "line", "n_agnets": 3}), "network.topology.n_agnets", "unknown key"),
    (net(channel={"kind": "wifi"}), "network.channel.kind", "unknown kind 'wifi'"),
    (
        net(schedule={"kind": "share", "tuples_per_batch": 3}),
        "network.schedule.tuples_per_batch",
        "unknown key",
    ),
    # wrong types
    ({"steps": "many"}, "steps", "must be an integer"),
    ({"steps": 1.5}, "steps", "must be an integer"),
    (net(channel={"kind": "bernoulli", "p": "abc"}), "network.channel.p", "must be a number"),
    (net(channel={"kind": "bernoulli", "p": True}), "network.channel.p", "must be a number"),
    (
        net(channel={"kind": "aloha", "full_duplex": "yes"}),
        "network.channel.full_duplex",
        "must be true or false",
    ),
    (
        net(topology={"kind": "edges", "n_agents": 3, "edges": 5}),
        "network.topology.edges",
        "must be a list",
    ),
    (
        net(topology={"kind": "edges", "n_agents": 3, "edges": [[0]]}),
        "network.topology.edges[0]",
        "must have 2 items",
    ),
    (net(topology={"n_agents": "3"}), "network.topology.n_agents", "must be an integer"),
    (net(routing="flooding"), "network.routing", "must be a mapping"),
    (net(channel={"kind": "bernoulli", "p": None}), "network.channel.p", "null"),
    # bounds and choices
    (net(channel={"kind": "bernoulli", "p": 2}), "network.channel.p", "must be <= 1.0"),
    (net(channel={"kind": "bernoulli", "p": -0.1}), "network.channel.p", "must be >= 0.0"),
    (net(channel={"kind": "bernoulli", "p": float("nan")}), "network.channel.p", "NaN"),
    (net(channel={"kind": "erasure", "q": 1.5}), "network.channel.q", "must be <= 1.0"),
    (net(channel={"kind": "aloha", "p": "2e0"}), "network.channel.p", "must be <= 1.0"),
    (net(channel={"kind": "gilbert_elliott", "loss_bad": 3}), "network.channel.loss_bad", "<= 1.0"),
    (
        net(channel={"kind": "gilbert_elliott", "p_good_to_bad": 0, "p_bad_to_good": 0}),
        "network.channel.p_bad_to_good",
        "never moves",
    ),
    (
        net(channel={"kind": "bernoulli", "bits_per_slot": 0}),
        "network.channel.bits_per_slot",
        "must be > 0",
    ),
    (
        net(channel={"kind": "bernoulli", "bits_per_slot": 64}),
        "network.channel.bits_per_slot",
        "header",
    ),
    (
        net(channel={"kind": "bernoulli", "bits_per_slot": 100}, encoding={"header_bits": 128}),
        "network.channel.bits_per_slot",
        "header of 128 bits",
    ),
    (net(topology={"n_agents": 0}), "network.topology.n_agents", "must be >= 1"),
    (net(routing={"relay_order": "random"}), "network.routing.relay_order", "must be one of"),
    (net(encoding={"value": "float64"}), "network.encoding.value", "must be one of"),
    (net(slots_per_step=0), "network.slots_per_step", "must be >= 1"),
    (net(delay_slots=-1), "network.delay_slots", "must be >= 0"),
    # cross-field rules
    (
        net(topology={"kind": "edges", "n_agents": 3, "edges": [[0, 5]]}),
        "network.topology.edges[0]",
        "node 5 does not exist",
    ),
    (
        net(topology={"kind": "edges", "n_agents": 3, "edges": [[0, 1], [1, 1]]}),
        "network.topology.edges[1]",
        "self-loop",
    ),
    (
        net(topology={"kind": "grid", "n_agents": 6, "rows": 4, "cols": 2}),
        "network.topology.rows",
        "rows*cols",
    ),
    (net(outages=[{"start": 5, "end": 3, "node": 0}]), "network.outages[0].end", "must be > start"),
    (net(outages=[{"start": 1, "end": 3}]), "network.outages[0].node", "exactly one"),
    (
        net(outages=[{"start": 1, "end": 3, "node": 0, "link": [0, 1]}]),
        "network.outages[0].node",
        "exactly one",
    ),
    (net(outages=[{"end": 3, "node": 0}]), "network.outages[0].start", "is required"),
    (
        net(outages=[{"start": 1, "end": 3, "node": 9}]),
        "network.outages[0]",
        "node 9 does not exist",
    ),
    ({"traffic": {"sources": [0, 2]}}, "traffic.sources[1]", "agent 2 does not exist"),
    ({"steps": 0}, "steps", "must be >= 1"),
    ({"seed": -1}, "seed", "must be >= 0"),
]


@pytest.mark.parametrize(
    ("data", "path", "problem"), CASES, ids=[c[1] + ":" + c[2][:20] for c in CASES]
)
def test_config_error_names_the_dotted_field(data: dict[str, Any], path: str, problem: str) -> None:
    with pytest.raises(ConfigError) as info:
        scenario_from_dict(data)
    err = info.value
    assert str(err).startswith(path + ": "), str(err)
    assert err.path == path
    assert problem in err.problem
    assert "\n" not in str(err)
    assert isinstance(err, ValueError)


OPTIONAL_CASES = [
    ({"traffic": {"policy_param": 3}}, "traffic.policy_param", "unknown key"),
    ({"traffic": {"policy_params": -1}}, "traffic.policy_params", "must be >= 0"),
    ({"traffic": {"state_dim": "x"}}, "traffic.state_dim", "must be an integer"),
    ({"traffic": {"sources": ["a"]}}, "traffic.sources[0]", "must be an integer"),
]


@pytest.mark.parametrize(
    ("data", "path", "problem"), OPTIONAL_CASES, ids=[c[1] for c in OPTIONAL_CASES]
)
def test_config_error_inside_an_optional_section(
    data: dict[str, Any], path: str, problem: str
) -> None:
    test_config_error_names_the_dotted_field(data, path, problem)


def test_config_error_inside_an_optional_section_is_still_a_config_error() -> None:
    for data, _path, problem in OPTIONAL_CASES:
        with pytest.raises(ConfigError, match=r"^traffic[.:\[]") as info:
            scenario_from_dict(data)
        assert problem in info.value.problem


def test_not_a_mapping() -> None:
    with pytest.raises(ConfigError, match=r"^<root>: a scenario must be a mapping"):
        scenario_from_dict([1, 2])  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("text", "value"),
    [
        ("1e-3", 1e-3),
        ("2.5E-2", 0.025),
        (".5", 0.5),
        ("e^-4", math.exp(-4)),
        ("e^(-2)", math.exp(-2)),
        ("e^-1", math.exp(-1)),
        (" e^-3 ", math.exp(-3)),
    ],
)
def test_float_text_is_accepted(text: str, value: float) -> None:
    sc = scenario_from_dict(net(channel={"kind": "bernoulli", "p": text}))
    assert isinstance(sc.network.channel, BernoulliChannelConfig)
    assert sc.network.channel.p == pytest.approx(value, rel=1e-12)
    assert isinstance(sc.network.channel.p, float)


def test_yaml_leaves_1e_minus_3_a_string_and_the_loader_accepts_it(tmp_path: Path) -> None:
    import yaml

    assert yaml.safe_load("p: 1e-3") == {"p": "1e-3"}  # PyYAML (YAML 1.1): a string
    f = tmp_path / "s.yaml"
    f.write_text("steps: 10\nnetwork:\n  channel: {kind: erasure, q: 1e-3}\ntraffic: {}\n")
    sc = load_scenario(f)
    assert isinstance(sc.network.channel, ErasureChannelConfig)
    assert sc.network.channel.q == 1e-3
    sc2 = load_scenario(f, ["network.channel.q=e^-4", "steps=20"])
    assert sc2.network.channel.q == pytest.approx(math.exp(-4)) and sc2.steps == 20


def test_e_power_still_checked_against_bounds() -> None:
    with pytest.raises(ConfigError, match=r"^network\.channel\.p: must be <= 1\.0"):
        scenario_from_dict(net(channel={"kind": "aloha", "p": "e^2"}))


def test_resolved_config_round_trips() -> None:
    import yaml

    sc = scenario_from_dict(
        net(
            channel={"kind": "aloha", "p": "e^-2", "full_duplex": True},
            topology={"kind": "edges", "n_agents": 3, "edges": [[0, 1], [1, 2]]},
            outages=[{"link": [0, 1], "start": 1, "end": 4}],
        )
    )
    assert isinstance(sc.network.channel, AlohaChannelConfig)
    again = scenario_from_dict(yaml.safe_load(dump_scenario(sc)))
    assert again == sc
    assert scenario_to_dict(sc)["network"]["channel"]["kind"] == "aloha"


def test_bits_that_cannot_carry_a_tuple_fail_at_validation() -> None:
    with pytest.raises(
        ConfigError,
        match=r"^network\.channel\.bits_per_slot: 100 bits cannot carry one 448-bit tuple",
    ):
        scenario_from_dict(net(channel={"kind": "bernoulli", "bits_per_slot": 100}))


DISCONNECTED = net(topology={"kind": "edges", "n_agents": 4, "edges": [[0, 1], [2, 3]]})
NOT_SQUARE = net(topology={"kind": "grid", "n_agents": 5})


def test_disconnected_topology_is_rejected_before_running() -> None:
    with pytest.raises(ConfigError, match=r"disconnected.*allow_disconnected"):
        build_traffic_network(scenario_from_dict(DISCONNECTED))
    ok = {
        **DISCONNECTED,
        "network": {
            "topology": {**DISCONNECTED["network"]["topology"], "allow_disconnected": True}
        },
    }
    build_traffic_network(scenario_from_dict(ok))


@pytest.mark.parametrize(
    ("data", "path"),
    [(DISCONNECTED, "network.topology.kind"), (NOT_SQUARE, "network.topology.rows")],
)
def test_topology_errors_name_the_topology_field(data: dict[str, Any], path: str) -> None:
    with pytest.raises(ConfigError) as info:
        build_traffic_network(scenario_from_dict(data))
    assert str(info.value).startswith(path + ": ")


def test_disconnected_topology_is_rejected_at_validation() -> None:
    with pytest.raises(ConfigError, match=r"^network\.topology\.kind: .*disconnected"):
        scenario_from_dict(DISCONNECTED)


@pytest.mark.parametrize(
    ("override", "path", "problem"),
    [
        ({"traffic": {"policy_params": 10**20}}, "traffic.policy_params", "must fit in 64 bits"),
        ({"seed": -(2**64)}, "seed", "must fit in 64 bits"),
        (
            {"network": {"channel": {"kind": "bernoulli", "p": 1e400}}},
            "network.channel.p",
            "finite",
        ),
        (
            {"network": {"channel": {"kind": "bernoulli", "p": "1e400"}}},
            "network.channel.p",
            "finite",
        ),
        (
            {"network": {"channel": {"kind": "bernoulli", "p": "e^100000"}}},
            "network.channel.p",
            "finite",
        ),
    ],
)
def test_numbers_out_of_machine_range(override: dict[str, Any], path: str, problem: str) -> None:
    with pytest.raises(ConfigError) as exc:
        scenario_from_dict(override)
    assert exc.value.path == path and problem in exc.value.problem, str(exc.value)


@pytest.mark.parametrize(
    ("content", "problem"),
    [
        (bytes(range(128, 256)), "is not UTF-8 text (byte 0 is 0x80)"),
        (b"name: x\nseed: \x00\n", "not valid YAML"),
        (b"\xef\xbb\xbfname: [", "not valid YAML"),
    ],
)
def test_unreadable_files_are_one_line(tmp_path: Path, content: bytes, problem: str) -> None:
    from cosim.scenario import load_scenario

    f = tmp_path / "bad.yaml"
    f.write_bytes(content)
    with pytest.raises(ConfigError) as exc:
        load_scenario(f)
    assert problem in str(exc.value) and "\n" not in str(exc.value)
