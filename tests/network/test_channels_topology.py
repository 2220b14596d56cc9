"""Topologies: neighbour lists per graph family, connectivity checks, relay pruning."""

from __future__ import annotations

import math
from dataclasses import dataclass
from itertools import pairwise
from typing import ClassVar

import pytest

from channels.config import topology
from channels.network import relay_sources
from channels.topology import edge_list, neighbours


def nb(**kw) -> tuple[tuple[int, ...], ...]:  # type: ignore[no-untyped-def]
    return neighbours(topology(**kw))


def test_full() -> None:
    assert nb(kind="full", n_agents=4) == ((1, 2, 3), (0, 2, 3), (0, 1, 3), (0, 1, 2))
    assert nb(kind="full", n_agents=1) == ((),)


def test_line() -> None:
    assert nb(kind="line", n_agents=4) == ((1,), (0, 2), (1, 3), (2,))


def test_ring() -> None:
    assert nb(kind="ring", n_agents=5) == ((1, 4), (0, 2), (1, 3), (2, 4), (0, 3))
    assert nb(kind="ring", n_agents=2) == ((1,), (0,))  # no double edge
    assert len(edge_list(topology("ring", n_agents=6))) == 6


def test_star() -> None:
    assert nb(kind="star", n_agents=4) == ((1, 2, 3), (0,), (0,), (0,))


def test_grid_shapes() -> None:
    # 2 x 3, row-major: 0 1 2 / 3 4 5
    assert nb(kind="grid", n_agents=6, rows=2, cols=3) == (
        (1, 3),
        (0, 2, 4),
        (1, 5),
        (0, 4),
        (1, 3, 5),
        (2, 4),
    )
    assert nb(kind="grid", n_agents=6, rows=2) == nb(kind="grid", n_agents=6, cols=3)
    sq = nb(kind="grid", n_agents=9)
    assert sq[4] == (1, 3, 5, 7) and sq[0] == (1, 3) and sq[8] == (5, 7)
    assert sum(map(len, sq)) == 2 * 12  # 3x3 grid: 12 edges


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"n_agents": 5}, r"^rows: 5 agents are not a square grid"),
        ({"n_agents": 6, "rows": 4}, r"^rows: 6 agents do not fill 4 rows"),
        ({"n_agents": 6, "cols": 4}, r"^cols: 6 agents do not fill 4 columns"),
    ],
)
def test_grid_shape_errors(kw: dict[str, int], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        neighbours(topology("grid", **kw))


def test_grid_config_errors() -> None:
    with pytest.raises(ValueError, match=r"^rows: rows\*cols = 6 != n_agents = 5"):
        topology("grid", n_agents=5, rows=2, cols=3)
    with pytest.raises(ValueError, match=r"^cols: must be >= 1"):
        topology("grid", n_agents=5, cols=0)


def test_explicit_edges_are_undirected_and_deduplicated() -> None:
    t = topology("edges", n_agents=4, edges=((1, 0), (0, 1), (2, 1), (3, 2)))
    assert edge_list(t) == [(0, 1), (1, 2), (2, 3)]
    assert neighbours(t) == ((1,), (0, 2), (1, 3), (2,))
    with pytest.raises(ValueError, match=r"^edges\[1\]: node 4 does not exist"):
        topology("edges", n_agents=4, edges=((0, 1), (1, 4)))
    with pytest.raises(ValueError, match=r"^edges\[0\]: self-loop on node 2"):
        topology("edges", n_agents=4, edges=((2, 2),))


def test_disconnected_is_an_error_unless_allowed() -> None:
    cfg = dict(kind="edges", n_agents=4, edges=((0, 1), (2, 3)))
    with pytest.raises(
        ValueError, match=r"^kind: the edges topology is disconnected \(2 parts.*allow_disconnected"
    ):
        neighbours(topology(**cfg))
    assert neighbours(topology(**cfg, allow_disconnected=True)) == ((1,), (0,), (3,), (2,))
    with pytest.raises(ValueError, match="disconnected"):
        nb(kind="edges", n_agents=3, edges=((0, 1),))  # an isolated node


def test_geometric_graph() -> None:
    n = 12
    full = nb(kind="geometric", n_agents=n, radius=math.sqrt(2) + 1e-9)
    assert full == nb(kind="full", n_agents=n)
    lonely = nb(kind="geometric", n_agents=n, radius=1e-9, allow_disconnected=True)
    assert lonely == ((),) * n
    with pytest.raises(ValueError, match="disconnected"):
        nb(kind="geometric", n_agents=n, radius=1e-9)
    # monotone in the radius, symmetric, deterministic in placement_seed
    radii = [0.2, 0.35, 0.6, 1.0]
    graphs = [set(edge_list(topology("geometric", n_agents=n, radius=r))) for r in radii]
    assert all(a <= b for a, b in pairwise(graphs))
    assert graphs[0] != graphs[-1]
    g = nb(kind="geometric", n_agents=n, radius=0.6, allow_disconnected=True)
    assert all(i in g[j] for i in range(n) for j in g[i])
    other = [
        set(edge_list(topology("geometric", n_agents=n, radius=0.35, placement_seed=s)))
        for s in range(4)
    ]
    assert other[0] == set(edge_list(topology("geometric", n_agents=n, radius=0.35)))
    assert len({frozenset(e) for e in other}) > 1


def test_relay_pruning() -> None:
    line = nb(kind="line", n_agents=4)
    assert relay_sources(line, prune=True) == [
        frozenset(),
        frozenset({0, 2}),
        frozenset({1, 3}),
        frozenset(),
    ]
    full = nb(kind="full", n_agents=4)
    assert relay_sources(full, prune=True) == [frozenset()] * 4  # everyone heard the broadcast
    star = nb(kind="star", n_agents=4)
    assert relay_sources(star, prune=True) == [
        frozenset({1, 2, 3}),
        frozenset(),
        frozenset(),
        frozenset(),
    ]
    assert relay_sources(full, prune=False) == [frozenset(a) for a in full]


# ------------------------------------------------------------------ tagged kinds


def test_each_kind_has_only_its_own_fields() -> None:
    from cosim.configload import ConfigError
    from cosim.scenario import scenario_from_dict

    with pytest.raises(ConfigError, match=r"^network\.topology\.rows: unknown key"):
        scenario_from_dict({"network": {"topology": {"kind": "ring", "n_agents": 4, "rows": 2}}})
    with pytest.raises(ConfigError, match=r"^network\.topology\.kind: unknown kind 'torus'"):
        scenario_from_dict({"network": {"topology": {"kind": "torus", "n_agents": 4}}})
    sc = scenario_from_dict({"network": {"topology": {"kind": "grid", "n_agents": 6, "rows": 2}}})
    assert sc.network.topology.kind == "grid" and sc.network.topology.shape() == (2, 3)


def test_a_new_topology_kind_is_one_subclass() -> None:
    """A graph family defined outside the package runs through validation and the network."""
    from channels.config import TopologyConfig
    from cosim.scenario import scenario_from_dict

    @dataclass(frozen=True)
    class _Pairs(TopologyConfig):  # agents linked two by two, then the pairs in a line
        KIND: ClassVar[str] = "test_pairs_in_a_line"

        def edge_pairs(self) -> set[tuple[int, int]]:
            return {(u, u + 1) for u in range(self.n_agents - 1)}

    try:
        data = {"network": {"topology": {"kind": "test_pairs_in_a_line", "n_agents": 5}}}
        sc = scenario_from_dict(data)
        assert neighbours(sc.network.topology) == ((1,), (0, 2), (1, 3), (2, 4), (3,))
        assert sc.network.topology.mean_degree() == pytest.approx(8 / 5)
    finally:
        del TopologyConfig.registry["test_pairs_in_a_line"]


def test_a_topology_kind_defined_twice_is_refused() -> None:
    from channels.config import LineTopology, TopologyConfig

    with pytest.raises(TypeError, match=r"^KIND: 'line' is already registered by"):

        @dataclass(frozen=True)
        class _Mine(TopologyConfig):
            KIND: ClassVar[str] = "line"

    assert TopologyConfig.registry["line"] is LineTopology


FLAT = {  # how versions before the tagged kinds stored every topology
    "n_agents": 4,
    "rows": None,
    "cols": None,
    "radius": 0.35,
    "placement_seed": 0,
    "edges": [],
    "allow_disconnected": False,
}


@pytest.mark.parametrize("kind", ["full", "ring", "grid"])
def test_configs_stored_in_the_flat_form_still_match(kind: str) -> None:
    """Finished runs and checkpoints written before the tagged kinds resume: their stored
    config, with every kind's fields on the topology, is the same scenario."""
    import yaml

    from cosim.scenario import dump_scenario, same_scenario, scenario_from_dict

    sc = scenario_from_dict({"network": {"topology": {"kind": kind, "n_agents": 4}}})
    stored = yaml.safe_load(dump_scenario(sc))
    assert "radius" not in stored["network"]["topology"]  # today's form: own fields only
    stored["network"]["topology"] = {"kind": kind, **FLAT}
    assert same_scenario(yaml.safe_dump(stored), sc)
    stored["network"]["topology"]["n_agents"] = 5
    assert not same_scenario(stored, sc)


def test_a_config_stored_before_a_field_was_added_is_the_same_scenario() -> None:
    """A field added later with a default (here the spread task's coverage scale) is no
    difference to a checkpoint or finished run written without it; another value is."""
    import yaml

    from cosim.scenario import dump_scenario, same_scenario, scenario_from_dict

    sc = scenario_from_dict({"task": {"kind": "spread"}, "learner": {"kind": "random"}})
    stored = yaml.safe_load(dump_scenario(sc))
    del stored["task"]["coverage_scale"], stored["learner"]["replay_capacity"]
    assert same_scenario(stored, sc)
    stored["task"]["coverage_scale"] = 0.5
    assert not same_scenario(stored, sc)
    assert not same_scenario({"task": {"kind": "no_such_task"}}, sc)
