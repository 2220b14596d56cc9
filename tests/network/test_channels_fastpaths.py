"""The network's fast paths against the general ones, and the invariants they rely on.

* ``Network`` delivers straight from the transmissions when every neighbour hears every
  packet (``_broadcast_flusher``) and draws Bernoulli gaps without a call per node; a
  channel that overrides ``hear`` and ``gap`` with the very same behaviour takes the
  general path, and everything (deliveries, ages, counters, the whole checkpoint state)
  must come out the same.
* Nodes keep their relay tables in order of last arrival (``freshest`` reads the last
  key) and a lower bound of the newest waiting steps (``relay_floor``); a checkpoint
  taken mid-run and restored must continue exactly as the uninterrupted run.
* ``ReplayWindow.push`` reports the new oldest sample only when it moved, and
  ``IntervalSet.add_top`` is ``add`` followed by ``discard_below``.
"""

from __future__ import annotations

import json
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import channels.network
from channels.aoi import ReplayWindow
from channels.intervals import IntervalSet
from channels.network import Network
from channels.node import Node
from channels.state import load_network_state, network_state
from cosim.netrun import build_traffic_network
from cosim.scenario import Scenario, scenario_from_dict


def scenario(network: dict[str, Any], steps: int = 400, **traffic: Any) -> Scenario:
    return scenario_from_dict(
        {
            "name": "fast",
            "seed": 11,
            "steps": steps,
            "network": {"engine": "simpy", **network},  # this engine's own fast paths
            "traffic": {"policy_params": 986, "state_dim": 6, "action_dim": 2, **traffic},
            "aoi": {"replay_window": 60},
        }
    )


def build(sc: Scenario, start_slot: int = 0) -> Network:
    return build_traffic_network(sc, start_slot)


def plain_channels(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every channel built from now on hears and draws through overrides of its own."""
    real = channels.network.build_channel

    def build_plain(cfg: Any, n: int, rng: np.random.Generator) -> Any:
        ch = real(cfg, n, rng)
        base = type(ch)

        class Plain(base):  # type: ignore[valid-type, misc]
            def hear(self, slot, txs, nbrs):  # type: ignore[no-untyped-def]
                return list(base.hear(self, slot, txs, nbrs))

            def gap(self, node: int) -> int:
                return base.gap(self, node)

        ch.__class__ = Plain
        return ch

    monkeypatch.setattr(channels.network, "build_channel", build_plain)


def outcome(net: Network) -> tuple[Any, ...]:
    state, arrays = network_state(net)
    return (
        net.deliveries.array().tolist(),
        net.aoi.array().tolist(),
        net.sent_packets,
        net.sent_bits,
        json.dumps(state, sort_keys=True),
        {k: v.tolist() for k, v in arrays.items()},
    )


BERN = {"kind": "bernoulli", "p": 0.3, "bits_per_slot": 15000}
FLOOD = {"kind": "flooding"}
CASES: dict[str, dict[str, Any]] = {
    "two-agents": {"channel": {**BERN, "p": 0.1}, "routing": FLOOD},
    "grid-flooding": {"topology": {"kind": "grid", "n_agents": 9}, "channel": BERN},
    "line-round-robin": {
        "topology": {"kind": "line", "n_agents": 5},
        "channel": BERN,
        "routing": {"kind": "flooding", "relay_order": "round_robin"},
    },
    "ring-fifo-share": {
        "topology": {"kind": "ring", "n_agents": 5},
        "channel": BERN,
        "routing": {"kind": "flooding", "relay_order": "fifo", "relay_max_age": 6},
        "schedule": {"kind": "share", "policy_share": 0.4},
    },
    "star-newest": {
        "topology": {"kind": "star", "n_agents": 5},
        "channel": BERN,
        "routing": {"kind": "flooding", "relay_order": "newest_version", "prune": False},
        "slots_per_step": 2,
    },
    "ideal": {"topology": {"kind": "full", "n_agents": 3}, "channel": {"kind": "ideal"}},
    "no-records": {
        "topology": {"kind": "grid", "n_agents": 4},
        "channel": BERN,
        "record_deliveries": False,
    },
}


@pytest.mark.parametrize("name", list(CASES))
def test_fast_paths_match_the_general_ones(monkeypatch: pytest.MonkeyPatch, name: str) -> None:
    sc = scenario(CASES[name])
    fast = build(sc)
    assert fast._flush != fast._flush_general  # the broadcast path is taken
    fast.run_slots(sc.slots)
    plain_channels(monkeypatch)
    general = build(sc)
    assert general._flush == general._flush_general
    general.run_slots(sc.slots)
    assert outcome(fast) == outcome(general)
    assert len(fast.deliveries) > 0 or not sc.network.record_deliveries


@pytest.mark.parametrize("order", ["freshest", "fifo", "newest_version", "round_robin"])
def test_a_checkpoint_mid_run_continues_exactly(order: str) -> None:
    sc = scenario(
        {
            "topology": {"kind": "grid", "n_agents": 9},
            "channel": {**BERN, "p": 0.5},
            "routing": {"kind": "flooding", "relay_order": order, "relay_max_age": 30},
        },
        steps=600,
    )
    whole = build(sc)
    whole.run_slots(sc.slots)
    half = sc.slots // 2
    first = build(sc)
    first.run_slots(half)
    state, arrays = network_state(first)
    resumed = build(sc, start_slot=half)
    load_network_state(resumed, json.loads(json.dumps(state)), arrays)
    resumed.run_slots(sc.slots)
    assert outcome(resumed) == outcome(whole)


def test_a_loaded_state_keeps_the_order_of_accesses_within_a_slot(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """SimPy runs the accesses of one slot in the order they were scheduled, and that order
    decides which node draws the next block of gaps first; a loaded state must schedule
    its nodes in the same order, not in node order."""
    sc = scenario(
        {"topology": {"kind": "grid", "n_agents": 16}, "channel": {**BERN, "p": 0.7}}, steps=400
    )
    seen: list[tuple[int, int]] = []
    select = Node.select

    def logged(self: Node, step: int, budget: float, payload: Any) -> Any:
        seen.append((step, self.id))
        return select(self, step, budget, payload)

    monkeypatch.setattr(Node, "select", logged)
    whole = build(sc)
    whole.run_slots(sc.slots)
    want, seen[:] = list(seen), []
    half = sc.slots // 2
    first = build(sc)
    first.run_slots(half)
    state, arrays = network_state(first)
    assert state["access_order"] != sorted(state["access_order"])  # not node order here
    resumed = build(sc, start_slot=half)
    load_network_state(resumed, json.loads(json.dumps(state)), arrays)
    resumed.run_slots(sc.slots)
    assert seen == want
    assert outcome(resumed) == outcome(whole)


def test_relay_tables_stay_in_arrival_order() -> None:
    sc = scenario({"topology": {"kind": "grid", "n_agents": 16}, "channel": BERN}, steps=300)
    net = build(sc)
    waiting = 0
    for end in range(20, sc.slots + 1, 20):
        net.run_slots(end)
        for node in net.nodes:
            last = [s[1] for s in node.relay_stamps.values()]
            assert last == sorted(last)
            arrivals = [e[2] for e in node.relay_pol.values()]
            assert arrivals == sorted(arrivals)
            newest = [s[2] for s in node.relay_stamps.values()]
            assert all(node.relay_floor <= v for v in newest)
            for j, pending in node.relay_data.items():
                assert node.relay_stamps[j][2] == pending.max()
            waiting += len(last) + len(arrivals)
    assert waiting > 100


@settings(max_examples=150, deadline=None)
@given(
    capacity=st.integers(1, 30),
    pushes=st.lists(
        st.lists(
            st.tuples(st.integers(0, 100), st.integers(1, 10)).map(lambda t: (t[0], t[0] + t[1])),
            max_size=3,
        ),
        max_size=25,
    ),
)
def test_replay_push_reports_a_moved_oldest(
    capacity: int, pushes: list[list[tuple[int, int]]]
) -> None:
    w = ReplayWindow(capacity)
    for batch in pushes:
        before = w.oldest()
        moved = w.push(batch)
        after = w.oldest()
        assert moved == (after if after != before else None)


@settings(max_examples=200, deadline=None)
@given(
    runs=st.lists(st.tuples(st.integers(0, 60), st.integers(1, 8)), max_size=6),
    a=st.integers(0, 80),
    length=st.integers(-2, 10),
    lo=st.integers(-5, 90),
)
def test_add_top_is_add_then_discard(
    runs: list[tuple[int, int]], a: int, length: int, lo: int
) -> None:
    base = IntervalSet((s, s + n) for s, n in runs)
    fast, slow = base.copy(), base.copy()
    fast.add_top(a, a + length, lo)
    slow.add(a, a + length)
    slow.discard_below(lo)
    assert fast.runs() == slow.runs()
