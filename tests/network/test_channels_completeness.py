"""Complete global tuples with more than two agents, against an oracle built from the
delivery log: a node holds step m of origin j once a tuple run covering m reached it while
m was within its horizon, and step m is complete once it holds m from every peer."""

from __future__ import annotations

import json
from dataclasses import replace
from typing import Any

import numpy as np
import pytest
import simpy

import channels.node
from channels.network import PHASES, Network
from channels.packets import DATA
from channels.state import load_network_state, network_state
from cosim.netrun import traffic_sizes
from cosim.scenario import Scenario, scenario_from_dict

# tuple_queue 6 and relay_max_age 4 give a horizon of 8 steps (+ delay), so the ring of
# arrival counts wraps dozens of times in a run
SMALL = {"tuple_queue": 6}


def scenario(topology: dict[str, Any], steps: int, p: float = 0.45, **network: Any) -> Scenario:
    return scenario_from_dict(
        {
            "name": "complete",
            "seed": 4,
            "steps": steps,
            "network": {
                "topology": topology,
                "channel": {"kind": "bernoulli", "p": p, "bits_per_slot": 15000},
                "routing": {"kind": "flooding", "relay_max_age": 4},
                "schedule": {"kind": "alternate", "tuples_per_batch": 5, **SMALL},
                **network,
            },
            "traffic": {"policy_params": 50, "state_dim": 6, "action_dim": 2},
        }
    )


def build(
    sc: Scenario, completed: list[tuple[int, int, int]] | None = None, start_slot: int = 0
) -> Network:
    """The scenario's network; ``completed`` collects (receiver, step completed, tuple step)."""

    def on_tuples(receiver: int, runs: list[tuple[int, int]], step: int) -> None:
        assert completed is not None
        for a, b in runs:
            completed.extend((receiver, step, m) for m in range(a, b))

    return Network(
        sc.network,
        traffic_sizes(sc, sc.traffic),
        rng=np.random.default_rng(7),
        env=simpy.Environment(initial_time=PHASES * start_slot),
        end_slot=sc.slots,
        on_tuples=on_tuples if completed is not None else None,
    )


def oracle(net: Network, k: int) -> set[tuple[int, int, int]]:
    """(receiver, step completed, tuple step) from the delivery log alone."""
    cols = net.deliveries.columns()
    n = net.n
    horizon = net.nodes[0].horizon
    held: list[list[set[int]]] = [[set() for _ in range(n)] for _ in range(n)]
    out = set()
    order = np.argsort(cols["slot"], kind="stable")
    for r_ in order:
        if cols["kind"][r_] != DATA:
            continue
        rcv, org = int(cols["receiver"][r_]), int(cols["origin"][r_])
        if rcv == org:
            continue
        step = int(cols["slot"][r_]) // k
        a, c = int(cols["seq"][r_]), int(cols["count"][r_])
        for m in range(max(a, step - horizon), a + c):
            if m in held[rcv][org]:
                continue
            held[rcv][org].add(m)
            if all(m in held[rcv][j] for j in range(n) if j != rcv):
                out.add((rcv, step, m))
    return out


CASES = {
    "full3": ({"kind": "full", "n_agents": 3}, {}),
    "full5": ({"kind": "full", "n_agents": 5}, {}),
    "ring6": ({"kind": "ring", "n_agents": 6}, {}),
    "grid3x3-delay": ({"kind": "grid", "n_agents": 9}, {"delay_slots": 3, "p": 0.9}),
    "line4-2slots": ({"kind": "line", "n_agents": 4}, {"slots_per_step": 2}),
}


@pytest.mark.parametrize("counts", ["bytes", "ints"])
@pytest.mark.parametrize("name", sorted(CASES))
def test_completed_tuples_match_the_delivery_log(
    name: str, counts: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    if counts == "ints":  # the counts of networks of more than 256 agents
        monkeypatch.setattr(channels.node, "_BYTE_COUNTS_MAX", 2)
    topology, extra = CASES[name]
    sc = scenario(topology, 400, **extra)
    completed: list[tuple[int, int, int]] = []
    net = build(sc, completed)
    assert isinstance(net.nodes[0].peer_count, bytearray) == (counts == "bytes")
    net.run_slots(sc.slots)
    assert len(completed) == len(set(completed)), "a global tuple completed twice"
    want = oracle(net, sc.network.slots_per_step)
    assert len(want) > 100, "the case must complete many tuples"
    assert set(completed) == want
    for i, node in enumerate(net.nodes):
        assert node.n_complete == sum(1 for r, _, _ in completed if r == i)


def test_arrival_counts_survive_a_checkpoint() -> None:
    """Counts are rebuilt from the received tuples when a state is loaded."""
    sc = scenario({"kind": "ring", "n_agents": 5}, 500)
    done_whole: list[tuple[int, int, int]] = []
    whole = build(sc, done_whole)
    whole.run_slots(sc.slots)
    half = sc.slots // 2 + 1
    first = build(sc)
    first.run_slots(half)
    state, arrays = network_state(first)
    done_resumed: list[tuple[int, int, int]] = []
    resumed = build(sc, done_resumed, start_slot=half)
    load_network_state(resumed, json.loads(json.dumps(state)), arrays)
    resumed.run_slots(sc.slots)
    assert [n.n_complete for n in resumed.nodes] == [n.n_complete for n in whole.nodes]
    assert done_resumed == [c for c in done_whole if c[1] >= half // sc.network.slots_per_step]
    assert np.array_equal(resumed.aoi.array(), whole.aoi.array())


def test_a_horizon_longer_than_the_run_is_cut_to_the_run() -> None:
    """Queues and relay ages far beyond the run behave as unbounded and cost nothing."""

    def run(age: int) -> Network:
        sc = scenario({"kind": "ring", "n_agents": 5}, 200)
        net_cfg = sc.network
        sc = replace(
            sc,
            network=replace(
                net_cfg,
                schedule=replace(net_cfg.schedule, tuple_queue=age),
                routing=replace(net_cfg.routing, relay_max_age=age),
            ),
        )
        net = build(sc)
        net.run_slots(sc.slots)
        return net

    huge, long = run(10**9), run(1000)
    assert all(len(node.peer_count) <= 200 + 4 + 64 for node in huge.nodes)  # steps + slack
    assert np.array_equal(huge.aoi.array(), long.aoi.array())
    assert np.array_equal(huge.deliveries.array(), long.deliveries.array())
