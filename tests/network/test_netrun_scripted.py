"""Exact, hand-checkable runs: the channel's access opportunities are scripted per node.

``build_channel`` is replaced by a model whose nodes access the channel at given slots
(every neighbour hears every packet, or ALOHA collisions), so each delivery of the run
can be written down by hand from the conventions: a node that accesses slot t at step
t // slots_per_step sends its freshest items, deliveries happen at the end of slot t
(+ delay_slots), and the receivers' AoI records carry that step.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import pytest

import channels.network
from channels.models import NEVER, AlohaChannel, ChannelModel
from cosim.analytics import aoi_frame
from cosim.logfiles import deliveries_frame
from cosim.netrun import build_traffic_network
from cosim.scenario import scenario_from_dict


class Scripted:
    """Mixin: node i accesses the channel exactly at ``script[i]`` (sorted slots)."""

    script: dict[int, Sequence[int]]

    def _init_script(self, script: dict[int, Sequence[int]]) -> None:
        self.script = {i: list(s) for i, s in script.items()}
        self.pos: dict[int, int] = {}

    def first_access(self, node: int) -> int:
        slots = self.script.get(node, [])
        self.pos[node] = 0
        return slots[0] if slots else NEVER

    def gap(self, node: int) -> int:
        slots = self.script.get(node, [])
        k = self.pos[node]
        self.pos[node] = k + 1
        return slots[k + 1] - slots[k] if k + 1 < len(slots) else NEVER


class ScriptedChannel(Scripted, ChannelModel):
    def __init__(
        self, cfg: Any, n: int, rng: np.random.Generator, script: dict[int, Sequence[int]]
    ) -> None:
        ChannelModel.__init__(self, cfg, n, rng)
        self._init_script(script)


class ScriptedAloha(Scripted, AlohaChannel):
    def __init__(
        self, cfg: Any, n: int, rng: np.random.Generator, script: dict[int, Sequence[int]]
    ) -> None:
        AlohaChannel.__init__(self, cfg, n, rng)
        self._init_script(script)


def run_scripted(
    monkeypatch: pytest.MonkeyPatch,
    script: dict[int, Sequence[int]],
    *,
    steps: int,
    n: int = 2,
    topology: str = "full",
    params: int = 29,
    tuples: tuple[int, int] = (0, 0),
    bits: int = 1000,
    schedule: dict[str, Any] | None = None,
    aloha: dict[str, Any] | None = None,
    sources: list[int] | None = None,
    **network: Any,
):  # type: ignore[no-untyped-def]
    chan = (
        {"kind": "aloha", "bits_per_slot": bits, **aloha}
        if aloha is not None
        else {
            "kind": "bernoulli",
            "bits_per_slot": bits,
        }
    )
    data = {
        "steps": steps,
        "network": {
            "topology": {"kind": topology, "n_agents": n},
            "channel": chan,
            "schedule": schedule or {"kind": "share", "policy_share": 1.0},
            "routing": {"kind": "flooding", "relay_share": 1.0},
            "engine": "simpy",  # the script replaces the SimPy engine's channel model
            **network,
        },
        "traffic": {
            "policy_params": params,
            "state_dim": tuples[0],
            "action_dim": tuples[1],
            **({"sources": sources} if sources is not None else {}),
        },
    }
    sc = scenario_from_dict(data)
    cls = ScriptedAloha if aloha is not None else ScriptedChannel
    monkeypatch.setattr(
        channels.network, "build_channel", lambda cfg, n_, rng: cls(cfg, n_, rng, script)
    )
    net = build_traffic_network(sc)
    net.run_slots(sc.slots)
    d = deliveries_frame(net.deliveries)
    rows = [
        (
            int(r.slot),
            int(r.sender),
            int(r.receiver),
            str(r.kind),
            int(r.seq),
            int(r.fragment),
            int(r.hops),
            bool(r.new),
        )
        for r in d.itertuples()
    ]
    return net, rows, aoi_frame(net.aoi)


def policy_records(aoi) -> list[tuple[int, int, int, int]]:  # type: ignore[no-untyped-def]
    p = aoi[aoi["kind"] == "policy"]
    return sorted(zip(p["step"], p["receiver"], p["origin"], p["ref"], strict=True))


def test_single_fragment_version_is_the_step_of_sending(monkeypatch: pytest.MonkeyPatch) -> None:
    net, rows, aoi = run_scripted(monkeypatch, {0: [0, 3, 4, 9]}, steps=12)
    assert rows == [(t, 0, 1, "policy", t, 0, 1, True) for t in (0, 3, 4, 9)]
    assert policy_records(aoi) == [(t, 1, 0, t) for t in (0, 3, 4, 9)]  # age 0 on delivery
    assert net.sent_packets == 4 and net.sent_bits == 4 * 992


def test_multi_fragment_transfer_is_non_preemptive(monkeypatch: pytest.MonkeyPatch) -> None:
    """Version 0 (3 fragments) leaves at slots 0, 4, 9 although newer versions exist."""
    _, rows, aoi = run_scripted(monkeypatch, {0: [0, 4, 9]}, steps=12, params=29 * 3)
    assert [(t, seq, f) for t, _, _, _, seq, f, _, _ in rows] == [(0, 0, 0), (4, 0, 1), (9, 0, 2)]
    assert policy_records(aoi) == [(9, 1, 0, 0)]  # exposed only once complete, age 9


# Regression (found by these tests, fixed in Node._policy_packet): the next own version was
# dated at the slot where the previous one completed and left no room, not at the slot
# that sends its first fragment.
def test_next_version_is_snapshotted_when_its_first_fragment_leaves(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    _, rows, _ = run_scripted(monkeypatch, {0: [0, 1, 5, 6]}, steps=10, params=29 * 2)
    # version 0 at slots 0-1; the next version starts at slot 5 (step 5), not at step 1
    assert [(t, seq, f) for t, _, _, _, seq, f, _, _ in rows] == [
        (0, 0, 0),
        (1, 0, 1),
        (5, 5, 0),
        (6, 5, 1),
    ]


# Regression: same, with the paper's alternate schedule and sizes (986 params, 15000 bits,
# 33 tuples): the version sent from slot 10 was dated step 2.
def test_paper_alternate_schedule_snapshots_at_first_fragment(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    _, rows, _ = run_scripted(
        monkeypatch,
        {0: [0, 1, 2, 10, 11, 12]},
        steps=14,
        params=986,
        tuples=(6, 2),
        bits=15000,
        schedule={"kind": "alternate", "tuples_per_batch": 33},
    )
    pol = [(t, seq, f) for t, _, _, kind, seq, f, _, _ in rows if kind == "policy"]
    assert pol == [(0, 0, 0), (1, 0, 1), (2, 0, 2), (10, 10, 0), (11, 10, 1), (12, 10, 2)]


def test_paper_alternate_schedule_interleaves_policy_and_tuples(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Three fragments, then the queued tuples (steps 0..2, newest first) in the third slot."""
    _, rows, aoi = run_scripted(
        monkeypatch,
        {0: [0, 1, 2]},
        steps=5,
        params=986,
        tuples=(6, 2),
        bits=15000,
        schedule={"kind": "alternate", "tuples_per_batch": 33},
    )
    assert [(t, kind, seq, f) for t, _, _, kind, seq, f, _, _ in rows] == [
        (0, "policy", 0, 0),
        (1, "policy", 0, 1),
        (2, "policy", 0, 2),
        (2, "data", 0, 0),
    ]
    data = aoi[(aoi["kind"] == "data")]
    assert list(zip(data["step"], data["ref"], strict=True)) == [(2, 2)]


def test_relay_hands_over_in_the_next_slot(monkeypatch: pytest.MonkeyPatch) -> None:
    """Line 0-1-2, node 0 the only source: node 1 hears version 0 at the end of slot 0 and
    forwards it at its access in slot 1 (hops 2); node 2's age is the one-slot hand-over."""
    _, rows, aoi = run_scripted(
        monkeypatch, {0: [0], 1: [0, 1, 2]}, steps=4, n=3, topology="line", sources=[0]
    )
    assert rows == [
        (0, 0, 1, "policy", 0, 0, 1, True),
        (1, 1, 0, "policy", 0, 0, 2, False),  # node 0 hears its own version back: no news
        (1, 1, 2, "policy", 0, 0, 2, True),
    ]  # and node 1 sends nothing at slot 0 (nothing yet) nor slot 2 (already forwarded)
    assert policy_records(aoi) == [(0, 1, 0, 0), (1, 2, 0, 0)]


def test_relay_with_delay_sees_earlier_deliveries(monkeypatch: pytest.MonkeyPatch) -> None:
    """Delay 2: version 0 reaches node 1 at the end of slot 2; node 1 relays at slot 3."""
    _, rows, _ = run_scripted(
        monkeypatch, {0: [0], 1: [3]}, steps=8, n=3, topology="line", sources=[0], delay_slots=2
    )
    assert rows == [
        (2, 0, 1, "policy", 0, 0, 1, True),
        (5, 1, 0, "policy", 0, 0, 2, False),
        (5, 1, 2, "policy", 0, 0, 2, True),
    ]


# Regression (fixed in Network._access_loop): it flushed only when `pending` held an
# earlier slot, so with delay_slots > 0 a delivery waiting in `due` was not applied before
# node 1 selected at slot 5 (nothing else pending) and node 1 never relayed version 0.
def test_relay_with_delay_when_nothing_else_is_pending(monkeypatch: pytest.MonkeyPatch) -> None:
    # node 1's access at slot 1 resolves slot 0 into `due` (arrival slot 2); at slot 5 the
    # pending queue is empty, so `due` is never looked at before node 1 selects.
    _, rows, _ = run_scripted(
        monkeypatch, {0: [0], 1: [1, 5]}, steps=10, n=3, topology="line", sources=[0], delay_slots=2
    )
    assert rows == [
        (2, 0, 1, "policy", 0, 0, 1, True),
        (7, 1, 0, "policy", 0, 0, 2, False),
        (7, 1, 2, "policy", 0, 0, 2, True),
    ]


@pytest.mark.parametrize("full_duplex", [False, True])
def test_aloha_collisions_exactly(monkeypatch: pytest.MonkeyPatch, full_duplex: bool) -> None:
    """3 agents, full graph. Slot 0: nodes 0 and 1 send (node 2 hears a collision); slot 1:
    node 0 alone; slot 2: all three send (every receiver hears two senders)."""
    _, rows, _ = run_scripted(
        monkeypatch,
        {0: [0, 1, 2], 1: [0, 2], 2: [2]},
        steps=4,
        n=3,
        aloha={"full_duplex": full_duplex},
    )
    got = sorted((t, s, r) for t, s, r, *_ in rows)
    want = [(1, 0, 1), (1, 0, 2)]
    if full_duplex:  # each of 0 and 1 hears exactly one other sender in slot 0
        want = sorted([(0, 0, 1), (0, 1, 0), *want])
    assert got == want


def test_slots_per_step_versions_and_steps(monkeypatch: pytest.MonkeyPatch) -> None:
    """4 slots per step: a version is the step of its slot, one version per step."""
    _, rows, aoi = run_scripted(monkeypatch, {0: [1, 2, 5, 11]}, steps=3, slots_per_step=4)
    # slot 2 is still step 0: version 0 was already sent in slot 1, nothing new to send
    assert [(t, seq) for t, _, _, _, seq, *_ in rows] == [(1, 0), (5, 1), (11, 2)]
    assert policy_records(aoi) == [(0, 1, 0, 0), (1, 1, 0, 1), (2, 1, 0, 2)]


@pytest.mark.parametrize(("window", "lost"), [((2, 5), [2, 3, 4]), ((0, 1), [0])])
def test_node_outage_exact(
    monkeypatch: pytest.MonkeyPatch, window: tuple[int, int], lost: list[int]
) -> None:
    """Node 1 down in [start, end): it neither sends nor receives in those slots."""
    _, rows, _ = run_scripted(
        monkeypatch,
        {0: list(range(7)), 1: list(range(7))},
        steps=7,
        outages=[{"node": 1, "start": window[0], "end": window[1]}],
    )
    slots_01 = sorted(t for t, s, r, *_ in rows if (s, r) == (0, 1))
    slots_10 = sorted(t for t, s, r, *_ in rows if (s, r) == (1, 0))
    assert slots_01 == [t for t in range(7) if t not in lost]
    assert slots_10 == [t for t in range(7) if t not in lost]


def test_node_outage_with_delay_delivers_nothing_inside_the_window(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    _, rows, _ = run_scripted(
        monkeypatch,
        {0: [1]},
        steps=8,
        delay_slots=2,
        outages=[{"node": 1, "start": 3, "end": 6}],
    )
    # sent in slot 1 while node 1 was up, it arrives in slot 3 while node 1 is down
    assert [t for t, s, r, *_ in rows if r == 1] == []
