"""Sets of integer steps stored as sorted, disjoint half-open runs ``[a, b)``.

Tuples are produced one per step and travel in contiguous runs, so queues, relay buffers
and "what has arrived" are all sets of steps. Keeping them as runs makes every operation
cost O(number of runs) instead of O(number of tuples), which is what lets the network side
pay per packet rather than per tuple.
"""

from __future__ import annotations

from bisect import bisect_left, bisect_right
from collections.abc import Iterable, Iterator

Run = tuple[int, int]


class IntervalSet:
    """A set of integers as sorted disjoint runs; adjacent runs are always merged."""

    __slots__ = ("_a", "_b")

    def __init__(self, runs: Iterable[Run] = ()) -> None:
        self._a: list[int] = []
        self._b: list[int] = []
        for a, b in runs:
            self.add(a, b)

    # --- queries -------------------------------------------------------------------------
    def __len__(self) -> int:
        return sum(b - a for a, b in zip(self._a, self._b, strict=True))

    def __bool__(self) -> bool:
        return bool(self._a)

    def __contains__(self, x: int) -> bool:
        k = bisect_right(self._a, x) - 1
        return k >= 0 and x < self._b[k]

    def __iter__(self) -> Iterator[int]:
        for a, b in zip(self._a, self._b, strict=True):
            yield from range(a, b)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, IntervalSet) and self.runs() == other.runs()

    def __repr__(self) -> str:
        return f"IntervalSet({self.runs()!r})"

    def runs(self) -> list[Run]:
        return list(zip(self._a, self._b, strict=True))

    def n_runs(self) -> int:
        return len(self._a)

    def min(self) -> int | None:
        return self._a[0] if self._a else None

    def max(self) -> int | None:
        """The largest member, or None when empty."""
        return self._b[-1] - 1 if self._b else None

    # --- updates -------------------------------------------------------------------------
    def add(self, a: int, b: int) -> list[Run]:
        """Add ``[a, b)``; return the runs that were not members before (in ascending order)."""
        if b <= a:
            return []
        starts, ends = self._a, self._b
        if not starts or a > ends[-1]:  # fast path: a new top run
            starts.append(a)
            ends.append(b)
            return [(a, b)]
        if a == ends[-1]:  # fast path: extends the top run
            ends[-1] = b
            return [(a, b)]
        lo = bisect_left(ends, a)  # first run that ends at or after a (may touch)
        hi = bisect_right(starts, b)  # runs starting at or before b (may touch)
        if lo == hi:  # touches no run
            starts.insert(lo, a)
            ends.insert(lo, b)
            return [(a, b)]
        new: list[Run] = []
        cur = a
        for k in range(lo, hi):
            s = starts[k]
            if s > cur:
                new.append((cur, s if s < b else b))
            e = ends[k]
            if e > cur:
                cur = e
        if cur < b:
            new.append((cur, b))
        s, e = starts[lo], ends[hi - 1]
        starts[lo:hi] = [a if a < s else s]
        ends[lo:hi] = [b if b > e else e]
        return new

    def add_top(self, a: int, b: int, lo: int) -> None:
        """Add ``[a, b)`` and drop every member < ``lo``: one call for a sliding queue that
        grows at the top (then ``a`` is at or above every member and no search is needed)."""
        starts, ends = self._a, self._b
        if b <= a:
            pass
        elif not starts or a > ends[-1]:
            starts.append(a)
            ends.append(b)
        elif a == ends[-1]:
            ends[-1] = b
        else:
            self.add(a, b)
        if starts and starts[0] < lo:
            self.discard_below(lo)

    def update(self, runs: Iterable[Run]) -> None:
        for a, b in runs:
            self.add(a, b)

    def discard_below(self, x: int) -> None:
        """Drop every member < x (bounded memory for sliding horizons)."""
        starts, ends = self._a, self._b
        k = bisect_right(ends, x)
        if k:
            del starts[:k]
            del ends[:k]
        if starts and starts[0] < x:
            starts[0] = x

    def remove(self, a: int, b: int) -> None:
        """Remove ``[a, b)``."""
        if b <= a:
            return
        starts, ends = self._a, self._b
        lo = bisect_right(ends, a)
        hi = bisect_left(starts, b)
        if lo >= hi:
            return
        keep_a: list[int] = []
        keep_b: list[int] = []
        if starts[lo] < a:
            keep_a.append(starts[lo])
            keep_b.append(a)
        if ends[hi - 1] > b:
            keep_a.append(b)
            keep_b.append(ends[hi - 1])
        starts[lo:hi] = keep_a
        ends[lo:hi] = keep_b

    def take_newest(self, k: int) -> Run | None:
        """Remove and return the run of up to ``k`` largest members of the top run."""
        if not self._a or k <= 0:
            return None
        a, b = self._a[-1], self._b[-1]
        lo = max(a, b - k)
        if lo == a:
            self._a.pop()
            self._b.pop()
        else:
            self._b[-1] = lo
        return (lo, b)

    def take_oldest(self, k: int) -> Run | None:
        """Remove and return the run of up to ``k`` smallest members of the bottom run."""
        if not self._a or k <= 0:
            return None
        a, b = self._a[0], self._b[0]
        hi = min(b, a + k)
        if hi == b:
            self._a.pop(0)
            self._b.pop(0)
        else:
            self._a[0] = hi
        return (a, hi)

    def intersect_run(self, a: int, b: int) -> list[Run]:
        """The members of ``[a, b)`` that are in this set, as runs."""
        if b <= a:
            return []
        starts, ends = self._a, self._b
        lo = bisect_right(ends, a)
        hi = bisect_left(starts, b)
        return [(max(a, starts[k]), min(b, ends[k])) for k in range(lo, hi)]

    def copy(self) -> IntervalSet:
        out = IntervalSet()
        out._a = self._a.copy()
        out._b = self._b.copy()
        return out

    def to_state(self) -> list[list[int]]:
        return [self._a.copy(), self._b.copy()]

    @classmethod
    def from_state(cls, state: list[list[int]]) -> IntervalSet:
        out = cls()
        out._a, out._b = list(state[0]), list(state[1])
        return out


def intersect_runs(runs: list[Run], other: IntervalSet) -> list[Run]:
    """Runs of ``runs`` that also lie in ``other``."""
    out: list[Run] = []
    for a, b in runs:
        out.extend(other.intersect_run(a, b))
    return out
