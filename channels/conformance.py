"""What the network engine relies on from a channel model, as a check its author can run.

``check_channel(config)`` builds the registered model, probes its methods directly, then
runs it inside a small flooding ring and raises ``AssertionError`` naming the first
property that does not hold. The project's own tests run it over every channel kind.
"""

from __future__ import annotations

import json
from typing import Any

import numpy as np
import simpy

from channels.config import ChannelConfig, NetworkConfig, RoutingConfig, topology
from channels.encoding import ItemSizes
from channels.models import ChannelModel, build_channel
from channels.network import PHASES, Network
from channels.packets import DATA, Packet

__all__ = ["check_channel"]


def _fail(what: str) -> None:
    raise AssertionError(f"channel conformance: {what}")


def _network(cfg: ChannelConfig, n: int, slots: int, seed: int, start: int = 0) -> Network:
    net_cfg = NetworkConfig(
        topology=topology("ring", n_agents=n),
        channel=cfg,
        routing=RoutingConfig(kind="flooding"),
    )
    sizes = [ItemSizes(60, 14, net_cfg.encoding, cfg.budget_bits) for _ in range(n)]
    return Network(
        net_cfg,
        sizes,
        rng=np.random.default_rng(seed),
        env=simpy.Environment(initial_time=PHASES * start),
        end_slot=slots,
    )


def _outcome(net: Network) -> tuple[Any, ...]:
    state, _ = net.state_dict()
    return (
        net.deliveries.array().tolist(),
        net.aoi.array().tolist(),
        json.dumps(state, sort_keys=True),
    )


def _probe(model: ChannelModel, n: int) -> None:
    if not model.budget > 0:
        _fail(f"budget must be > 0 bits per slot, got {model.budget}")
    for node in range(n):
        first = model.first_access(node)
        if not isinstance(first, int | np.integer) or first < 0:
            _fail(f"first_access({node}) must be an int >= 0, got {first!r}")
        draw = model.gap_source(node)
        for _ in range(20):
            gap = draw()
            if not isinstance(gap, int | np.integer) or gap < 1:
                _fail(f"gap_source({node})() must give ints >= 1, got {gap!r}")
    nbrs = [[(s - 1) % n, (s + 1) % n] for s in range(n)]
    pkt = Packet(DATA, 0, 0, 0, 1, 100, 1, None)
    txs = [(s, [pkt]) for s in range(0, n, 2)]
    sent = {s for s, _ in txs}
    for slot in range(20):
        heard = list(model.hear(slot, txs, nbrs))
        for item in heard:
            if not (isinstance(item, tuple) and len(item) == 3):
                _fail(f"hear() must yield (sender, receiver, packet) triples, got {item!r}")
            s, r, p = item
            if s not in sent or p is not pkt or r == s:
                _fail(f"hear() yielded {item!r}: not a packet sent by its sender to another")
    json.dumps(model.to_state())  # checkpoints store the state as JSON


def check_channel(
    cfg: ChannelConfig, *, n_agents: int = 5, slots: int = 400, seed: int = 0
) -> None:
    """Check a channel model the way the network engine uses it.

    Checked: a model is registered for the config (``ChannelModel.CONFIG``); its budget is
    positive; first accesses are ints >= 0 and gaps ints >= 1; ``hear`` yields (sender,
    receiver, packet) triples of packets actually sent, each to a node other than its
    sender; its state is JSON-serialisable. Then, inside a flooding ring of ``n_agents``:
    the same seed gives the same deliveries, every delivery goes to a neighbour of its
    sender (any other node for a channel that ignores the topology, like ``ideal``), and a
    state taken mid-run and loaded into a fresh network continues exactly.
    """
    if n_agents < 3:
        raise ValueError(f"n_agents: the test ring needs at least 3 nodes, got {n_agents}")
    try:
        model = build_channel(cfg, n_agents, np.random.default_rng(seed))
    except ValueError as exc:
        _fail(str(exc))
    _probe(model, n_agents)
    whole = _network(cfg, n_agents, slots, seed)
    whole.run_slots(slots)
    again = _network(cfg, n_agents, slots, seed)
    again.run_slots(slots)
    if _outcome(whole) != _outcome(again):
        _fail("the same seed gave different deliveries")
    rows = whole.deliveries.array()
    nbrs = whole.nbrs
    for slot, r, s in rows[:, [0, 1, 3]].tolist():  # slot, receiver, sender
        if r not in nbrs[s]:
            _fail(f"slot {slot}: node {r} heard node {s}, which is not its neighbour")
    half = slots // 2
    first = _network(cfg, n_agents, slots, seed)
    first.run_slots(half)
    state, arrays = first.state_dict()
    resumed = _network(cfg, n_agents, slots, seed, start=half)
    resumed.load_state_dict(json.loads(json.dumps(state)), arrays)
    resumed.run_slots(slots)
    if _outcome(resumed) != _outcome(whole):
        _fail("a state taken mid-run and loaded into a fresh network did not continue exactly")
