"""Reassembly at a Node: fragments in any order, duplicates, older/newer versions interleaved."""

from __future__ import annotations

import math

from hypothesis import given, settings
from hypothesis import strategies as st

from channels.aoi import POLICY_AGE, AoiLog
from channels.config import EncodingConfig, RoutingConfig, ShareScheduleConfig
from channels.encoding import ItemSizes
from channels.node import Node
from channels.packets import DATA, POLICY, Packet

N = 3  # receiver 0, origins 1 and 2


def make_node(
    relay: bool, nfrag: dict[int, int] | None = None, source: bool = True
) -> tuple[Node, AoiLog]:
    """Node 0 of 3; origin o's policy has ``nfrag[o]`` fragments of 29 float32 values."""
    log = AoiLog()
    nfrag = nfrag or {}
    sizes = [ItemSizes(29 * nfrag.get(o, 1), 14, EncodingConfig(), 1000.0) for o in range(N)]
    assert [len(s.fragment_values()) for s in sizes[1:]] == [nfrag.get(o, 1) for o in (1, 2)]
    node = Node(
        0,
        sizes,
        ShareScheduleConfig(policy_share=1.0),
        RoutingConfig(kind="flooding"),
        source=source,
        relay_from=frozenset({1, 2}) if relay else frozenset(),
        horizon=100,
        replay_capacity=100,
        log=log,
    )
    return node, log


@st.composite
def fragment_streams(
    draw: st.DrawFn,
) -> tuple[dict[int, int], dict[int, list[int]], list[tuple[int, int, int]]]:
    """Per origin a fragment count and versions; a shuffled stream holding every fragment."""
    counts = {o: draw(st.integers(1, 5)) for o in (1, 2)}
    versions = {
        o: sorted(draw(st.sets(st.integers(0, 30), min_size=1, max_size=4))) for o in (1, 2)
    }
    items = [(o, v, f) for o in (1, 2) for v in versions[o] for f in range(counts[o])]
    dups = draw(st.lists(st.sampled_from(items), max_size=12))
    stream = draw(st.permutations(items + dups))
    return counts, versions, stream


@settings(max_examples=200, deadline=None)
@given(data=fragment_streams(), relay=st.booleans())
def test_reassembly_in_any_order(data, relay: bool) -> None:  # type: ignore[no-untyped-def]
    counts, versions, stream = data
    node, log = make_node(relay, counts, source=False)
    exposed: list[tuple[int, int, object, int]] = []

    def on_policy(receiver: int, origin: int, v: int, payload: object, step: int) -> None:
        assert receiver == 0
        exposed.append((origin, v, payload, step))

    seen: set[tuple[int, int, int]] = set()
    for step, (o, v, f) in enumerate(stream):
        pkt = Packet(POLICY, o, v, f, counts[o], 64 + 29 * 32, 1, ("phi", o, v))
        before = len(exposed)
        new = node.receive(pkt, o, step, on_policy, None)
        if (o, v, f) in seen:
            assert new is False, "a duplicate fragment is never news"
        seen.add((o, v, f))
        for origin, ver, payload, at in exposed[before:]:
            # exposed only once every fragment of that version has arrived
            assert all((origin, ver, g) in seen for g in range(counts[origin]))
            assert payload == ("phi", origin, ver) and at == step
        # bounded memory: at most one partial version per origin, fragments within range
        assert set(node.pol_partial) <= {1, 2}
        for origin, (ver, mask) in node.pol_partial.items():
            assert ver > node.pol_have[origin]
            assert 0 < mask < (1 << counts[origin])
        assert len(node.relay_pol) <= (2 if relay else 0)
    for o in (1, 2):
        mine = [v for origin, v, _, _ in exposed if origin == o]
        assert mine == sorted(set(mine)), "each version at most once, never older after newer"
        assert mine and mine[-1] == versions[o][-1], (
            "the newest version, fully delivered, completes"
        )
        assert node.pol_have[o] == versions[o][-1]
        assert o not in node.pol_partial
    # one AoI record per exposure, in the same order
    pol_rows = [(r[2], r[4]) for r in log.array().tolist() if r[3] == POLICY_AGE]
    assert pol_rows == [(o, v) for o, v, _, _ in exposed]
    # what a relay forwards: each origin's newest complete version, whole, one hop further
    sent = node.select(len(stream), math.inf, None)
    if not relay:
        assert sent == []
        return
    for o in (1, 2):
        mine = [p for p in sent if p.origin == o]
        assert sorted(p.frag for p in mine) == list(range(counts[o]))
        assert {(p.seq, p.count, p.hops, p.payload) for p in mine} == {
            (versions[o][-1], counts[o], 2, ("phi", o, versions[o][-1]))
        }
    assert node.select(len(stream) + 1, math.inf, None) == []  # forwarded once, then nothing


@settings(max_examples=150, deadline=None)
@given(nfrag=st.integers(2, 6), order=st.randoms(use_true_random=False))
def test_single_version_completes_at_its_last_missing_fragment(nfrag: int, order) -> None:  # type: ignore[no-untyped-def]
    node, _ = make_node(relay=True, nfrag={1: nfrag}, source=False)
    frags = list(range(nfrag))
    order.shuffle(frags)
    hits = []
    for k, f in enumerate(frags):
        pkt = Packet(POLICY, 1, 7, f, nfrag, 992, 1, None)
        assert node.receive(pkt, 1, 7, lambda *a: hits.append(a), None) is True
        assert node.pol_have[1] == (7 if k == nfrag - 1 else -1)
    assert len(hits) == 1
    relayed = node.select(8, math.inf, None)
    assert sorted(p.frag for p in relayed) == list(range(nfrag))  # forwarded whole


def test_newer_partial_drops_the_older_one_and_older_fragments_are_refused() -> None:
    node, _ = make_node(relay=True, nfrag={1: 3})
    hits: list[int] = []
    hook = lambda _r, _o, v, _p, _s: hits.append(v)  # noqa: E731
    assert node.receive(Packet(POLICY, 1, 3, 0, 3, 992, 1), 1, 3, hook, None)
    assert node.receive(Packet(POLICY, 1, 5, 1, 3, 992, 1), 1, 5, hook, None)
    assert node.pol_partial[1][0] == 5  # the older partial version is dropped
    assert len(node.pol_partial) == 1
    # fragments of version 3 are now stale: no news, no completion, not relayed
    for f in (1, 2):
        assert node.receive(Packet(POLICY, 1, 3, f, 3, 992, 1), 1, 6, hook, None) is False
    assert hits == [] and node.pol_have[1] == -1
    for f in (0, 2):
        node.receive(Packet(POLICY, 1, 5, f, 3, 992, 1), 1, 7, hook, None)
    assert hits == [5] and node.pol_have[1] == 5
    # a complete version is never re-exposed, and older versions stay refused
    assert node.receive(Packet(POLICY, 1, 5, 0, 3, 992, 1), 1, 8, hook, None) is False
    assert node.receive(Packet(POLICY, 1, 4, 0, 1, 992, 1), 1, 8, hook, None) is False
    assert hits == [5]


def test_own_packets_are_ignored() -> None:
    node, log = make_node(relay=True)
    assert node.receive(Packet(POLICY, 0, 3, 0, 1, 992, 2), 1, 3, None, None) is False
    assert node.receive(Packet(DATA, 0, 3, 0, 4, 64 + 4 * 448, 2), 1, 3, None, None) is False
    assert len(log) == 0


def test_tuple_runs_complete_global_tuples_once() -> None:
    node, _ = make_node(relay=False)
    got: list[list[tuple[int, int]]] = []
    hook = lambda _i, runs, _s: got.append(list(runs))  # noqa: E731
    # origin 1 sends steps 0..9, origin 2 steps 5..14: global tuples need both (and node 0's own)
    assert node.receive(Packet(DATA, 1, 0, 0, 10, 64 + 10 * 448, 1), 1, 10, None, hook)
    assert got == []
    assert node.receive(Packet(DATA, 2, 5, 0, 10, 64 + 10 * 448, 1), 2, 14, None, hook)
    assert got == [[(5, 10)]]
    # the same runs again are no news and complete nothing twice
    assert node.receive(Packet(DATA, 1, 0, 0, 10, 64 + 10 * 448, 1), 1, 15, None, hook) is False
    assert node.receive(Packet(DATA, 1, 8, 0, 4, 64 + 4 * 448, 1), 1, 15, None, hook) is True
    assert got == [[(5, 10)], [(10, 12)]]
    assert node.n_complete == 7
    assert math.isclose(node.global_max, 11)
