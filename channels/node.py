"""One agent's network stack: what it knows, what waits to be sent, and what it sends.

A node holds

* its own policy transfer (non-preemptive: the version is snapshotted at its first
  fragment and sent to completion before the next version starts) and its queue of own
  tuples (steps not yet sent, bounded, newest-first by default);
* relay buffers (flooding): for each origin the not yet forwarded fragments of the
  freshest version it has seen, and the not yet forwarded tuple steps;
* its knowledge: the newest complete policy version of every origin, the partial version
  being reassembled (older partial versions are dropped), the tuple steps received per
  origin, and from those the complete global tuples and their replay window.

Own items are produced lazily: at step n the node's policy version is n and its tuples
are those of steps <= n, so the node costs nothing between its transmissions.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from channels.aoi import DATA_AGE, GLOBAL_AGE, POLICY_AGE, REPLAY_AGE, AoiLog, ReplayWindow
from channels.config import AlternateScheduleConfig, RoutingConfig, ScheduleConfig
from channels.encoding import ItemSizes
from channels.intervals import IntervalSet, Run
from channels.packets import DATA, POLICY, Packet

_FULL = "full"  # the next packet does not fit in what is left of the budget
PolicyHook = Callable[[int, int, int, Any, int], None]
TupleHook = Callable[[int, list[Run], int], None]


class Node:
    """State and behaviour of agent ``nid``'s network stack."""

    def __init__(
        self,
        nid: int,
        sizes: list[ItemSizes],
        schedule: ScheduleConfig,
        routing: RoutingConfig,
        *,
        source: bool,
        relay_from: frozenset[int],
        horizon: int,
        replay_capacity: int,
        log: AoiLog,
    ) -> None:
        n = len(sizes)
        self.id = nid
        self.n = n
        self.sizes = sizes
        self.tuple_bits = [s.tuple_bits for s in sizes]
        self.header = sizes[nid].header
        own = sizes[nid]
        self.frag_bits = own.fragment_bits()
        self.frag_bits_of = [s.fragment_bits() for s in sizes]
        self.nfrag = len(self.frag_bits)
        self.source = source
        self.has_tuples = source and own.tuple_values > 0
        # schedule
        self.alternate = isinstance(schedule, AlternateScheduleConfig)
        self.batch = schedule.tuples_per_batch if self.alternate else 0
        self.share = 0.0 if self.alternate else schedule.policy_share  # type: ignore[attr-defined]
        self.newest_first = schedule.tuple_order == "newest"
        self.queue_cap = schedule.tuple_queue
        # routing
        self.flooding = routing.kind == "flooding"
        self.relay_order = routing.relay_order
        self.relay_share = routing.relay_share
        self.relay_from = relay_from
        self.relay_max_age = routing.relay_max_age
        self.horizon = horizon
        # own traffic
        self.tx_version = -1
        self.tx_frag = 0
        self.tx_payload: Any = None
        self.last_sent_version = -1
        self.own_queue = IntervalSet()
        self.own_upto = 0
        # relay buffers
        self.relay_pol: dict[int, list[Any]] = {}  # origin -> [version, snapshot, arrival, hops]
        self.relay_tx: list[Any] | None = None  # [origin, version, next fragment, snapshot, hops]
        self.last_relayed = nid
        self.last_relayed_data = nid
        self.relay_data: dict[int, IntervalSet] = {}
        self.relay_stamps: dict[int, list[int]] = {}  # origin -> [first, last arrival, newest]
        self.relay_hops: dict[int, int] = {}
        self.arrivals = 0
        # knowledge
        self.pol_have = [-1] * n
        self.pol_partial: dict[int, list[int]] = {}
        self.data_max = [-1] * n
        self.data_have: list[IntervalSet] = [IntervalSet() for _ in range(n)]
        self.global_max = -1
        self.n_complete = 0
        self.replay = ReplayWindow(replay_capacity)
        self.log = log
        self._aoi = log.rows  # appended to directly on the hot path
        # schedule state
        self.phase = POLICY
        self.batch_left = self.batch
        self.pol_unit: int | None = None  # -1: own transfer, j >= 0: relaying origin j
        self.share_acc = 0.0
        self.counts = [0, 0, 0, 0]  # own policy units, relayed policy units, own tuples, relayed
        self.retx: list[list[Any]] = []

    # ------------------------------------------------------------------ what is waiting
    def _refresh_own(self, step: int) -> None:
        if self.has_tuples and self.own_upto <= step:
            self.own_queue.add(self.own_upto, step + 1)
            self.own_upto = step + 1
            self.own_queue.discard_below(step + 1 - self.queue_cap)

    def _own_policy_ready(self, step: int) -> bool:
        return (
            self.nfrag > 0
            and self.source
            and (self.tx_version >= 0 or step > self.last_sent_version)
        )

    def _policy_ready(self, step: int) -> bool:
        return self.pol_unit is not None or self._own_policy_ready(step) or bool(self.relay_pol)

    def _data_ready(self, step: int) -> bool:
        return bool(self.own_queue) or (self.flooding and self._pick_relay_data(step) is not None)

    def _prefer_relay(self, own_count: int, relay_count: int) -> bool:
        return relay_count < self.relay_share * (own_count + relay_count + 1)

    # ------------------------------------------------------------------ choosing packets
    def select(
        self, step: int, budget: float, payload: Callable[[int], Any] | None
    ) -> list[Packet]:
        """The packets this node sends in a slot of ``step`` with ``budget`` bits."""
        self._refresh_own(step)
        out: list[Packet] = []
        room = budget
        if self.retx:
            keep = []
            for entry in self.retx:
                pkt = entry[0]
                if pkt.bits <= room:
                    out.append(pkt)
                    room -= pkt.bits
                else:
                    keep.append(entry)
            self.retx = keep
        if self.alternate:
            self._fill_alternate(step, room, out, payload)
        else:
            self._fill_share(step, room, out, payload)
        return out

    def _fill_alternate(
        self, step: int, room: float, out: list[Packet], payload: Callable[[int], Any] | None
    ) -> None:
        while True:
            if self.phase == POLICY:
                got = self._policy_packet(step, room, payload)
                if got is _FULL:
                    return
                if got is None:
                    if not self._data_ready(step):
                        return
                    self.phase, self.batch_left = DATA, self.batch
                    continue
                pkt, done = got  # type: ignore[misc]
                out.append(pkt)
                room -= pkt.bits
                if done:
                    self.phase, self.batch_left = DATA, self.batch
            else:
                got = self._data_packet(step, room, self.batch_left)
                if got is _FULL:
                    return
                if got is None:
                    if not self._policy_ready(step):
                        return
                    self.phase = POLICY
                    continue
                out.append(got)  # type: ignore[arg-type]
                room -= got.bits  # type: ignore[union-attr]
                self.batch_left -= got.count  # type: ignore[union-attr]
                if self.batch_left <= 0:
                    self.phase = POLICY

    def _fill_share(
        self, step: int, room: float, out: list[Packet], payload: Callable[[int], Any] | None
    ) -> None:
        self.share_acc += self.share
        want = POLICY if self.share_acc >= 1.0 - 1e-12 else DATA
        if want == POLICY:
            self.share_acc -= 1.0
        if want == POLICY and not self._policy_ready(step):
            want = DATA
        elif want == DATA and not self._data_ready(step):
            want = POLICY
        while True:
            if want == POLICY:
                got = self._policy_packet(step, room, payload)
                if got is None or got is _FULL:
                    return
                pkt = got[0]  # type: ignore[index]
            else:
                got = self._data_packet(step, room, 1 << 62)
                if got is None or got is _FULL:
                    return
                pkt = got  # type: ignore[assignment]
            out.append(pkt)
            room -= pkt.bits

    def _policy_packet(
        self, step: int, room: float, payload: Callable[[int], Any] | None
    ) -> tuple[Packet, bool] | str | None:
        unit = self.pol_unit
        if unit is None:
            own_ok = self._own_policy_ready(step)
            relay_ok = bool(self.relay_pol)
            if not own_ok and not relay_ok:
                return None
            if relay_ok and (not own_ok or self._prefer_relay(self.counts[0], self.counts[1])):
                stamps = {j: [e[2], e[2], e[0]] for j, e in self.relay_pol.items()}
                unit = self._pick(stamps, self.last_relayed)
                if self.frag_bits_of[unit][0] > room:
                    return _FULL
                v, snap, _arrival, hops = self.relay_pol.pop(unit)
                self.relay_tx = [unit, v, 0, snap, hops + 1]
                self.last_relayed = unit
                self.counts[1] += 1
            else:
                if self.frag_bits[0] > room:  # snapshot only when the first fragment leaves
                    return _FULL
                unit = -1
                self.counts[0] += 1
            self.pol_unit = unit
        if unit == -1:
            if self.tx_version < 0:
                self.tx_version = step
                self.tx_frag = 0
                self.tx_payload = payload(self.id) if payload is not None else None
            bits = self.frag_bits[self.tx_frag]
            if bits > room:
                return _FULL
            pkt = Packet(
                POLICY, self.id, self.tx_version, self.tx_frag, self.nfrag, bits, 1, self.tx_payload
            )
            self.tx_frag += 1
            if self.tx_frag == self.nfrag:
                self.last_sent_version = self.tx_version
                self.tx_version = -1
                self.tx_payload = None
                self.pol_unit = None
                return pkt, True
            return pkt, False
        j, v, f, snap, hops = self.relay_tx  # type: ignore[misc]
        frags = self.frag_bits_of[j]
        bits = frags[f]
        if bits > room:
            return _FULL
        pkt = Packet(POLICY, j, v, f, len(frags), bits, hops, snap)
        if f + 1 == len(frags):
            self.relay_tx = None
            self.pol_unit = None
            return pkt, True
        self.relay_tx[2] = f + 1  # type: ignore[index]
        return pkt, False

    def _pick(self, stamps: dict[int, list[int]], last: int) -> int:
        """Which origin's relayed item goes next, by ``routing.relay_order``.

        ``stamps[j] = [first arrival, last arrival, newest version or step]`` of what waits
        for origin j. ``freshest`` takes the most recent arrival (a newer version of an
        origin replaces the older one and counts as a new arrival, so no origin starves),
        ``fifo`` the earliest, ``newest_version`` the highest version/step (near origins
        win; far ones can starve), ``round_robin`` the origins in turn after ``last``.
        """
        order = self.relay_order
        if order == "freshest":
            return max(stamps, key=lambda j: stamps[j][1])
        if order == "fifo":
            return min(stamps, key=lambda j: stamps[j][0])
        if order == "newest_version":
            return max(stamps, key=lambda j: (stamps[j][2], -j))
        n = self.n
        return min(stamps, key=lambda j: (j - last - 1) % n)

    def _data_packet(self, step: int, room: float, limit: int) -> Packet | str | None:
        own_ok = bool(self.own_queue)
        origin = self._pick_relay_data(step) if self.flooding and self.relay_data else None
        if origin is None and not own_ok:
            return None
        if origin is not None and (
            not own_ok or self._prefer_relay(self.counts[2], self.counts[3])
        ):
            pending = self.relay_data[origin]
            hops = self.relay_hops.get(origin, 1) + 1
            newest = self.relay_order != "fifo"  # within an origin: newest steps first
            relay = True
        else:
            origin, pending, hops, newest, relay = (
                self.id,
                self.own_queue,
                1,
                self.newest_first,
                False,
            )
        tb = self.tuple_bits[origin]
        fit = int((room - self.header) // tb) if room != float("inf") else limit
        k = min(limit, fit)
        if k <= 0:
            return _FULL
        run = pending.take_newest(k) if newest else pending.take_oldest(k)
        assert run is not None
        a, b = run
        if relay:
            self.counts[3] += b - a
            self.last_relayed_data = origin
            if not pending:
                del self.relay_data[origin]
                del self.relay_stamps[origin]
            else:
                self.relay_stamps[origin][2] = pending._b[-1] - 1
        else:
            self.counts[2] += b - a
        return Packet(DATA, origin, a, 0, b - a, self.header + (b - a) * tb, hops)

    def _pick_relay_data(self, step: int) -> int | None:
        """The origin whose relayed tuples go next (stale ones are dropped on the way)."""
        rd = self.relay_data
        lo = step - self.relay_max_age
        for j in [j for j, pending in rd.items() if pending._b[-1] <= lo]:
            del rd[j]
            del self.relay_stamps[j]
        while rd:
            best = self._pick(self.relay_stamps, self.last_relayed_data)
            pending = rd[best]
            pending.discard_below(lo)
            if pending:
                return best
            del rd[best]
            del self.relay_stamps[best]
        return None

    # ------------------------------------------------------------------ receiving
    def receive(
        self,
        pkt: Packet,
        sender: int,
        step: int,
        on_policy: PolicyHook | None,
        on_tuples: TupleHook | None,
    ) -> bool:
        """Take in one packet; True when it brought something new."""
        j = pkt.origin
        if j == self.id:
            return False
        relay = self.flooding and sender in self.relay_from
        if pkt.kind == POLICY:
            v = pkt.seq
            if v <= self.pol_have[j]:
                return False
            part = self.pol_partial.get(j)
            if part is None or v > part[0]:
                part = [v, 0]
                self.pol_partial[j] = part
            elif v < part[0]:
                return False
            bit = 1 << pkt.frag
            if part[1] & bit:
                return False
            part[1] |= bit
            if part[1] == (1 << pkt.count) - 1:
                del self.pol_partial[j]
                self.pol_have[j] = v
                if relay:  # store-and-forward the complete version, freshest replaces older
                    self.arrivals += 1
                    self.relay_pol[j] = [v, pkt.payload, self.arrivals, pkt.hops]
                self._aoi.append((step, self.id, j, POLICY_AGE, v))
                if on_policy is not None:
                    on_policy(self.id, j, v, pkt.payload, step)
            return True
        lo = step - self.horizon
        a, b = pkt.seq, pkt.seq + pkt.count
        if b <= lo:
            return False
        have = self.data_have[j]
        new = have.add(max(a, lo), b)
        if not new:
            return False
        if len(have._a) > 64:
            have.discard_below(lo)
        if relay:
            self.arrivals += 1
            pending = self.relay_data.get(j)
            if pending is None:
                pending = self.relay_data[j] = IntervalSet()
                self.relay_stamps[j] = [self.arrivals, self.arrivals, -1]
            pending.update(new)
            stamp = self.relay_stamps[j]
            stamp[1] = self.arrivals
            stamp[2] = pending._b[-1] - 1
            self.relay_hops[j] = pkt.hops
        newest = new[-1][1] - 1
        if newest > self.data_max[j]:
            self.data_max[j] = newest
            self._aoi.append((step, self.id, j, DATA_AGE, newest))
        complete = new
        if self.n > 2:
            for k in range(self.n):
                if k == j or k == self.id:
                    continue
                other = self.data_have[k]
                complete = [r for a2, b2 in complete for r in other.intersect_run(a2, b2)]
                if not complete:
                    break
        if complete:
            self._complete(complete, step, on_tuples)
        return True

    def _complete(self, runs: list[Run], step: int, on_tuples: TupleHook | None) -> None:
        for a, b in runs:
            self.n_complete += b - a
        top = runs[-1][1] - 1
        if top > self.global_max:
            self.global_max = top
            self._aoi.append((step, self.id, -1, GLOBAL_AGE, top))
        before = self.replay.oldest()
        self.replay.push(runs)
        after = self.replay.oldest()
        if after != before and after is not None:
            self._aoi.append((step, self.id, -1, REPLAY_AGE, after))
        if on_tuples is not None:
            on_tuples(self.id, runs, step)
