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

AOI_KINDS = ("policy", "data", "global", "replay")
POLICY_AGE, DATA_AGE, GLOBAL_AGE, REPLAY_AGE = range(4)


class AoiLog:
    """Change records ``(step, receiver, origin, kind, ref)``, appended as deliveries happen."""

    __slots__ = ("rows",)
    COLUMNS = ("step", "receiver", "origin", "kind", "ref")

    def __init__(self) -> None:
        self.rows: list[tuple[int, int, int, int, int]] = []

    def add(self, step: int, receiver: int, origin: int, kind: int, ref: int) -> None:
        self.rows.append((step, receiver, origin, kind, ref))

    def __len__(self) -> int:
        return len(self.rows)

    def columns(self) -> dict[str, list[int]]:
        cols = list(zip(*self.rows, strict=True)) if self.rows else [()] * 5
        return {c: list(v) for c, v in zip(self.COLUMNS, cols, strict=True)}


class ReplayWindow:
    """Which global tuples a FIFO replay memory of ``capacity`` would hold right now.

    Tuples enter in arrival order (runs of steps) and the oldest arrivals leave first, as
    in the learners' ring buffers; ``oldest()`` gives the step of the oldest sample, so
    Delta^i(n) = n - oldest(). The minimum is kept in a heap with lazy deletion, so a
    push costs O(log runs) however full the window is.
    """

    __slots__ = ("_heap", "_next_id", "capacity", "fifo", "size")

    def __init__(self, capacity: int) -> None:
        self.capacity = capacity
        self.fifo: deque[list[int]] = deque()  # [start, end, id]
        self._heap: list[tuple[int, int]] = []  # (start, id), maybe stale
        self._next_id = 0
        self.size = 0

    def push(self, runs: list[Run]) -> None:
        for a, b in runs:
            rid = self._next_id
            self._next_id += 1
            self.fifo.append([a, b, rid])
            heapq.heappush(self._heap, (a, rid))
            self.size += b - a
        excess = self.size - self.capacity
        while excess > 0:
            run = self.fifo[0]
            take = min(excess, run[1] - run[0])
            run[0] += take
            self.size -= take
            excess -= take
            if run[0] == run[1]:
                self.fifo.popleft()

    def oldest(self) -> int | None:
        if not self.fifo:
            return None
        heap = self._heap
        first_id = self.fifo[0][2]
        while True:
            a, rid = heap[0]
            if rid < first_id:  # that run left the window
                heapq.heappop(heap)
                continue
            if rid == first_id and self.fifo[0][0] != a:  # partly evicted: re-key
                heapq.heapreplace(heap, (self.fifo[0][0], rid))
                continue
            return a

    def to_state(self) -> dict[str, object]:
        return {"capacity": self.capacity, "fifo": [[r[0], r[1]] for r in self.fifo]}

    @classmethod
    def from_state(cls, state: dict[str, object]) -> ReplayWindow:
        out = cls(int(state["capacity"]))  # type: ignore[arg-type]
        out.push([(int(r[0]), int(r[1])) for r in state["fifo"]])  # type: ignore[union-attr]
        return out
