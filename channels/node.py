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
from operator import itemgetter, neg
from typing import Any

from channels.aoi import DATA_AGE, GLOBAL_AGE, POLICY_AGE, REPLAY_AGE, AoiLog, ReplayWindow
from channels.config import AlternateScheduleConfig, RoutingConfig, ScheduleConfig
from channels.encoding import ItemSizes
from channels.intervals import IntervalSet, Run
from channels.packets import DATA, POLICY, Packet, new_packet

_COUNT_SLACK = 64  # steps between two clean-ups of the arrival-count ring
_PLUS_ONE = bytes(range(1, 256)) + b"\xff"  # translate table: count + 1
_BYTE_COUNTS_MAX = 256  # agents up to which arrival counts (<= n - 1) fit in a byte
_FULL = "full"  # the next packet does not fit in what is left of the budget
_INF = float("inf")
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
        self.relay_newest_first = routing.relay_order != "fifo"  # within one origin
        self.relay_share = routing.relay_share
        self.relay_from = relay_from if self.flooding else frozenset()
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
        # relay_pol and relay_stamps are kept in order of (last) arrival: the freshest last
        self.relay_pol: dict[int, list[Any]] = {}  # origin -> [version, snapshot, arrival, hops]
        self.relay_tx: list[Any] | None = None  # [origin, version, next fragment, snapshot, hops]
        self.last_relayed = nid
        self.last_relayed_data = nid
        self.relay_data: dict[int, IntervalSet] = {}
        self.relay_stamps: dict[int, list[int]] = {}  # origin -> [first, last arrival, newest]
        self.relay_floor = -1  # at most every relay_stamps[j][2] (see _pick_relay_data)
        self.relay_hops: dict[int, int] = {}
        self.arrivals = 0
        # knowledge
        self.pol_have = [-1] * n
        self.pol_partial: dict[int, list[int]] = {}
        self.data_max = [-1] * n
        self.data_have: list[IntervalSet] = [IntervalSet() for _ in range(n)]
        self.peers = [k for k in range(n) if k != nid]  # whose tuples a global tuple needs
        # how many peers' tuples of each step in the horizon have arrived, in a ring indexed
        # by step mod its length (n > 2; with two agents each new tuple of the peer
        # completes its step); slots of steps below ``count_floor`` are stale. Bytes (so
        # that a run of steps is counted with one ``translate``) while counts fit in one.
        size = horizon + 2 + _COUNT_SLACK if n > 2 else 0
        self._byte_counts = n <= _BYTE_COUNTS_MAX
        self.peer_count: bytearray | list[int] = (
            bytearray(size) if self._byte_counts else [0] * size
        )
        self.count_floor = 0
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
        if self.has_tuples and self.own_upto <= step:  # own tuples up to this step wait
            self.own_queue.add_top(self.own_upto, step + 1, step + 1 - self.queue_cap)
            self.own_upto = step + 1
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
                pkt, next_bits = got  # type: ignore[misc]
                out.append(pkt)
                room -= pkt.bits
                if not next_bits:
                    self.phase, self.batch_left = DATA, self.batch
                elif next_bits > room:
                    return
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
                pkt, next_bits = got  # type: ignore[misc]
                if next_bits > room - pkt.bits:
                    out.append(pkt)
                    return
            else:
                got = self._data_packet(step, room, 1 << 62)
                if got is None or got is _FULL:
                    return
                pkt = got  # type: ignore[assignment]
            out.append(pkt)
            room -= pkt.bits

    def _policy_packet(
        self, step: int, room: float, payload: Callable[[int], Any] | None
    ) -> tuple[Packet, int] | str | None:
        """The next fragment of the current or a new policy unit, with the size of the
        fragment after it (0 when the unit is complete), so that a caller can stop when it
        would not fit instead of asking again; ``_FULL`` when the fragment does not fit."""
        unit = self.pol_unit
        if unit is None:
            own_ok = self._own_policy_ready(step)
            relay_pol = self.relay_pol
            if not own_ok and not relay_pol:
                return None
            if relay_pol and (not own_ok or self._prefer_relay(self.counts[0], self.counts[1])):
                # an entry is [version, snapshot, arrival, hops]: one arrival per version
                unit = self._pick(relay_pol, 2, 0, self.last_relayed)
                if self.frag_bits_of[unit][0] > room:
                    return _FULL
                v, snap, _arrival, hops = relay_pol.pop(unit)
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
            frags = self.frag_bits
            f = self.tx_frag
            bits = frags[f]
            if bits > room:
                return _FULL
            nfrag = self.nfrag
            pkt = new_packet((POLICY, self.id, self.tx_version, f, nfrag, bits, 1, self.tx_payload))
            f += 1
            self.tx_frag = f
            if f < nfrag:
                return pkt, frags[f]
            self.last_sent_version = self.tx_version
            self.tx_version = -1
            self.tx_payload = None
            self.pol_unit = None
            return pkt, 0
        tx = self.relay_tx
        j, v, f, snap, hops = tx  # type: ignore[misc]
        frags = self.frag_bits_of[j]
        bits = frags[f]
        if bits > room:
            return _FULL
        nfrag = len(frags)
        pkt = new_packet((POLICY, j, v, f, nfrag, bits, hops, snap))
        f += 1
        if f < nfrag:
            tx[2] = f  # type: ignore[index]
            return pkt, frags[f]
        self.relay_tx = None
        self.pol_unit = None
        return pkt, 0

    def _pick(self, table: dict[int, list[Any]], first: int, newest: int, prev: int) -> int:
        """Which origin's relayed item goes next, by ``routing.relay_order``.

        ``table`` is ``relay_pol`` or ``relay_stamps``, in order of last arrival;
        ``table[j][first]`` and ``table[j][newest]`` are the first arrival and the newest
        version or step of what waits for origin j. ``freshest`` takes the most recent
        arrival (a newer version of an origin replaces the older one and counts as a new
        arrival, so no origin starves), ``fifo`` the earliest, ``newest_version`` the
        highest version/step (near origins win; far ones can starve), ``round_robin`` the
        origins in turn after ``prev``.

        Arrival stamps are unique (one counter per node), and so are (newest, -j), so the
        extremes below have no ties; they scan in C (``zip``/``map``), which matters on
        large graphs where dozens of origins wait.
        """
        order = self.relay_order
        if order == "freshest":
            return next(reversed(table))
        entries = table.values()
        if order == "fifo":
            return min(zip(map(itemgetter(first), entries), table, strict=True))[1]
        if order == "newest_version":
            return -max(zip(map(itemgetter(newest), entries), map(neg, table), strict=True))[1]
        n = self.n
        return min(table, key=lambda j: (j - prev - 1) % n)

    def _data_packet(self, step: int, room: float, limit: int) -> Packet | str | None:
        own_ok = bool(self.own_queue._a)
        origin = self._pick_relay_data(step) if self.flooding and self.relay_data else None
        if origin is None and not own_ok:
            return None
        if origin is not None and (
            not own_ok or self._prefer_relay(self.counts[2], self.counts[3])
        ):
            pending = self.relay_data[origin]
            hops = self.relay_hops.get(origin, 1) + 1
            newest = self.relay_newest_first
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
        k = limit
        if room != _INF:
            fit = int((room - self.header) // tb)
            if fit < k:
                k = fit
        if k <= 0:
            return _FULL
        run = pending.take_newest(k) if newest else pending.take_oldest(k)
        assert run is not None
        a, b = run
        if relay:
            self.counts[3] += b - a
            self.last_relayed_data = origin
            if not pending._a:
                del self.relay_data[origin]
                del self.relay_stamps[origin]
            else:
                top = self.relay_stamps[origin][2] = pending._b[-1] - 1
                if top < self.relay_floor:
                    self.relay_floor = top
        else:
            self.counts[2] += b - a
        return new_packet((DATA, origin, a, 0, b - a, self.header + (b - a) * tb, hops, None))

    def _pick_relay_data(self, step: int) -> int | None:
        """The origin whose relayed tuples go next (stale ones are dropped on the way).

        ``relay_stamps[j][2]`` is always the newest step waiting for j, and
        ``relay_floor`` at most the least of those: only when that bound is stale are
        the origins scanned, the bound then made exact again.
        """
        rd = self.relay_data
        stamps = self.relay_stamps
        lo = step - self.relay_max_age
        if self.relay_floor < lo:
            floor = min(map(itemgetter(2), stamps.values()), default=lo)
            if floor < lo:
                for j in [j for j, stamp in stamps.items() if stamp[2] < lo]:
                    del rd[j]
                    del stamps[j]
                floor = lo
            self.relay_floor = floor
        while rd:
            best = self._pick(stamps, 0, 2, self.last_relayed_data)
            pending = rd[best]
            pending.discard_below(lo)
            if pending._a:
                return best
            del rd[best]
            del stamps[best]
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
        """Take in one packet; True when it brought something new.

        Under flooding many receptions are repeats, so the checks that reject one come
        first and change nothing.
        """
        kind, j, seq, frag, count, _bits, hops, payload = pkt
        if j == self.id:
            return False
        if kind == POLICY:
            if seq <= self.pol_have[j]:
                return False
            part = self.pol_partial.get(j)
            if part is None or seq > part[0]:
                part = [seq, 0]
                self.pol_partial[j] = part
            elif seq < part[0]:
                return False
            bit = 1 << frag
            mask = part[1]
            if mask & bit:
                return False
            mask |= bit
            part[1] = mask
            if mask == (1 << count) - 1:
                del self.pol_partial[j]
                self.pol_have[j] = seq
                if sender in self.relay_from:
                    # store-and-forward the complete version, freshest replaces older
                    self.arrivals += 1
                    relay_pol = self.relay_pol
                    relay_pol.pop(j, None)  # to the end: kept in order of arrival
                    relay_pol[j] = [seq, payload, self.arrivals, hops]
                self._aoi.append((step, self.id, j, POLICY_AGE, seq))
                if on_policy is not None:
                    on_policy(self.id, j, seq, payload, step)
            return True
        lo = step - self.horizon
        b = seq + count
        if b <= lo:
            return False
        data_have = self.data_have
        have = data_have[j]
        ends = have._b
        if ends and b <= ends[-1] and seq >= have._a[-1]:
            return False  # inside the top run: nothing new
        new = have.add(seq if seq > lo else lo, b)
        if not new:
            return False
        if len(have._a) > 64:
            have.discard_below(lo)
        if sender in self.relay_from:
            arrival = self.arrivals = self.arrivals + 1
            pending = self.relay_data.get(j)
            stamps = self.relay_stamps
            if pending is None:
                pending = self.relay_data[j] = IntervalSet()
                stamp = stamps[j] = [arrival, arrival, -1]
            else:
                stamp = stamps[j] = stamps.pop(j)  # to the end: kept in order of last arrival
            for a2, b2 in new:
                pending.add(a2, b2)
            stamp[1] = arrival
            top = stamp[2] = pending._b[-1] - 1  # only grows for an origin already waiting
            if top < self.relay_floor:
                self.relay_floor = top
            self.relay_hops[j] = hops
        newest = new[-1][1] - 1
        if newest > self.data_max[j]:
            self.data_max[j] = newest
            self._aoi.append((step, self.id, j, DATA_AGE, newest))
        if self.n > 2:
            complete = self._count_arrivals(new, lo)
            if not complete:
                return True
        else:
            complete = new
        self._complete(complete, step, on_tuples)
        return True

    def _count_arrivals(self, new: list[Run], lo: int) -> list[Run]:
        """Count one more peer for each step of ``new``; return the steps now complete.

        Each (peer, step) is counted once: ``new`` holds only steps not held before, and
        steps below the horizon ``lo`` are neither added nor counted. So a step is complete
        when its count reaches the number of peers: O(len(new)) per reception, instead of
        intersecting the new runs with every other peer's tuples (O(D) per reception,
        O(D^3) per step when D agents hear everyone).
        """
        cnt = self.peer_count
        size = len(cnt)
        if lo >= self.count_floor + _COUNT_SLACK:  # free the slots below the horizon
            self._zero_slots(self.count_floor, lo)
            self.count_floor = lo
        need = self.n - 1
        small = self._byte_counts
        done: list[Run] = []
        for a, b in new:
            i = a % size
            while a < b:  # at most two pieces: the ring may wrap
                j = i + b - a
                if j > size:
                    j = size
                seg: Any = cnt[i:j].translate(_PLUS_ONE) if small else [c + 1 for c in cnt[i:j]]
                cnt[i:j] = seg
                if need in seg:
                    for k, c in enumerate(seg):
                        if c == need:
                            m = a + k
                            if done and done[-1][1] == m:
                                done[-1] = (done[-1][0], m + 1)
                            else:
                                done.append((m, m + 1))
                a += j - i
                i = 0
        return done

    def _zero_slots(self, first: int, stop: int) -> None:
        cnt = self.peer_count
        size = len(cnt)
        zero = bytearray if isinstance(cnt, bytearray) else lambda k: [0] * k
        if stop - first >= size:
            cnt[:] = zero(size)
            return
        i, j = first % size, stop % size
        if i < j:
            cnt[i:j] = zero(j - i)
        else:
            cnt[i:] = zero(size - i)
            cnt[:j] = zero(j)

    def rebuild_peer_count(self) -> None:
        """Recompute the arrival counts from the received tuples (after loading a state).

        ``lo`` below is at most the horizon of the step the state was taken at: steps
        between the two come back as stale counts, which are never counted again and are
        zeroed when the horizon moves on.
        """
        if self.n <= 2:
            return
        cnt = self.peer_count
        cnt[:] = bytearray(len(cnt)) if isinstance(cnt, bytearray) else [0] * len(cnt)
        top = max((h._b[-1] for h in self.data_have if h._b), default=0)
        lo = max(0, top - self.horizon - 1)
        for k in self.peers:
            for a, b in self.data_have[k].intersect_run(lo, top):
                for m in range(a, b):
                    cnt[m % len(cnt)] += 1
        self.count_floor = lo

    def _complete(self, runs: list[Run], step: int, on_tuples: TupleHook | None) -> None:
        for a, b in runs:
            self.n_complete += b - a
        top = runs[-1][1] - 1
        if top > self.global_max:
            self.global_max = top
            self._aoi.append((step, self.id, -1, GLOBAL_AGE, top))
        oldest = self.replay.push(runs)
        if oldest is not None:
            self._aoi.append((step, self.id, -1, REPLAY_AGE, oldest))
        if on_tuples is not None:
            on_tuples(self.id, runs, step)
