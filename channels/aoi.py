"""Age-of-Information bookkeeping: one record per change of a sawtooth, not one per step.

Convention (the paper's): a record ``(step, receiver, origin, kind, ref)`` says that from
training step ``step`` on, the newest item of that kind the receiver holds dates from step
``ref``, so its age at step n >= step is ``n - ref`` until the next record of the same
series. A version sent and delivered within its own step has age 0.

Kinds:

* ``policy``: tau_ij(n), newest complete policy version of origin j held at i;
* ``data``: newest local tuple of origin j that has reached i;
* ``global``: newest complete global tuple at i (origin -1);
* ``replay``: Delta^i(n), the oldest global tuple in i's replay window (origin -1).
"""

from __future__ import annotations

import heapq
from collections import deque

from channels.intervals import Run
from channels.logs import RowLog

AOI_KINDS = ("policy", "data", "global", "replay")
POLICY_AGE, DATA_AGE, GLOBAL_AGE, REPLAY_AGE = range(4)


class AoiLog(RowLog):
    """Change records ``(step, receiver, origin, kind, ref)``, appended as deliveries happen."""

    __slots__ = ()
    COLUMNS = ("step", "receiver", "origin", "kind", "ref")

    def add(self, step: int, receiver: int, origin: int, kind: int, ref: int) -> None:
        self.rows.append((step, receiver, origin, kind, ref))


class ReplayWindow:
    """Which global tuples a FIFO replay memory of ``capacity`` would hold right now.

    Tuples enter in arrival order (runs of steps) and the oldest arrivals leave first, as
    in the learners' ring buffers; ``oldest()`` gives the step of the oldest sample, so
    Delta^i(n) = n - oldest(). The minimum is kept in a heap with lazy deletion, so a
    push costs O(log runs) however full the window is.
    """

    __slots__ = ("_heap", "_next_id", "_oldest", "capacity", "fifo", "size")

    def __init__(self, capacity: int) -> None:
        self.capacity = capacity
        self.fifo: deque[list[int]] = deque()  # [start, end, id]
        self._heap: list[tuple[int, int]] = []  # (start, id), maybe stale
        self._next_id = 0
        self.size = 0
        self._oldest: int | None = None

    def push(self, runs: list[Run]) -> int | None:
        """Add runs in arrival order and evict beyond capacity; returns the new ``oldest()``
        when the push changed it, else None."""
        fifo, heap = self.fifo, self._heap
        rid, size = self._next_id, self.size
        for a, b in runs:
            fifo.append([a, b, rid])
            heapq.heappush(heap, (a, rid))
            rid += 1
            size += b - a
        self._next_id = rid
        excess = size - self.capacity
        while excess > 0:
            run = fifo[0]
            take = min(excess, run[1] - run[0])
            run[0] += take
            size -= take
            excess -= take
            if run[0] == run[1]:
                fifo.popleft()
        self.size = size
        # Only the first run can be partly evicted, so it is read directly; the heap answers
        # for the others once the entries of the runs up to the first are dropped.
        if not fifo:
            self._oldest = None
            return None
        first = fifo[0]
        while heap and heap[0][1] <= first[2]:
            heapq.heappop(heap)
        oldest = heap[0][0] if heap and heap[0][0] < first[0] else first[0]
        if oldest == self._oldest:
            return None
        self._oldest = oldest
        return oldest

    def oldest(self) -> int | None:
        """Step of the oldest sample in the window (None when empty), kept by ``push``."""
        return self._oldest

    def to_state(self) -> dict[str, object]:
        return {"capacity": self.capacity, "fifo": [[r[0], r[1]] for r in self.fifo]}

    @classmethod
    def from_state(cls, state: dict[str, object]) -> ReplayWindow:
        out = cls(int(state["capacity"]))  # type: ignore[arg-type]
        out.push([(int(r[0]), int(r[1])) for r in state["fifo"]])  # type: ignore[union-attr]
        return out
