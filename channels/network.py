"""The network on a SimPy kernel: access opportunities, slot resolution, deliveries.

Time: SimPy time is ``4 * slot + phase`` with the phases of one slot in this order

* ``ACT`` (0): at the first slot of a step the agents act and hand over new items;
* ``SEND`` (1): nodes with channel access choose what to send (so they send the freshest);
* ``DELIVER`` (2): the slot's transmissions are resolved and delivered;
* ``TRAIN`` (3): at the last slot of a step the learners take their training step.

A node costs one event per access opportunity (the gap to the next one is drawn
directly); a slot in which something was sent is resolved, in slot order, by the next
event that reads the network (see ``Network.flush``).
"""

from __future__ import annotations

import gc
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from operator import attrgetter, itemgetter
from typing import Any

import numpy as np
import simpy
from simpy.events import NORMAL

from channels.aoi import AoiLog
from channels.config import NetworkConfig
from channels.encoding import ItemSizes, check_sizes
from channels.logs import COMPACT_ROWS, RowLog
from channels.models import NEVER, ChannelModel, IdealChannel, Transmission, build_channel
from channels.node import Node, PolicyHook, TupleHook
from channels.packets import Packet
from channels.topology import neighbours

ACT, SEND, DELIVER, TRAIN = 0, 1, 2, 3
PHASES = 4
_sender = itemgetter(0)
_bits = attrgetter("bits")


@contextmanager
def no_gc() -> Iterator[None]:
    """Pause the cyclic garbage collector: the simulation allocates many small acyclic
    tuples, and collector passes over the growing record lists cost about a fifth of the
    run time. Reference counting still frees everything; the previous state is restored."""
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()


class DeliveryLog(RowLog):
    """Every packet that reached a receiver, one record each."""

    __slots__ = ()
    COLUMNS = (
        "slot",
        "receiver",
        "origin",
        "sender",
        "kind",
        "seq",
        "fragment",
        "count",
        "hops",
        "bits",
        "new",
    )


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


def hearers(cfg: NetworkConfig, channel: ChannelModel) -> tuple[tuple[int, ...], ...]:
    """Who hears each node's broadcasts: its topology neighbours, or on the ideal channel
    (a central bus) every other agent."""
    n = cfg.topology.n_agents
    topo = neighbours(cfg.topology)  # checks the topology either way
    if isinstance(channel, IdealChannel):
        return tuple(tuple(r for r in range(n) if r != s) for s in range(n))
    return topo


def check_agent_sizes(n: int, sizes: list[ItemSizes]) -> None:
    """One set of message sizes per agent, each valid."""
    if len(sizes) != n:
        raise ValueError(f"sizes: {len(sizes)} agents given, topology has {n}")
    for s in sizes:
        check_sizes(s)


def horizon_steps(cfg: NetworkConfig, end_slot: int = NEVER) -> int:
    """Steps back from the current one within which tuples still count as arriving: what
    the tuple queue and the relays can still deliver, plus the propagation delay."""
    k = cfg.slots_per_step
    horizon = max(cfg.schedule.tuple_queue, cfg.routing.relay_max_age) + cfg.delay_slots // k + 2
    if end_slot != NEVER:  # a horizon longer than the run changes nothing; what it sizes
        horizon = min(horizon, end_slot // k + 2)  # (arrival counts) stays bounded
    return horizon


def tuple_store_rows(cfg: NetworkConfig, end_slot: int = NEVER) -> int:
    """Rows of a learning run's tuple store (a ring indexed by step): the horizon (what can
    still arrive, bounded by the run's length: a longer ring changes nothing) and a margin
    for the step in progress."""
    return horizon_steps(cfg, end_slot) + 2


class Network:
    """All nodes of one run, driven by a shared ``simpy.Environment``."""

    engine = "simpy"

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
        check_agent_sizes(n, sizes)
        self.cfg = cfg
        self.n = n
        self.env = env if env is not None else simpy.Environment()
        self.rng = rng
        self.k = cfg.slots_per_step
        self.channel: ChannelModel = build_channel(cfg.channel, n, rng)
        self.nbrs = hearers(cfg, self.channel)
        relay_from = relay_sources(self.nbrs, cfg.routing.prune)
        horizon = horizon_steps(cfg, end_slot)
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
        self.pending: deque[tuple[int, list[Transmission]]] = deque()
        self.due: deque[tuple[int, list[tuple[int, int, Packet]]]] = deque()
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
        self._attempts: dict[int, tuple[set[int], int]] = {}  # id(packet) -> (missing, tries)
        broadcast = (
            type(self.channel).hear in (ChannelModel.hear, IdealChannel.hear)
            and not self._has_outages
            and not self.channel.acks
            and cfg.delay_slots == 0
        )
        self._flush = self._broadcast_flusher() if broadcast else self._flush_general
        self.next_access = [self.channel.first_access(i) for i in range(n)]
        # the order in which the first accesses are scheduled: among accesses of one slot,
        # SimPy runs the earlier scheduled first, and that order decides which node draws
        # the next block of gaps first; a loaded state restores it (``access_order``)
        self.start_order = list(range(n))
        self._access_events: dict[int, simpy.Event] = {}
        # the first accesses are scheduled when the kernel starts, after any state load
        self.env.timeout(0).callbacks.append(self._start_access)

    # ------------------------------------------------------------------ processes
    def _start_access(self, _event: simpy.Event) -> None:
        env = self.env
        for i in self.start_order:
            t = self.next_access[i]
            if t < self.end_slot:
                ev = env.timeout(PHASES * t + SEND - env.now)
                ev.callbacks.append(self._on_access(i))
                self._access_events[i] = ev

    def access_order(self) -> list[int]:
        """The nodes in the order their pending accesses run (SimPy's event order; nodes
        with none left last), to schedule them again in that order after a state load."""
        eid = {id(ev): e for _, _, e, ev in self.env._queue}  # (time, priority, id, event)
        pending = {i: eid[id(ev)] for i, ev in self._access_events.items() if id(ev) in eid}
        return sorted(range(self.n), key=lambda i: (i not in pending, pending.get(i, 0), i))

    def _on_access(self, i: int) -> Callable[[simpy.Event], None]:
        """Node i's access opportunities, as the callback of one SimPy event per node that
        is scheduled again for each next access (cheaper than a process resuming on a new
        Timeout per access: this runs once per node and slot with channel access)."""
        schedule = self.env.schedule
        select = self.nodes[i].select
        gap = self.channel.gap_source(i)
        k = self.k
        budget = self.budget
        pending, due = self.pending, self.due
        payload = self.policy_payload
        next_access = self.next_access
        end_slot = self.end_slot
        flush = self._flush
        down = self._node_down[i]
        net = self

        def on_access(event: simpy.Event) -> None:
            t = next_access[i]
            if (pending and pending[0][0] < t) or (due and due[0][0] < t):
                flush(t)
            if not (down and any(a <= t < b for a, b in down)):
                pkts = select(t // k, budget, payload)
                if pkts:
                    # counted when sent; every send is resolved before anything reads these
                    net.sent_packets += len(pkts)
                    net.sent_bits += sum(map(_bits, pkts))
                    if pending and pending[-1][0] == t:
                        pending[-1][1].append((i, pkts))
                    else:
                        pending.append((t, [(i, pkts)]))
            t_next = t + gap()
            next_access[i] = t_next
            if t_next < end_slot:
                event.callbacks = [on_access]
                schedule(event, NORMAL, PHASES * (t_next - t))

        return on_access

    def flush(self, before_slot: int) -> None:
        """Resolve and deliver everything sent in slots before ``before_slot``.

        Deliveries happen at the end of their slot, and nothing reads a node's state
        between the end of a slot and the next SEND or TRAIN phase; so instead of one
        SimPy event per slot, the slot is resolved by whatever reads next (a node's
        next access, a training step, the end of the run), in slot order.
        """
        self._flush(before_slot)

    def _flush_general(self, before_slot: int) -> None:
        pending, due = self.pending, self.due
        delay = self.cfg.delay_slots
        while pending and pending[0][0] < before_slot:
            slot, txs = pending.popleft()
            heard = self._resolve(slot, txs)
            if delay:
                due.append((slot + delay, heard))
            else:
                self._deliver(slot, heard)
        while due and due[0][0] < before_slot:
            slot, heard = due.popleft()
            self._deliver(slot, heard)

    def _broadcast_flusher(self) -> Callable[[int], None]:
        """``flush`` when every neighbour hears every packet at the end of its slot (no
        channel draws, losses, acks or delay): the common case, delivered straight from
        the transmissions without the list of (sender, receiver, packet) triples, in the
        order of ``ChannelModel.hear``; a closure, as it runs at nearly every access."""
        pending = self.pending
        nbrs, k = self.nbrs, self.k
        receivers = [node.receive for node in self.nodes]
        on_policy, on_tuples = self.on_policy, self.on_tuples
        record = self._record_delivery()

        def flush(before_slot: int) -> None:
            while pending and pending[0][0] < before_slot:
                slot, txs = pending.popleft()
                if len(txs) > 1:
                    txs.sort(key=_sender)
                step = slot // k
                for sender, pkts in txs:
                    for r in nbrs[sender]:
                        receive = receivers[r]
                        for pkt in pkts:
                            new = receive(pkt, sender, step, on_policy, on_tuples)
                            kind, j, seq, frag, count, bits, hops, _ = pkt
                            record((slot, r, j, sender, kind, seq, frag, count, hops, bits, new))

        return flush

    def _record_delivery(self) -> Callable[[tuple[int, ...]], None]:
        """Where delivery rows go: the log, or a sink keeping nothing (``deque(maxlen=0)``)."""
        if self.cfg.record_deliveries:
            return self.deliveries.rows.append
        return deque(maxlen=0).append

    def _down(self, node: int, slot: int) -> bool:
        return any(a <= slot < b for a, b in self._node_down[node])

    def _resolve(self, slot: int, txs: list[Transmission]) -> list[tuple[int, int, Packet]]:
        if len(txs) > 1:
            txs.sort(key=_sender)
        heard = self.channel.hear(slot, txs, self.nbrs)
        if not isinstance(heard, list):
            heard = list(heard)
        if self._has_outages:  # receivers and links are judged when the packet arrives
            at = slot + self.cfg.delay_slots
            heard = [h for h in heard if not self._lost_to_outage(h[0], h[1], at)]
        if self.channel.acks:
            self._schedule_retransmissions(txs, heard)
        return heard

    def _lost_to_outage(self, sender: int, receiver: int, slot: int) -> bool:
        if self._down(receiver, slot):
            return True
        windows = self._link_down.get((sender, receiver))
        return bool(windows) and any(a <= slot < b for a, b in windows)  # type: ignore[union-attr]

    def _schedule_retransmissions(
        self, txs: list[Transmission], heard: list[tuple[int, int, Packet]]
    ) -> None:
        """With acks, a packet is sent again while some neighbour still lacks it."""
        got: dict[int, set[int]] = {}
        for _, r, pkt in heard:
            got.setdefault(id(pkt), set()).add(r)
        for sender, pkts in txs:
            for pkt in pkts:
                missing, tries = self._attempts.pop(id(pkt), (set(self.nbrs[sender]), 0))
                missing = missing - got.get(id(pkt), set())
                if missing and tries < self.channel.max_retries:
                    self._attempts[id(pkt)] = (missing, tries + 1)
                    self.nodes[sender].retx.append([pkt, tries + 1])

    def _deliver(self, slot: int, heard: list[tuple[int, int, Packet]]) -> None:
        step = slot // self.k
        nodes = self.nodes
        on_policy, on_tuples = self.on_policy, self.on_tuples
        record = self._record_delivery()
        for sender, r, pkt in heard:
            new = nodes[r].receive(pkt, sender, step, on_policy, on_tuples)
            kind, j, seq, frag, count, bits, hops, _ = pkt
            record((slot, r, j, sender, kind, seq, frag, count, hops, bits, new))

    # ------------------------------------------------------------------ driving
    def compact_logs(self) -> None:
        """Move the logs' recent records into compact blocks (between stretches of a run:
        it costs a conversion per record, which writing the outputs would pay anyway)."""
        self.aoi.compact(COMPACT_ROWS)
        self.deliveries.compact(COMPACT_ROWS)

    def run_slots(self, end_slot: int) -> None:
        """Advance the kernel to the end of slot ``end_slot - 1`` (network-only runs)."""
        with no_gc():
            self.env.run(until=PHASES * end_slot)
            self.flush(end_slot)

    def state_dict(
        self, log_from: tuple[int, int] = (0, 0)
    ) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        """Everything needed to continue bit-identically, between two steps (see
        ``channels.state.network_state``; ``log_from``: log rows already saved)."""
        from channels.state import network_state

        return network_state(self, log_from)

    def load_state_dict(self, st: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
        """Restore :meth:`state_dict` into a freshly built network of the same config."""
        from channels.state import load_network_state

        load_network_state(self, st, arrays)

    def availability(self, steps: int) -> list[float]:
        """Fraction of steps whose global tuple is complete at each agent."""
        if self.n == 1:
            return [1.0]
        return [node.n_complete / steps if steps else 0.0 for node in self.nodes]
