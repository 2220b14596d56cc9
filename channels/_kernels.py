"""The compiled slot engine's kernels (numba): the logic of ``channels.node`` and of the
broadcast flusher in ``channels.network``, on arrays.

Every function here mirrors a method of ``Node`` (named in its docstring) step for step,
so that both engines give the same logs bit for bit; ``tests/parity/test_compiled_engine.py``
checks that on many scenarios. The state layout is described in ``channels.compiled``.

Sets of steps are kept differently from the SimPy engine (same contents, other form):

* what has arrived from each origin, and the relay buffers of tuples, are rings indexed by
  step mod ``R`` (``R`` > horizon) that hold the step itself where it is a member: an
  entry left from an older step simply does not match, so nothing is ever cleared, and
  the steps of one origin lie side by side in memory;
* the own tuple queue and the replay window are rings of runs ``[a, b)``.

Speed: numba counts the references to each array handed to a compiled function, an atomic
operation per array and call, which took most of the time when every reception was such
a call. The per-access and per-reception functions are therefore compiled without that
bookkeeping (``_nrt=False``; they never allocate) and the small helpers are inlined. Only
``run`` allocates: it grows the buffers it returns.
"""

from __future__ import annotations

import numpy as np
from numba import njit

# ---------------------------------------------------------------- per-node fields of S
TXV = 0  # own policy version being sent (-1: none)
TXF = 1  # its next fragment
LSV = 2  # last own version sent completely
OWN_UPTO = 3  # own tuples of steps < this are queued
ARRIVALS = 4  # arrival stamp counter
GMAX = 5  # newest complete global tuple
NCOMP = 6  # complete global tuples
PHASE = 7  # alternate schedule: POLICY or DATA
BLEFT = 8  # tuples left in the current batch
UNIT = 9  # policy unit being sent: NO_UNIT, -1 own, j >= 0 relaying origin j
C0 = 10  # counts: own policy units, relayed policy units, own tuples, relayed tuples
C1 = 11
C2 = 12
C3 = 13
RT_J = 14  # relayed policy transfer: origin, version, next fragment, hops
RT_V = 15
RT_F = 16
RT_H = 17
LAST_REL = 18  # last relayed policy origin (round robin)
LAST_REL_D = 19  # last relayed tuple origin
RFLOOR = 20  # at most every ST_TOP of a waiting origin
RP_N = 21  # origins with a policy waiting to be relayed
RD_N = 22  # origins with tuples waiting to be relayed
OQ_HEAD = 23  # own queue: ring of runs
OQ_LEN = 24
RW_HEAD = 25  # replay window: ring of runs [a, b, id]
RW_LEN = 26
RW_SIZE = 27
RW_NEXT = 28
RW_OLDEST = 29  # -1: none yet
MD_HEAD = 30  # replay window: increasing starts of runs after the first (sliding minimum)
MD_LEN = 31
GB_LEN = 32  # gaps left in the node's block
NEXT = 33  # slot of the next access
EID = 34  # order of the access among those of the same slot (SimPy's event order)
NODE_FIELDS = 35

# ------------------------------------------------------- per (node, origin) fields of P
POL_HAVE = 0  # newest complete version (-1: none)
PART_V = 1  # version being reassembled (-1: none)
PART_M = 2  # its fragments, as a bit mask
DMAX = 3  # newest tuple step
RP_HAS = 4  # a complete version waits to be relayed: version, arrival, hops
RP_V = 5
RP_ARR = 6
RP_HOPS = 7
RD_HAS = 8  # tuples wait to be relayed: lower bound of their steps, stamps
PEND_LO = 9
ST_FIRST = 10
ST_LAST = 11
ST_TOP = 12  # the newest waiting step (exact)
RHOPS = 13  # hops of the last relayed tuple run received (default 1)
PCNT = 14  # how many tuples wait to be relayed
PAIR_FIELDS = 15

# ----------------------------------------------------------------- config C (int64)
C_N = 0
C_K = 1  # slots per step
C_ALT = 2  # alternate schedule (else share)
C_BATCH = 3
C_NEWEST = 4  # own tuples newest first
C_QCAP = 5
C_FLOOD = 6
C_ORDER = 7  # relay order: 0 freshest, 1 fifo, 2 newest_version, 3 round_robin
C_RNEWEST = 8  # relayed tuples of one origin newest first
C_RMAXAGE = 9
C_HORIZON = 10
C_GAPMODE = 11  # 0: every slot, 1: drawn gaps, 2: never
C_RECORD = 12
C_REPCAP = 13
C_TXBOUND = 14  # the most packets one select can send
C_ALOHA = 15  # 0: broadcast, 1: slotted ALOHA, 2: slotted ALOHA with full duplex
C_ERASURE = 16  # the erasure channel (no acks): losses drawn from the network's generator
C_FIELDS = 17
# config CF (float64)
CF_BUDGET = 0
CF_RSHARE = 1
CF_SHARE = 2
CF_Q = 3  # erasure: delivery probability per packet and neighbour
CF_FIELDS = 4
# globals G
G_EID = 0  # event order counter
G_PACKETS = 1
G_BITS = 2
G_FIELDS = 3

POLICY = 0
DATA = 1
NO_UNIT = -2
NONE = 0
FULL = 1
PKT = 2
NEVER = 1 << 62
BIG_LIMIT = 1 << 62

DONE = 0
NEED_GAPS = 1
GROW_REPLAY = 2

TX_FIELDS = 8  # sender, kind, origin, seq, frag, count, bits, hops


@njit(cache=True, inline="always")
def _prefer_relay(own_count: int, relay_count: int, share: float) -> bool:
    return relay_count < share * (own_count + relay_count + 1)


@njit(cache=True, inline="always")
def _pick(P, i, n, order, has_f, fresh_f, fifo_f, newest_f, prev):  # type: ignore[no-untyped-def]
    """``Node._pick``: the waiting origin that goes next by the relay order."""
    best = -1
    bv = 0
    for j in range(n):
        if P[i, j, has_f] == 0:
            continue
        if order == 0:
            v = P[i, j, fresh_f]
            if best < 0 or v > bv:
                best, bv = j, v
        elif order == 1:
            v = P[i, j, fifo_f]
            if best < 0 or v < bv:
                best, bv = j, v
        elif order == 2:
            v = P[i, j, newest_f]
            if best < 0 or v > bv:  # ties: the lowest origin, as max of (v, -j)
                best, bv = j, v
        else:
            v = ((j - prev - 1) % n + n) % n
            if best < 0 or v < bv:
                best, bv = j, v
    return best


@njit(cache=True, inline="always")
def _own_policy_ready(i, step, S, NF, SRC):  # type: ignore[no-untyped-def]
    return NF[i] > 0 and SRC[i] != 0 and (S[i, TXV] >= 0 or step > S[i, LSV])


@njit(cache=True, inline="always")
def _policy_ready(i, step, S, NF, SRC):  # type: ignore[no-untyped-def]
    return S[i, UNIT] != NO_UNIT or _own_policy_ready(i, step, S, NF, SRC) or S[i, RP_N] > 0


@njit(cache=True, inline="always")
def _delete_relay_data(S, P, PB, i, j):  # type: ignore[no-untyped-def]
    """Drop origin j's relay buffer, members and all (a later buffer starts empty)."""
    R = PB.shape[2] - 1  # rings have a power-of-two length: & R is mod length
    lo = P[i, j, PEND_LO]
    if P[i, j, PCNT] > 0:
        for m in range(lo if lo > 0 else 0, P[i, j, ST_TOP] + 1):
            if PB[i, j, m & R] == m:
                PB[i, j, m & R] = -1
    P[i, j, PCNT] = 0
    P[i, j, RD_HAS] = 0
    S[i, RD_N] -= 1


@njit(cache=True, inline="always")
def _discard_below(P, PB, i, j, lo):  # type: ignore[no-untyped-def]
    """``IntervalSet.discard_below`` on origin j's relay buffer."""
    R = PB.shape[2] - 1  # rings have a power-of-two length: & R is mod length
    first = P[i, j, PEND_LO]
    if first >= lo:
        return
    for m in range(first if first > 0 else 0, lo):
        if PB[i, j, m & R] == m:
            PB[i, j, m & R] = -1
            P[i, j, PCNT] -= 1
    P[i, j, PEND_LO] = lo


@njit(cache=True, _nrt=False)
def _pick_relay_data(i, step, S, P, PB, C):  # type: ignore[no-untyped-def]
    """``Node._pick_relay_data``: the origin whose relayed tuples go next, or -1."""
    n = C[C_N]
    lo = step - C[C_RMAXAGE]
    if S[i, RFLOOR] < lo:
        floor = lo
        first = True
        for j in range(n):
            if P[i, j, RD_HAS] != 0:
                top = P[i, j, ST_TOP]
                if first or top < floor:
                    floor = top
                    first = False
        if floor < lo:
            for j in range(n):
                if P[i, j, RD_HAS] != 0 and P[i, j, ST_TOP] < lo:
                    _delete_relay_data(S, P, PB, i, j)
            floor = lo
        S[i, RFLOOR] = floor
    while S[i, RD_N] > 0:
        best = _pick(P, i, n, C[C_ORDER], RD_HAS, ST_LAST, ST_FIRST, ST_TOP, S[i, LAST_REL_D])
        _discard_below(P, PB, i, best, lo)
        if P[i, best, PCNT] > 0:
            return best
        _delete_relay_data(S, P, PB, i, best)
    return -1


@njit(cache=True, inline="always")
def _data_ready(i, step, S, P, PB, C):  # type: ignore[no-untyped-def]
    if S[i, OQ_LEN] > 0:
        return True
    return C[C_FLOOD] != 0 and _pick_relay_data(i, step, S, P, PB, C) >= 0


@njit(cache=True, _nrt=False)
def _policy_packet(i, step, room, S, P, C, CF, NF, FB, SRC):  # type: ignore[no-untyped-def]
    """``Node._policy_packet``: (code, bits of the next fragment or 0, origin, version,
    fragment, fragments, bits, hops)."""
    unit = S[i, UNIT]
    if unit == NO_UNIT:
        own_ok = _own_policy_ready(i, step, S, NF, SRC)
        if not own_ok and S[i, RP_N] == 0:
            return NONE, 0, 0, 0, 0, 0, 0, 0
        if S[i, RP_N] > 0 and (not own_ok or _prefer_relay(S[i, C0], S[i, C1], CF[CF_RSHARE])):
            unit = _pick(P, i, C[C_N], C[C_ORDER], RP_HAS, RP_ARR, RP_ARR, RP_V, S[i, LAST_REL])
            if FB[unit, 0] > room:
                return FULL, 0, 0, 0, 0, 0, 0, 0
            P[i, unit, RP_HAS] = 0
            S[i, RP_N] -= 1
            S[i, RT_J] = unit
            S[i, RT_V] = P[i, unit, RP_V]
            S[i, RT_F] = 0
            S[i, RT_H] = P[i, unit, RP_HOPS] + 1
            S[i, LAST_REL] = unit
            S[i, C1] += 1
        else:
            if FB[i, 0] > room:  # snapshot only when the first fragment leaves
                return FULL, 0, 0, 0, 0, 0, 0, 0
            unit = -1
            S[i, C0] += 1
        S[i, UNIT] = unit
    if unit == -1:
        if S[i, TXV] < 0:
            S[i, TXV] = step
            S[i, TXF] = 0
        f = S[i, TXF]
        bits = FB[i, f]
        if bits > room:
            return FULL, 0, 0, 0, 0, 0, 0, 0
        nf = NF[i]
        ver = S[i, TXV]
        S[i, TXF] = f + 1
        if f + 1 < nf:
            return PKT, FB[i, f + 1], i, ver, f, nf, bits, 1
        S[i, LSV] = ver
        S[i, TXV] = -1
        S[i, UNIT] = NO_UNIT
        return PKT, 0, i, ver, f, nf, bits, 1
    j = S[i, RT_J]
    f = S[i, RT_F]
    bits = FB[j, f]
    if bits > room:
        return FULL, 0, 0, 0, 0, 0, 0, 0
    nf = NF[j]
    if f + 1 < nf:
        S[i, RT_F] = f + 1
        return PKT, FB[j, f + 1], j, S[i, RT_V], f, nf, bits, S[i, RT_H]
    S[i, UNIT] = NO_UNIT
    return PKT, 0, j, S[i, RT_V], f, nf, bits, S[i, RT_H]


@njit(cache=True, inline="always")
def _take_pending(i, j, k, newest, S, P, PB):  # type: ignore[no-untyped-def]
    """``IntervalSet.take_newest``/``take_oldest`` on a relay buffer of tuples (whose
    steps below ``PEND_LO`` are gone); returns the run and whether the buffer is empty."""
    R = PB.shape[2] - 1  # rings have a power-of-two length: & R is mod length
    top = P[i, j, ST_TOP]
    lim = P[i, j, PEND_LO]
    if lim < 0:
        lim = 0
    if newest:
        cnt = 1
        while cnt < k and top - cnt >= lim and PB[i, j, (top - cnt) & R] == top - cnt:
            cnt += 1
        a = top + 1 - cnt
        b = top + 1
        for m in range(a, b):
            PB[i, j, m & R] = -1
        P[i, j, PCNT] -= cnt
        if P[i, j, PCNT] == 0:
            return a, b, True
        m = a - 1
        while PB[i, j, m & R] != m:
            m -= 1
        P[i, j, ST_TOP] = m
        return a, b, False
    a = lim
    while PB[i, j, a & R] != a:
        a += 1
    cnt = 1
    while cnt < k and a + cnt <= top and PB[i, j, (a + cnt) & R] == a + cnt:
        cnt += 1
    b = a + cnt
    for m in range(a, b):
        PB[i, j, m & R] = -1
    P[i, j, PEND_LO] = b
    P[i, j, PCNT] -= cnt
    return a, b, P[i, j, PCNT] == 0


@njit(cache=True, inline="always")
def _take_own(i, k, newest, S, OQ):  # type: ignore[no-untyped-def]
    """``IntervalSet.take_newest``/``take_oldest`` on the own queue (a ring of runs)."""
    Q = OQ.shape[1] - 1
    head = S[i, OQ_HEAD]
    if newest:
        t = (head + S[i, OQ_LEN] - 1) & Q
        a = OQ[i, t, 0]
        b = OQ[i, t, 1]
        lo = b - k
        if lo < a:
            lo = a
        if lo == a:
            S[i, OQ_LEN] -= 1
        else:
            OQ[i, t, 1] = lo
        return lo, b
    a = OQ[i, head, 0]
    b = OQ[i, head, 1]
    hi = b if k >= b - a else a + k  # (k may be near 2**63: no a + k first)
    if hi == b:
        S[i, OQ_HEAD] = (head + 1) & Q
        S[i, OQ_LEN] -= 1
    else:
        OQ[i, head, 0] = hi
    return a, hi


@njit(cache=True, inline="always")
def _queue_own(i, step, S, OQ, C):  # type: ignore[no-untyped-def]
    """``IntervalSet.add_top`` of the own tuples up to ``step``, dropping those beyond the
    queue's capacity."""
    Q = OQ.shape[1] - 1
    a = S[i, OWN_UPTO]
    b = step + 1
    lo = step + 1 - C[C_QCAP]
    head = S[i, OQ_HEAD]
    ln = S[i, OQ_LEN]
    if b > a:
        t = (head + ln - 1) & Q
        if ln > 0 and OQ[i, t, 1] == a:
            OQ[i, t, 1] = b
        else:
            t = (head + ln) & Q
            OQ[i, t, 0] = a
            OQ[i, t, 1] = b
            ln += 1
    while ln > 0 and OQ[i, head, 1] <= lo:  # discard_below(lo)
        head = (head + 1) & Q
        ln -= 1
    if ln > 0 and OQ[i, head, 0] < lo:
        OQ[i, head, 0] = lo
    S[i, OQ_HEAD] = head
    S[i, OQ_LEN] = ln
    S[i, OWN_UPTO] = b


@njit(cache=True, _nrt=False)
def _data_packet(i, step, room, limit, S, P, PB, OQ, C, CF, TB, HDR):  # type: ignore[no-untyped-def]
    """``Node._data_packet``: (code, origin, first step, count, bits, hops)."""
    own_ok = S[i, OQ_LEN] > 0
    origin = -1
    if C[C_FLOOD] != 0 and S[i, RD_N] > 0:
        origin = _pick_relay_data(i, step, S, P, PB, C)
    if origin < 0 and not own_ok:
        return NONE, 0, 0, 0, 0, 0
    relay = origin >= 0 and (not own_ok or _prefer_relay(S[i, C2], S[i, C3], CF[CF_RSHARE]))
    if relay:
        hops = P[i, origin, RHOPS] + 1
        newest = C[C_RNEWEST] != 0
    else:
        origin = i
        hops = 1
        newest = C[C_NEWEST] != 0
    tb = TB[origin]
    k = limit
    if room != np.inf:
        fit = (room - HDR[i]) // tb  # compared as a float: it may not fit an int64
        if fit < k:
            k = int(fit)
    if k <= 0:
        return FULL, 0, 0, 0, 0, 0
    if relay:
        a, b, empty = _take_pending(i, origin, k, newest, S, P, PB)
        S[i, C3] += b - a
        S[i, LAST_REL_D] = origin
        if empty:
            _delete_relay_data(S, P, PB, i, origin)
        else:
            top = P[i, origin, ST_TOP]
            if top < S[i, RFLOOR]:
                S[i, RFLOOR] = top
    else:
        a, b = _take_own(i, k, newest, S, OQ)
        S[i, C2] += b - a
    return PKT, origin, a, b - a, HDR[i] + (b - a) * tb, hops


@njit(cache=True, inline="always")
def _emit(tx, ntx, sender, kind, origin, seq, frag, count, bits, hops):  # type: ignore[no-untyped-def]
    """Append a packet (``run`` keeps room for the most one select can send)."""
    tx[ntx, 0] = sender
    tx[ntx, 1] = kind
    tx[ntx, 2] = origin
    tx[ntx, 3] = seq
    tx[ntx, 4] = frag
    tx[ntx, 5] = count
    tx[ntx, 6] = bits
    tx[ntx, 7] = hops
    return ntx + 1


@njit(cache=True, _nrt=False)
def _select(i, step, tx, ntx, S, F, P, PB, OQ, C, CF, NF, FB, TB, HDR, SRC, HAS_T):  # type: ignore[no-untyped-def]
    """``Node.select`` with ``_fill_alternate``/``_fill_share``: appends the packets node
    ``i`` sends in a slot of ``step`` to ``tx``."""
    if HAS_T[i] != 0 and S[i, OWN_UPTO] <= step:
        _queue_own(i, step, S, OQ, C)
    room = CF[CF_BUDGET]
    if C[C_ALT] != 0:
        while True:
            if S[i, PHASE] == POLICY:
                code, nxt, j, seq, frag, cnt, bits, hops = _policy_packet(
                    i, step, room, S, P, C, CF, NF, FB, SRC
                )
                if code == FULL:
                    return ntx
                if code == NONE:
                    if not _data_ready(i, step, S, P, PB, C):
                        return ntx
                    S[i, PHASE] = DATA
                    S[i, BLEFT] = C[C_BATCH]
                    continue
                ntx = _emit(tx, ntx, i, POLICY, j, seq, frag, cnt, bits, hops)
                room -= bits
                if nxt == 0:
                    S[i, PHASE] = DATA
                    S[i, BLEFT] = C[C_BATCH]
                elif nxt > room:
                    return ntx
            else:
                code, j, seq, cnt, bits, hops = _data_packet(
                    i, step, room, S[i, BLEFT], S, P, PB, OQ, C, CF, TB, HDR
                )
                if code == FULL:
                    return ntx
                if code == NONE:
                    if not _policy_ready(i, step, S, NF, SRC):
                        return ntx
                    S[i, PHASE] = POLICY
                    continue
                ntx = _emit(tx, ntx, i, DATA, j, seq, 0, cnt, bits, hops)
                room -= bits
                S[i, BLEFT] -= cnt
                if S[i, BLEFT] <= 0:
                    S[i, PHASE] = POLICY
    F[i] += CF[CF_SHARE]
    want = POLICY if F[i] >= 1.0 - 1e-12 else DATA
    if want == POLICY:
        F[i] -= 1.0
    if want == POLICY and not _policy_ready(i, step, S, NF, SRC):
        want = DATA
    elif want == DATA and not _data_ready(i, step, S, P, PB, C):
        want = POLICY
    while True:
        if want == POLICY:
            code, nxt, j, seq, frag, cnt, bits, hops = _policy_packet(
                i, step, room, S, P, C, CF, NF, FB, SRC
            )
            if code != PKT:
                return ntx
            ntx = _emit(tx, ntx, i, POLICY, j, seq, frag, cnt, bits, hops)
            if nxt > room - bits:
                return ntx
        else:
            code, j, seq, cnt, bits, hops = _data_packet(
                i, step, room, BIG_LIMIT, S, P, PB, OQ, C, CF, TB, HDR
            )
            if code != PKT:
                return ntx
            ntx = _emit(tx, ntx, i, DATA, j, seq, 0, cnt, bits, hops)
        room -= bits


@njit(cache=True, inline="always")
def _replay_push(i, runs, nruns, S, RW, MD, C):  # type: ignore[no-untyped-def]
    """``ReplayWindow.push``: the new oldest step of the window when it changed, else -1.

    The minimum start over the runs after the first is a sliding-window minimum (runs
    enter at the back and leave at the front), kept in a monotone queue ``MD``.
    """
    W = RW.shape[1] - 1
    head = S[i, RW_HEAD]
    ln = S[i, RW_LEN]
    size = S[i, RW_SIZE]
    rid = S[i, RW_NEXT]
    mh = S[i, MD_HEAD]
    ml = S[i, MD_LEN]
    for r in range(nruns):
        a = runs[r, 0]
        b = runs[r, 1]
        pos = (head + ln) & W
        RW[i, pos, 0] = a
        RW[i, pos, 1] = b
        RW[i, pos, 2] = rid
        ln += 1
        while ml > 0 and MD[i, (mh + ml - 1) & W, 1] >= a:
            ml -= 1
        pos = (mh + ml) & W
        MD[i, pos, 0] = rid
        MD[i, pos, 1] = a
        ml += 1
        rid += 1
        size += b - a
    excess = size - C[C_REPCAP]
    while excess > 0:
        a0 = RW[i, head, 0]
        b0 = RW[i, head, 1]
        take = b0 - a0
        if excess < take:
            take = excess
        a0 += take
        RW[i, head, 0] = a0
        size -= take
        excess -= take
        if a0 == b0:
            head = (head + 1) & W
            ln -= 1
    out = -1
    if ln == 0:
        S[i, RW_OLDEST] = -1
    else:
        first_id = RW[i, head, 2]
        first_a = RW[i, head, 0]
        while ml > 0 and MD[i, mh, 0] <= first_id:
            mh = (mh + 1) & W
            ml -= 1
        oldest = first_a
        if ml > 0 and MD[i, mh, 1] < first_a:
            oldest = MD[i, mh, 1]
        if oldest != S[i, RW_OLDEST]:
            S[i, RW_OLDEST] = oldest
            out = oldest
    S[i, RW_HEAD] = head
    S[i, RW_LEN] = ln
    S[i, RW_SIZE] = size
    S[i, RW_NEXT] = rid
    S[i, MD_HEAD] = mh
    S[i, MD_LEN] = ml
    return out


@njit(cache=True, inline="always")
def _aoi(alog, alen, step, i, j, kind, ref):  # type: ignore[no-untyped-def]
    alog[alen, 0] = step
    alog[alen, 1] = i
    alog[alen, 2] = j
    alog[alen, 3] = kind
    alog[alen, 4] = ref
    return alen + 1


@njit(cache=True, _nrt=False)
def _receive(
    i,
    sender,
    kind,
    j,
    seq,
    frag,
    count,
    hops,
    step,
    S,
    P,
    DH,
    PB,
    PC,
    RW,
    MD,
    C,
    RF,
    new_runs,
    done_runs,
    alog,
    alen,
):  # type: ignore[no-untyped-def]
    """``Node.receive``: (whether the packet brought something new, AoI rows used)."""
    if j == i:
        return False, alen
    if kind == POLICY:
        if seq <= P[i, j, POL_HAVE]:
            return False, alen
        pv = P[i, j, PART_V]
        if seq > pv:
            P[i, j, PART_V] = seq
            P[i, j, PART_M] = 0
        elif seq < pv:
            return False, alen
        bit = np.int64(1) << frag
        mask = P[i, j, PART_M]
        if mask & bit:
            return False, alen
        mask |= bit
        P[i, j, PART_M] = mask
        if mask == (np.int64(1) << count) - 1:
            P[i, j, PART_V] = -1
            P[i, j, PART_M] = 0
            P[i, j, POL_HAVE] = seq
            if RF[i, sender] != 0:
                S[i, ARRIVALS] += 1
                if P[i, j, RP_HAS] == 0:
                    P[i, j, RP_HAS] = 1
                    S[i, RP_N] += 1
                P[i, j, RP_V] = seq
                P[i, j, RP_ARR] = S[i, ARRIVALS]
                P[i, j, RP_HOPS] = hops
            alen = _aoi(alog, alen, step, i, j, 0, seq)
        return True, alen
    R = DH.shape[2] - 1
    lo = step - C[C_HORIZON]
    b = seq + count
    if b <= lo:
        return False, alen
    a0 = seq if seq > lo else lo
    nn = 0
    for m in range(a0, b):
        pos = m & R
        if DH[i, j, pos] != m:
            DH[i, j, pos] = m
            if nn > 0 and new_runs[nn - 1, 1] == m:
                new_runs[nn - 1, 1] = m + 1
            else:
                new_runs[nn, 0] = m
                new_runs[nn, 1] = m + 1
                nn += 1
    if nn == 0:
        return False, alen
    newest = new_runs[nn - 1, 1] - 1
    if RF[i, sender] != 0:
        arrival = S[i, ARRIVALS] + 1
        S[i, ARRIVALS] = arrival
        if P[i, j, RD_HAS] == 0:
            P[i, j, RD_HAS] = 1
            S[i, RD_N] += 1
            P[i, j, ST_FIRST] = arrival
            P[i, j, PEND_LO] = new_runs[0, 0]
            top = newest
        else:
            if new_runs[0, 0] < P[i, j, PEND_LO]:
                P[i, j, PEND_LO] = new_runs[0, 0]
            top = P[i, j, ST_TOP]
            if newest > top:
                top = newest
        cnt = P[i, j, PCNT]
        for r in range(nn):
            for m in range(new_runs[r, 0], new_runs[r, 1]):
                if PB[i, j, m & R] >= 0:  # a member a ring length older, and stale: it goes
                    cnt -= 1
                PB[i, j, m & R] = m
                cnt += 1
        P[i, j, PCNT] = cnt
        P[i, j, ST_LAST] = arrival
        P[i, j, ST_TOP] = top
        if top < S[i, RFLOOR]:
            S[i, RFLOOR] = top
        P[i, j, RHOPS] = hops
    if newest > P[i, j, DMAX]:
        P[i, j, DMAX] = newest
        alen = _aoi(alog, alen, step, i, j, 1, newest)
    n = C[C_N]
    if n > 2:
        need = n - 1
        nd = 0
        for r in range(nn):
            for m in range(new_runs[r, 0], new_runs[r, 1]):
                pos = m & R
                if PC[i, pos, 0] != m:  # the count of an older step: restart it
                    PC[i, pos, 0] = m
                    PC[i, pos, 1] = 0
                c = PC[i, pos, 1] + 1
                PC[i, pos, 1] = c
                if c == need:
                    if nd > 0 and done_runs[nd - 1, 1] == m:
                        done_runs[nd - 1, 1] = m + 1
                    else:
                        done_runs[nd, 0] = m
                        done_runs[nd, 1] = m + 1
                        nd += 1
        if nd == 0:
            return True, alen
        runs = done_runs
    else:
        nd = nn
        runs = new_runs
    for r in range(nd):
        S[i, NCOMP] += runs[r, 1] - runs[r, 0]
    top = runs[nd - 1, 1] - 1
    if top > S[i, GMAX]:
        S[i, GMAX] = top
        alen = _aoi(alog, alen, step, i, -1, 2, top)
    oldest = _replay_push(i, runs, nd, S, RW, MD, C)
    if oldest >= 0:
        alen = _aoi(alog, alen, step, i, -1, 3, oldest)
    return True, alen


@njit(cache=True)
def run(
    t_end,
    C,
    CF,
    G,
    S,
    F,
    P,
    DH,
    PB,
    PC,
    OQ,
    RW,
    MD,
    GB,
    NB,
    DEG,
    RF,
    TB,
    NF,
    FB,
    HDR,
    SRC,
    HAS_T,
    dlog,
    dlen,
    alog,
    alen,
    need,
    tx,
    rng,
):  # type: ignore[no-untyped-def]
    """Run the slots before ``t_end`` (``rng``: the network's generator, for losses); stop
    early, before a slot, when nodes that access in it need a new block of gaps
    (``NEED_GAPS``, the nodes in ``need`` in the order the SimPy engine would draw them)
    or a replay ring is nearly full (``GROW_REPLAY``).

    Returns (status, slot reached, delivery rows, their count, AoI rows, their count,
    nodes in ``need``, the packet buffer ``tx``, grown where a slot needed more room).
    """
    n = C[C_N]
    k = C[C_K]
    horizon = C[C_HORIZON]
    record = C[C_RECORD] != 0
    gapmode = C[C_GAPMODE]
    W = RW.shape[1]
    acc = np.empty(n, np.int64)
    senders = np.empty(n, np.int64)
    aloha = C[C_ALOHA]  # 0: every neighbour hears; 1: slotted ALOHA; 2: it, full duplex
    erasure = C[C_ERASURE] != 0  # each (packet, neighbour) arrives with probability q
    q_erasure = CF[CF_Q]
    heard = np.zeros(n, np.int64)  # ALOHA: transmitting neighbours of each node
    sending = np.zeros(n, np.uint8)
    new_runs = np.empty((horizon + 2, 2), np.int64)
    done_runs = np.empty((horizon + 2, 2), np.int64)
    while True:
        t = NEVER
        for i in range(n):
            if S[i, NEXT] < t:
                t = S[i, NEXT]
        if t >= t_end:
            return DONE, t_end, dlog, dlen, alog, alen, 0, tx
        # the nodes with access in slot t, in the order of their SimPy events
        na = 0
        for i in range(n):
            if S[i, NEXT] == t:
                e = S[i, EID]
                p = na
                while p > 0 and S[acc[p - 1], EID] > e:
                    acc[p] = acc[p - 1]
                    p -= 1
                acc[p] = i
                na += 1
        if gapmode == 1:
            nneed = 0
            for q in range(na):
                if S[acc[q], GB_LEN] == 0:
                    need[nneed] = acc[q]
                    nneed += 1
            if nneed > 0:
                return NEED_GAPS, t, dlog, dlen, alog, alen, nneed, tx
        for i in range(n):
            if S[i, RW_LEN] + horizon + 2 > W:
                return GROW_REPLAY, t, dlog, dlen, alog, alen, 0, tx
        step = t // k
        # SEND: each node chooses its packets, then draws the gap to its next access
        ntx = 0
        for q in range(na):
            i = acc[q]
            before = ntx
            if ntx + C[C_TXBOUND] > tx.shape[0]:
                bigger = np.empty((2 * (ntx + C[C_TXBOUND]), TX_FIELDS), np.int64)
                bigger[:ntx] = tx[:ntx]
                tx = bigger
            ntx = _select(i, step, tx, ntx, S, F, P, PB, OQ, C, CF, NF, FB, TB, HDR, SRC, HAS_T)
            for r in range(before, ntx):
                G[G_PACKETS] += 1
                G[G_BITS] += tx[r, 6]
            if gapmode == 0:
                gap = 1
            elif gapmode == 1:
                g = S[i, GB_LEN] - 1
                S[i, GB_LEN] = g
                gap = GB[i, g]
            else:
                gap = NEVER
            S[i, NEXT] = t + gap
            S[i, EID] = G[G_EID]
            G[G_EID] += 1
        if ntx == 0:
            continue
        # DELIVER: in sender order, each receiver gets the sender's packets in order
        ns = 0
        for r in range(ntx):
            if r == 0 or tx[r, 0] != tx[r - 1, 0]:
                senders[ns] = r
                ns += 1
        # sort the senders' blocks by sender id (insertion sort; a block is one sender)
        for q in range(1, ns):
            s0 = senders[q]
            p = q
            while p > 0 and tx[senders[p - 1], 0] > tx[s0, 0]:
                senders[p] = senders[p - 1]
                p -= 1
            senders[p] = s0
        receptions = 0
        if aloha:
            heard[:] = 0
            sending[:] = 0
        for q in range(ns):
            r0 = senders[q]
            s = tx[r0, 0]
            end = r0 + 1
            while end < ntx and tx[end, 0] == s:
                end += 1
            receptions += DEG[s] * (end - r0)
            if aloha:
                sending[s] = 1
                for d in range(DEG[s]):
                    heard[NB[s, d]] += 1
        if record and dlen + receptions > dlog.shape[0]:
            bigger = np.empty((2 * (dlen + receptions), dlog.shape[1]), np.int64)
            bigger[:dlen] = dlog[:dlen]
            dlog = bigger
        if alen + 3 * receptions > alog.shape[0]:
            bigger = np.empty((2 * (alen + 3 * receptions), alog.shape[1]), np.int64)
            bigger[:alen] = alog[:alen]
            alog = bigger
        for q in range(ns):
            r0 = senders[q]
            s = tx[r0, 0]
            end = r0 + 1
            while end < ntx and tx[end, 0] == s:
                end += 1
            deg = DEG[s]
            # the (receiver, packet) pairs in the SimPy engine's order: receiver by receiver,
            # or for the erasure channel packet by packet (one draw per pair, in that order)
            d = 0
            r = r0
            for _w in range(deg * (end - r0)):
                rcv = NB[s, d]
                pr = r
                if erasure:
                    d += 1
                    if d == deg:
                        d = 0
                        r += 1
                else:
                    r += 1
                    if r == end:
                        r = r0
                        d += 1
                if aloha and (heard[rcv] != 1 or (aloha == 1 and sending[rcv] != 0)):
                    continue  # ``AlohaChannel.hear``: a collision, or busy sending itself
                if erasure and not rng.random() < q_erasure:
                    continue  # ``ErasureChannel.hear``: lost on this link
                new, alen = _receive(
                    rcv,
                    s,
                    tx[pr, 1],
                    tx[pr, 2],
                    tx[pr, 3],
                    tx[pr, 4],
                    tx[pr, 5],
                    tx[pr, 7],
                    step,
                    S,
                    P,
                    DH,
                    PB,
                    PC,
                    RW,
                    MD,
                    C,
                    RF,
                    new_runs,
                    done_runs,
                    alog,
                    alen,
                )
                if record:  # (no row view: each view costs a reference count)
                    dlog[dlen, 0] = t
                    dlog[dlen, 1] = rcv
                    dlog[dlen, 2] = tx[pr, 2]
                    dlog[dlen, 3] = s
                    dlog[dlen, 4] = tx[pr, 1]
                    dlog[dlen, 5] = tx[pr, 3]
                    dlog[dlen, 6] = tx[pr, 4]
                    dlog[dlen, 7] = tx[pr, 5]
                    dlog[dlen, 8] = tx[pr, 7]
                    dlog[dlen, 9] = tx[pr, 6]
                    dlog[dlen, 10] = 1 if new else 0
                    dlen += 1
