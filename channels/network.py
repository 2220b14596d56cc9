"""The network as SimPy processes: access opportunities, slot resolution, deliveries.

Time: SimPy time is ``4 * slot + phase`` with the phases of one slot in this order

* ``ACT`` (0): at the first slot of a step the agents act and hand over new items;
* ``SEND`` (1): nodes with channel access choose what to send (so they send the freshest);
* ``DELIVER`` (2): the slot's transmissions are resolved and delivered;
* ``TRAIN`` (3): at the last slot of a step the learners take their training step.

A node costs one event per access opportunity (the gap to the next one is drawn
directly), and a slot costs one resolution event only if something was sent in it.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import simpy

from channels.aoi import AoiLog
from channels.config import NetworkConfig
from channels.encoding import ItemSizes, check_sizes
from channels.models import NEVER, ChannelModel, IdealChannel, Transmission, build_channel
from channels.node import Node, PolicyHook, TupleHook
from channels.packets import Packet
from channels.topology import neighbours

ACT, SEND, DELIVER, TRAIN = 0, 1, 2, 3
PHASES = 4


class DeliveryLog:
    """Columnar record of every packet that reached a receiver."""

    COLUMNS = ("slot", "receiver", "origin", "sender", "kind", "seq", "fragment", "count", "hops", "bits", "new")

    def __init__(self) -> None:
        self.cols: dict[str, list[int]] = {c: [] for c in self.COLUMNS}

    def __len__(self) -> int:
        return len(self.cols["slot"])


def relay_sources(nbrs: Sequence[Sequence[int]], prune: bool) -> list[frozenset[int]]:
    """For each node, the senders whose packets are worth relaying.

    With pruning, a node relays what it heard from ``s`` only if it has a neighbour other
    than ``s`` that is not itself a neighbour of ``s`` (who would have heard the same
    broadcast). Without pruning it relays everything (classic flooding).
    """
    sets = [set(a) for a in nbrs]
    out = []
    for node, mine in enumerate(sets):
        if not prune:
            out.append(frozenset(mine))
            continue
        out.append(frozenset(s for s in mine if mine - sets[s] - {s}))
        del node
    return out


class Network:
    """All nodes of one run, driven by a shared ``simpy.Environment``."""

    def __init__(
        self,
        cfg: NetworkConfig,
        sizes: list[ItemSizes],
        *,
        rng: np.random.Generator,
        env: simpy.Environment | None = None,
        sources: Sequence[bool] | None = None,
        replay_capacity: int = 20000,
        end_slot: int = NEVER,
        on_policy: PolicyHook | None = None,
        on_tuples: TupleHook | None = None,
        policy_payload: Callable[[int], Any] | None = None,
    ) -> None:
        n = cfg.topology.n_agents
        if len(sizes) != n:
            raise ValueError(f"sizes: {len(sizes)} agents given, topology has {n}")
        for s in sizes:
            check_sizes(s)
        self.cfg = cfg
        self.n = n
        self.env = env if env is not None else simpy.Environment()
        self.rng = rng
        self.k = cfg.slots_per_step
        self.channel: ChannelModel = build_channel(cfg.channel, n, rng)
        ideal = isinstance(self.channel, IdealChannel)
        topo = neighbours(cfg.topology)
        self.nbrs: tuple[tuple[int, ...], ...] = (
            tuple(tuple(r for r in range(n) if r != s) for s in range(n)) if ideal else topo
        )
        relay_from = relay_sources(self.nbrs, cfg.routing.prune)
        horizon = max(cfg.schedule.tuple_queue, cfg.routing.relay_max_age) + cfg.delay_slots // self.k + 2
        self.aoi = AoiLog()
        self.deliveries = DeliveryLog()
        src = list(sources) if sources is not None else [True] * n
        self.nodes = [
            Node(
                i,
                sizes,
                cfg.schedule,
                cfg.routing,
                source=src[i],
                relay_from=relay_from[i],
                horizon=horizon,
                replay_capacity=replay_capacity,
                log=self.aoi,
            )
            for i in range(n)
        ]
        self.end_slot = end_slot
        self.on_policy = on_policy
        self.on_tuples = on_tuples
        self.policy_payload = policy_payload
        self.pending: dict[int, list[Transmission]] = {}
        self.budget = self.channel.budget
        self.sent_packets = 0
        self.sent_bits = 0
        self._node_down = [[] for _ in range(n)]  # type: list[list[tuple[int, int]]]
        self._link_down: dict[tuple[int, int], list[tuple[int, int]]] = {}
        for o in cfg.outages:
            if o.node is not None:
                self._node_down[o.node].append((o.start, o.end))
            else:
                u, v = o.link  # type: ignore[misc]
                for key in ((u, v), (v, u)):
                    self._link_down.setdefault(key, []).append((o.start, o.end))
        self._has_outages = bool(cfg.outages)
        self._attempts: dict[int, int] = {}
        self.next_access = [self.channel.first_access(i) for i in range(n)]
        for i in range(n):
            self.env.process(self._access_loop(i))

    # ------------------------------------------------------------------ processes
    def _access_loop(self, i: int):  # type: ignore[no-untyped-def]
        env = self.env
        node = self.nodes[i]
        gap = self.channel.gap
        k = self.k
        budget = self.budget
        pending = self.pending
        while True:
            t = self.next_access[i]
            if t >= self.end_slot:
                return
            yield env.timeout(PHASES * t + SEND - env.now)
            if not (self._has_outages and self._down(i, t)):
                pkts = node.select(t // k, budget, self.policy_payload)
                if pkts:
                    txs = pending.get(t)
                    if txs is None:
                        txs = pending[t] = []
                        env.timeout(1).callbacks.append(lambda _ev, t=t: self._resolve(t))
                    txs.append((i, pkts))
            self.next_access[i] = t + gap(i)

    def _down(self, node: int, slot: int) -> bool:
        return any(a <= slot < b for a, b in self._node_down[node])

    def _resolve(self, slot: int) -> None:
        txs = self.pending.pop(slot)
        txs.sort(key=lambda tx: tx[0])
        for _, pkts in txs:
            self.sent_packets += len(pkts)
            self.sent_bits += sum(p.bits for p in pkts)
        heard = list(self.channel.hear(slot, txs, self.nbrs))
        if self._has_outages:
            heard = [h for h in heard if not self._lost_to_outage(h[0], h[1], slot)]
        if self.channel.acks:
            self._schedule_retransmissions(txs, heard)
        delay = self.cfg.delay_slots
        if delay:
            at = slot + delay
            self.env.timeout(PHASES * delay).callbacks.append(
                lambda _ev, heard=heard, at=at: self._deliver(at, heard)
            )
        else:
            self._deliver(slot, heard)

    def _lost_to_outage(self, sender: int, receiver: int, slot: int) -> bool:
        if self._down(receiver, slot):
            return True
        windows = self._link_down.get((sender, receiver))
        return bool(windows) and any(a <= slot < b for a, b in windows)  # type: ignore[union-attr]

    def _schedule_retransmissions(
        self, txs: list[Transmission], heard: list[tuple[int, int, Packet]]
    ) -> None:
        got: dict[int, set[int]] = {}
        for _, r, pkt in heard:
            got.setdefault(id(pkt), set()).add(r)
        for sender, pkts in txs:
            want = set(self.nbrs[sender])
            for pkt in pkts:
                tries = self._attempts.pop(id(pkt), 0)
                if want - got.get(id(pkt), set()) and tries < self.channel.max_retries:
                    self._attempts[id(pkt)] = tries + 1
                    self.nodes[sender].retx.append([pkt, tries + 1])

    def _deliver(self, slot: int, heard: list[tuple[int, int, Packet]]) -> None:
        step = slot // self.k
        nodes = self.nodes
        on_policy, on_tuples = self.on_policy, self.on_tuples
        record = self.cfg.record_deliveries
        cols = self.deliveries.cols
        for sender, r, pkt in heard:
            new = nodes[r].receive(pkt, sender, step, on_policy, on_tuples)
            if record:
                cols["slot"].append(slot)
                cols["receiver"].append(r)
                cols["origin"].append(pkt.origin)
                cols["sender"].append(sender)
                cols["kind"].append(pkt.kind)
                cols["seq"].append(pkt.seq)
                cols["fragment"].append(pkt.frag)
                cols["count"].append(pkt.count)
                cols["hops"].append(pkt.hops)
                cols["bits"].append(pkt.bits)
                cols["new"].append(new)

    # ------------------------------------------------------------------ driving
    def run_slots(self, end_slot: int) -> None:
        """Advance the kernel to the end of slot ``end_slot - 1`` (network-only runs)."""
        self.env.run(until=PHASES * end_slot)

    def availability(self, steps: int) -> list[float]:
        """Fraction of steps whose global tuple is complete at each agent."""
        if self.n == 1:
            return [1.0]
        return [node.n_complete / steps if steps else 0.0 for node in self.nodes]
