"""Flooding over multi-hop topologies: reach, duplicate suppression, bounded memory."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest

from channels import Network
from channels.intervals import IntervalSet
from cosim.netrun import build_traffic_network, traffic_sizes
from cosim.scenario import scenario_from_dict

PAPER_TRAFFIC = {"policy_params": 986, "state_dim": 6, "action_dim": 2}


def flood_dict(
    topology: dict[str, Any], steps: int, p: float = 0.5, routing: str = "flooding", **extra: Any
) -> dict[str, Any]:
    return {
        "steps": steps,
        "seed": 21,
        "network": {
            "topology": topology,
            "channel": {"kind": "bernoulli", "p": p, "bits_per_slot": 15000},
            "routing": {"kind": routing},
            "schedule": {"kind": "alternate", "tuples_per_batch": 33},
        },
        "traffic": PAPER_TRAFFIC,
        **extra,
    }


def series(run, kind: str) -> set[tuple[int, int]]:  # type: ignore[no-untyped-def]
    s = run.stat(kind)
    return set(zip(s["receiver"], s["origin"], strict=True))


LINE5 = {"kind": "line", "n_agents": 5}
GRID9 = {"kind": "grid", "n_agents": 9}
RING6 = {"kind": "ring", "n_agents": 6}


# Regression: relay_order "freshest" used to mean "largest version number across origins";
# nearer origins always have newer versions, so far origins were never forwarded (line of
# 5: no policy 0 -> 4 in 6000 steps). That order is now "newest_version" (documented as
# able to starve); "freshest" is the most recent arrival.
@pytest.mark.parametrize(
    ("topology", "order"),
    [
        (LINE5, "fifo"),
        (LINE5, "round_robin"),
        (GRID9, "fifo"),
        (GRID9, "round_robin"),
        (RING6, "freshest"),
        (LINE5, "freshest"),
        (GRID9, "freshest"),
        (LINE5, None),  # the default order
    ],
    ids=lambda x: x["kind"] if isinstance(x, dict) else (x or "default"),
)
def test_flooding_reaches_every_node(run_net, topology: dict[str, Any], order: str | None) -> None:  # type: ignore[no-untyped-def]
    d = flood_dict(topology, 1500)
    if order is not None:
        d["network"]["routing"]["relay_order"] = order
    r = run_net(data=d)
    n = topology["n_agents"]
    pairs = {(i, j) for i in range(n) for j in range(n) if i != j}
    assert series(r, "data") == pairs
    assert series(r, "global") == {(i, -1) for i in range(n)}
    # policies of far origins arrive after several hops (3 fragments, store-and-forward)
    far = r.deliveries[(r.deliveries["kind"] == "policy") & (r.deliveries["receiver"] == n - 1)]
    assert far["hops"].max() >= 2
    assert series(r, "policy") == pairs


def test_without_routing_only_neighbours_are_heard(run_net) -> None:  # type: ignore[no-untyped-def]
    r = run_net(data=flood_dict({"kind": "line", "n_agents": 4}, 800, routing="none"))
    assert series(r, "policy") == {(0, 1), (1, 0), (1, 2), (2, 1), (2, 3), (3, 2)}
    assert (r.deliveries["hops"] == 1).all()
    assert r.stat("global").empty  # no agent ever holds a global tuple
    assert r.net.availability(r.steps) == [0.0] * 4


def test_duplicates_are_suppressed() -> None:
    """On a grid the same item reaches a node over several paths: the repeats are recorded
    with new=False and never complete a policy version or a global tuple twice."""
    sc = scenario_from_dict(flood_dict({"kind": "grid", "n_agents": 9}, 1500, p=0.4))
    exposed: list[tuple[int, int, int]] = []
    completed: dict[int, IntervalSet] = {}
    overlaps = 0

    def on_policy(receiver: int, origin: int, v: int, payload: object, step: int) -> None:
        exposed.append((receiver, origin, v))

    def on_tuples(receiver: int, runs: list[tuple[int, int]], step: int) -> None:
        nonlocal overlaps
        have = completed.setdefault(receiver, IntervalSet())
        for a, b in runs:
            if have.add(a, b) != [(a, b)]:
                overlaps += 1

    net = Network(
        sc.network,
        traffic_sizes(sc, sc.traffic),
        rng=np.random.default_rng(5),
        end_slot=sc.slots,
        on_policy=on_policy,
        on_tuples=on_tuples,
    )
    net.run_slots(sc.slots)
    rows = net.deliveries.array()
    new = rows[:, -1].astype(bool)
    assert (~new).sum() > 100, "flooding on a grid must produce duplicates"
    assert len(exposed) > 100
    assert len(exposed) == len(set(exposed)), "a version completed twice"
    for (rcv, org), vs in _group(exposed).items():
        assert vs == sorted(vs), f"older version exposed after a newer one at {rcv} from {org}"
    assert overlaps == 0, "a global tuple completed twice"
    for i, node in enumerate(net.nodes):
        assert node.n_complete == len(completed.get(i, IntervalSet()))
    # the AoI log: one policy record per exposure, refs increasing in each series
    pol = [(r, o, ref) for step, r, o, kind, ref in net.aoi.array().tolist() if kind == 0]
    assert sorted(pol) == sorted(exposed)
    # a policy fragment is news to a receiver at most once
    kind, recv, origin, seq, frag = rows[:, 4], rows[:, 1], rows[:, 2], rows[:, 5], rows[:, 6]
    keys = {
        (int(a), int(b), int(c), int(d))
        for a, b, c, d, k, nw in zip(recv, origin, seq, frag, kind, new, strict=True)
        if k == 0 and nw
    }
    assert len(keys) == int(((kind == 0) & new).sum())


def _group(items: list[tuple[int, int, int]]) -> dict[tuple[int, int], list[int]]:
    out: dict[tuple[int, int], list[int]] = {}
    for r, o, v in items:
        out.setdefault((r, o), []).append(v)
    return out


def footprint(net: Network) -> int:
    total = len(net.pending) + len(net.due) + len(net._attempts)
    for node in net.nodes:
        total += len(node.replay.fifo) + len(node.replay._heap)
        total += sum(s.n_runs() for s in node.relay_data.values()) + len(node.relay_data)
        total += sum(s.n_runs() for s in node.data_have) + node.own_queue.n_runs()
        total += len(node.pol_partial) + len(node.relay_pol) + len(node.retx)
    return total


def test_memory_stays_bounded_on_a_long_run() -> None:
    window, steps = 300, 15000
    sc = scenario_from_dict(
        {
            **flood_dict({"kind": "line", "n_agents": 4}, steps),
            "aoi": {"replay_window": window},
        }
    )
    sc = dataclasses.replace(sc, network=dataclasses.replace(sc.network, engine="simpy"))
    net = build_traffic_network(sc)
    net.run_slots(3000)
    early = footprint(net)
    net.run_slots(steps)
    late = footprint(net)
    assert late <= 1.5 * early + 100, (early, late)  # no growth with the length of the run
    n = sc.n_agents
    horizon = sc.network.schedule.tuple_queue
    for node in net.nodes:
        assert node.replay.size <= window
        assert len(node.pol_partial) <= n - 1 and len(node.relay_pol) <= n - 1
        assert len(node.own_queue) <= horizon
        assert all(s.n_runs() <= 65 for s in node.data_have)
        for pending in node.relay_data.values():
            assert pending.min() >= steps - 1 - sc.network.routing.relay_max_age - 1
    assert not net.pending and not net.due


def test_record_deliveries_off_keeps_the_ages() -> None:
    d = flood_dict({"kind": "line", "n_agents": 3}, 1000)
    on = build_traffic_network(scenario_from_dict(d))
    on.run_slots(1000)
    d["network"]["record_deliveries"] = False
    off = build_traffic_network(scenario_from_dict(d))
    off.run_slots(1000)
    assert len(on.deliveries) > 0 and len(off.deliveries) == 0
    assert np.array_equal(off.aoi.array(), on.aoi.array())
