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

from collections import deque

from channels.intervals import IntervalSet, Run

AOI_KINDS = ("policy", "data", "global", "replay")
POLICY_AGE, DATA_AGE, GLOBAL_AGE, REPLAY_AGE = range(4)


class AoiLog:
    """Columnar change records, appended by the network as deliveries happen."""

    __slots__ = ("kind", "origin", "receiver", "ref", "step")

    def __init__(self) -> None:
        self.step: list[int] = []
        self.receiver: list[int] = []
        self.origin: list[int] = []
        self.kind: list[int] = []
        self.ref: list[int] = []

    def add(self, step: int, receiver: int, origin: int, kind: int, ref: int) -> None:
        self.step.append(step)
        self.receiver.append(receiver)
        self.origin.append(origin)
        self.kind.append(kind)
        self.ref.append(ref)

    def __len__(self) -> int:
        return len(self.step)

    def to_state(self) -> dict[str, list[int]]:
        return {k: list(getattr(self, k)) for k in self.__slots__}

    @classmethod
    def from_state(cls, state: dict[str, list[int]]) -> AoiLog:
        out = cls()
        for k in cls.__slots__:
            setattr(out, k, list(state[k]))
        return out


class ReplayWindow:
    """Which global tuples a FIFO replay memory of ``capacity`` would hold right now.

    Tuples enter in arrival order (runs of steps) and the oldest arrivals leave first, as
    in the learners' ring buffers; ``oldest()`` gives the step of the oldest sample, so
    Delta^i(n) = n - oldest().
    """

    __slots__ = ("capacity", "contents", "fifo", "size")

    def __init__(self, capacity: int) -> None:
        self.capacity = capacity
        self.fifo: deque[list[int]] = deque()
        self.contents = IntervalSet()
        self.size = 0

    def push(self, runs: list[Run]) -> None:
        for a, b in runs:
            self.fifo.append([a, b])
            self.contents.add(a, b)
            self.size += b - a
        excess = self.size - self.capacity
        while excess > 0:
            run = self.fifo[0]
            take = min(excess, run[1] - run[0])
            self.contents.remove(run[0], run[0] + take)
            run[0] += take
            self.size -= take
            excess -= take
            if run[0] == run[1]:
                self.fifo.popleft()

    def oldest(self) -> int | None:
        return self.contents.min()

    def to_state(self) -> dict[str, object]:
        return {"capacity": self.capacity, "fifo": [list(r) for r in self.fifo]}

    @classmethod
    def from_state(cls, state: dict[str, object]) -> ReplayWindow:
        out = cls(int(state["capacity"]))  # type: ignore[arg-type]
        out.push([tuple(r) for r in state["fifo"]])  # type: ignore[union-attr, misc]
        return out
