"""IntervalSet against a plain Python ``set`` model (hypothesis state machine + unit cases)."""

from __future__ import annotations

from itertools import pairwise

from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.stateful import RuleBasedStateMachine, invariant, rule

from channels.intervals import IntervalSet, intersect_runs

U = 48  # universe 0..U-1 keeps collisions between runs frequent


def runs_of(members: set[int]) -> list[tuple[int, int]]:
    """Maximal runs [a, b) of a set of integers, ascending."""
    out: list[tuple[int, int]] = []
    for x in sorted(members):
        if out and out[-1][1] == x:
            out[-1] = (out[-1][0], x + 1)
        else:
            out.append((x, x + 1))
    return out


def top_run(members: set[int]) -> tuple[int, int]:
    return runs_of(members)[-1]


def bottom_run(members: set[int]) -> tuple[int, int]:
    return runs_of(members)[0]


bounds = st.tuples(st.integers(0, U), st.integers(0, U))


class IntervalMachine(RuleBasedStateMachine):
    def __init__(self) -> None:
        super().__init__()
        self.s = IntervalSet()
        self.model: set[int] = set()

    @rule(ab=bounds)
    def add(self, ab: tuple[int, int]) -> None:
        a, b = ab
        new = self.s.add(a, b)
        expected = runs_of(set(range(a, b)) - self.model)
        assert new == expected
        self.model |= set(range(a, b))

    @rule(ab=bounds)
    def remove(self, ab: tuple[int, int]) -> None:
        a, b = ab
        self.s.remove(a, b)
        self.model -= set(range(a, b))

    @rule(x=st.integers(-2, U + 2))
    def discard_below(self, x: int) -> None:
        self.s.discard_below(x)
        self.model = {m for m in self.model if m >= x}

    @rule(k=st.integers(-1, 12))
    def take_newest(self, k: int) -> None:
        got = self.s.take_newest(k)
        if not self.model or k <= 0:
            assert got is None
            return
        a, b = top_run(self.model)
        want = (max(a, b - k), b)
        assert got == want
        self.model -= set(range(*want))

    @rule(k=st.integers(-1, 12))
    def take_oldest(self, k: int) -> None:
        got = self.s.take_oldest(k)
        if not self.model or k <= 0:
            assert got is None
            return
        a, b = bottom_run(self.model)
        want = (a, min(b, a + k))
        assert got == want
        self.model -= set(range(*want))

    @rule(ab=bounds)
    def intersect_run(self, ab: tuple[int, int]) -> None:
        a, b = sorted(ab)
        if a == b:  # empty query ranges: see test_intersect_run_of_empty_range_is_empty
            b += 1
        assert self.s.intersect_run(a, b) == runs_of(self.model & set(range(a, b)))

    @rule()
    def roundtrip(self) -> None:
        clone = IntervalSet.from_state(self.s.to_state())
        assert clone == self.s
        cp = self.s.copy()
        cp.add(U + 10, U + 11)  # a copy is independent
        assert U + 10 not in self.s

    @invariant()
    def matches_model(self) -> None:
        runs = self.s.runs()
        assert runs == runs_of(self.model)  # sorted, disjoint, merged (never adjacent)
        assert all(a < b for a, b in runs)
        assert all(b1 < a2 for (_, b1), (a2, _) in pairwise(runs))
        assert len(self.s) == len(self.model)
        assert bool(self.s) == bool(self.model)
        assert list(self.s) == sorted(self.model)
        assert self.s.n_runs() == len(runs)
        assert self.s.min() == (min(self.model) if self.model else None)
        assert self.s.max() == (max(self.model) if self.model else None)
        for x in (-1, 0, 7, 23, U - 1, U):
            assert (x in self.s) == (x in self.model)


IntervalMachine.TestCase.settings = settings(max_examples=80, stateful_step_count=35, deadline=None)
TestIntervalSetAgainstSet = IntervalMachine.TestCase


@settings(max_examples=100, deadline=None)
@given(st.lists(bounds, max_size=8), st.lists(bounds, max_size=8))
def test_intersect_runs_matches_sets(
    left: list[tuple[int, int]], right: list[tuple[int, int]]
) -> None:
    other = IntervalSet(right)
    other_model = set().union(*(set(range(a, b)) for a, b in right)) if right else set()
    left_runs = runs_of(set().union(*(set(range(a, b)) for a, b in left))) if left else []
    got = intersect_runs(left_runs, other)
    flat = set().union(*(set(range(a, b)) for a, b in got)) if got else set()
    assert flat == set().union(*(set(range(a, b)) for a, b in left_runs)) & other_model
    assert got == sorted(got)


def test_add_reports_only_the_gaps() -> None:
    s = IntervalSet([(0, 3), (6, 8)])
    assert s.add(2, 10) == [(3, 6), (8, 10)]
    assert s.runs() == [(0, 10)]
    assert s.add(4, 9) == []
    assert s.add(5, 5) == []  # empty range


def test_adjacent_runs_merge_and_fast_paths() -> None:
    s = IntervalSet()
    assert s.add(0, 2) == [(0, 2)]
    assert s.add(2, 4) == [(2, 4)]  # extends the top run
    assert s.add(5, 6) == [(5, 6)]  # new top run
    assert s.runs() == [(0, 4), (5, 6)]
    assert s.add(4, 5) == [(4, 5)]  # bridges two runs
    assert s.runs() == [(0, 6)]


def test_take_newest_only_from_top_run() -> None:
    s = IntervalSet([(0, 5), (10, 13)])
    assert s.take_newest(10) == (10, 13)  # never crosses into the lower run
    assert s.runs() == [(0, 5)]
    assert s.take_newest(2) == (3, 5)
    assert s.take_oldest(2) == (0, 2)
    assert s.runs() == [(2, 3)]


def test_intersect_run_of_empty_range_is_empty() -> None:
    s = IntervalSet([(0, 10)])
    assert s.intersect_run(4, 4) == []
    assert s.intersect_run(6, 3) == []
