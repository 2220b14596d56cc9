"""Checkpointing the SimPy network: its whole state as JSON-ready data plus a table of arrays
(``Network.state_dict`` / ``load_state_dict``; the compiled engine has its own).

Taken between steps (after the TRAIN phase flushed every slot of the step), so nothing is
in the air except deliveries held back by a propagation delay. Policy snapshots that
packets carry by reference are stored once each in the array table, so fragments that
shared a snapshot share it again after loading.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from channels.aoi import ReplayWindow
from channels.intervals import IntervalSet
from channels.node import Node
from channels.packets import Packet

if TYPE_CHECKING:  # the network calls this module; importing it back would be a circle
    from channels.network import Network


class _Payloads:
    def __init__(self) -> None:
        self.arrays: dict[str, np.ndarray] = {}
        self._ids: dict[int, str] = {}

    def ref(self, obj: Any) -> str | None:
        if obj is None:
            return None
        key = self._ids.get(id(obj))
        if key is None:
            key = f"p{len(self._ids)}"
            self._ids[id(obj)] = key
            self.arrays[key] = np.asarray(obj)
        return key


def _pkt(p: Packet, pay: _Payloads) -> list[Any]:
    return [p.kind, p.origin, p.seq, p.frag, p.count, p.bits, p.hops, pay.ref(p.payload)]


def _unpkt(v: list[Any], arrays: dict[str, np.ndarray]) -> Packet:
    return Packet(*v[:7], arrays[v[7]] if v[7] is not None else None)


_PLAIN = (
    "tx_version", "tx_frag", "last_sent_version", "own_upto", "arrivals", "pol_have",
    "data_max", "global_max", "n_complete", "phase", "batch_left", "pol_unit", "share_acc",
    "counts",
)  # fmt: skip


def node_state(node: Node, pay: _Payloads) -> dict[str, Any]:
    st: dict[str, Any] = {k: getattr(node, k) for k in _PLAIN}
    st["tx_payload"] = pay.ref(node.tx_payload)
    st["own_queue"] = node.own_queue.to_state()
    st["relay_pol"] = [
        [j, e[0], pay.ref(e[1]), e[2], e[3]] for j, e in sorted(node.relay_pol.items())
    ]
    tx = node.relay_tx
    st["relay_tx"] = None if tx is None else [tx[0], tx[1], tx[2], pay.ref(tx[3]), tx[4]]
    st["last_relayed"] = node.last_relayed
    st["last_relayed_data"] = node.last_relayed_data
    st["relay_data"] = [[j, s.to_state()] for j, s in sorted(node.relay_data.items())]
    st["relay_stamps"] = sorted([j, *v] for j, v in node.relay_stamps.items())
    st["relay_hops"] = sorted(node.relay_hops.items())
    st["pol_partial"] = [[j, v[0], v[1]] for j, v in sorted(node.pol_partial.items())]
    st["data_have"] = [s.to_state() for s in node.data_have]
    st["replay"] = node.replay.to_state()
    st["retx"] = [[_pkt(p, pay), tries] for p, tries in node.retx]
    return st


def load_node_state(node: Node, st: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
    for k in _PLAIN:
        v = st[k]
        setattr(node, k, list(v) if isinstance(v, list) else v)
    node.tx_payload = arrays[st["tx_payload"]] if st["tx_payload"] is not None else None
    node.own_queue = IntervalSet.from_state(st["own_queue"])
    # the node keeps these two in order of (last) arrival
    node.relay_pol = {
        j: [v, arrays[ref] if ref is not None else None, arr, hops]
        for j, v, ref, arr, hops in sorted(st["relay_pol"], key=lambda e: e[3])
    }
    tx = st["relay_tx"]
    node.relay_tx = (
        None
        if tx is None
        else [tx[0], tx[1], tx[2], arrays[tx[3]] if tx[3] is not None else None, tx[4]]
    )
    node.last_relayed = st["last_relayed"]
    node.last_relayed_data = st["last_relayed_data"]
    node.relay_data = {j: IntervalSet.from_state(s) for j, s in st["relay_data"]}
    node.relay_stamps = {
        int(r[0]): [int(x) for x in r[1:]] for r in sorted(st["relay_stamps"], key=lambda r: r[2])
    }
    node.relay_floor = -1  # steps are >= 0: a bound for any stamps
    node.relay_hops = {int(j): int(h) for j, h in st["relay_hops"]}
    node.pol_partial = {j: [v, m] for j, v, m in st["pol_partial"]}
    node.data_have = [IntervalSet.from_state(s) for s in st["data_have"]]
    node.rebuild_peer_count()
    node.replay = ReplayWindow.from_state(st["replay"])
    node.retx = [[_unpkt(p, arrays), tries] for p, tries in st["retx"]]


def network_state(
    net: Network, log_from: tuple[int, int] = (0, 0)
) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """Everything needed to continue ``net`` bit-identically, between two steps.

    The AoI and delivery logs only grow, so a caller that saved their first rows before
    can pass ``log_from`` (AoI rows, delivery rows already saved) and get only the rows
    after those; ``st["log_rows"]`` holds the full lengths.
    """
    if net.pending:
        raise RuntimeError("network_state: transmissions still unresolved; flush first")
    pay = _Payloads()
    st = {
        "nodes": [node_state(n, pay) for n in net.nodes],
        "next_access": list(net.next_access),
        "access_order": net.access_order(),
        "rng": net.rng.bit_generator.state,
        "channel": net.channel.to_state(),
        "due": [[slot, [[s, r, _pkt(p, pay)] for s, r, p in heard]] for slot, heard in net.due],
        "retx_missing": [
            [sorted(net._attempts.get(id(p), (set(), 0))[0]) for p, _ in node.retx]
            for node in net.nodes
        ],
        "sent_packets": net.sent_packets,
        "sent_bits": net.sent_bits,
        "log_rows": [len(net.aoi), len(net.deliveries)],
    }
    arrays = dict(pay.arrays)
    aoi_from, delivery_from = log_from
    arrays["aoi_rows"] = net.aoi.array(aoi_from)
    arrays["delivery_rows"] = net.deliveries.array(delivery_from)
    return st, arrays


def load_network_state(net: Network, st: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
    """Restore a state from ``network_state`` into a freshly built network of the same config."""
    for node, ns in zip(net.nodes, st["nodes"], strict=True):
        load_node_state(node, ns, arrays)
    net.next_access[:] = st["next_access"]
    net.start_order = list(st.get("access_order", range(net.n)))  # older states: node order
    net.rng.bit_generator.state = st["rng"]
    net.channel.load_state(st["channel"])
    net.due.clear()
    for slot, heard in st["due"]:
        net.due.append((slot, [(s, r, _unpkt(p, arrays)) for s, r, p in heard]))
    net.sent_packets = st["sent_packets"]
    net.sent_bits = st["sent_bits"]
    net.aoi.load(arrays["aoi_rows"])
    net.deliveries.load(arrays["delivery_rows"])
    net._attempts = {
        id(p): (set(missing), tries)
        for node, misses in zip(net.nodes, st["retx_missing"], strict=True)
        for (p, tries), missing in zip(node.retx, misses, strict=True)
    }
