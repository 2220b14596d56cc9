"""ReplayWindow (Delta^i(n) bookkeeping) against a list model; AoiLog round trips."""

from __future__ import annotations

from collections import deque

from hypothesis import given, settings
from hypothesis import strategies as st

from channels.aoi import AoiLog, ReplayWindow

runs = st.lists(
    st.lists(
        st.tuples(st.integers(0, 200), st.integers(1, 12)).map(lambda t: (t[0], t[0] + t[1])),
        max_size=3,
    ),
    max_size=30,
)


@settings(max_examples=120, deadline=None)
@given(capacity=st.integers(1, 40), pushes=runs)
def test_replay_window_is_a_fifo_of_tuples(
    capacity: int, pushes: list[list[tuple[int, int]]]
) -> None:
    w = ReplayWindow(capacity)
    model: deque[int] = deque()
    assert w.oldest() is None
    for batch in pushes:
        w.push(batch)
        for a, b in batch:
            model.extend(range(a, b))
        while len(model) > capacity:
            model.popleft()  # the oldest arrivals leave first, like a ring buffer
        assert w.size == len(model)
        assert w.oldest() == (min(model) if model else None)
        clone = ReplayWindow.from_state(w.to_state())
        assert clone.oldest() == w.oldest() and clone.size == w.size


def test_replay_window_oldest_is_by_step_not_by_arrival() -> None:
    w = ReplayWindow(5)
    w.push([(10, 13)])
    w.push([(2, 4)])  # late arrival of older tuples (e.g. relayed over more hops)
    assert w.oldest() == 2
    w.push([(13, 15)])  # evicts 10, 11 (first in): 12, 2, 3, 13, 14 remain
    assert w.oldest() == 2
    w.push([(15, 18)])  # evicts 12, 2, 3
    assert w.oldest() == 13 and w.size == 5


def test_aoi_log_columns() -> None:
    log = AoiLog()
    assert {c: v.tolist() for c, v in log.columns().items()} == {c: [] for c in AoiLog.COLUMNS}
    log.add(3, 0, 1, 0, 2)
    log.add(4, 1, -1, 2, 4)
    assert len(log) == 2
    assert {c: v.tolist() for c, v in log.columns().items()} == {
        "step": [3, 4],
        "receiver": [0, 1],
        "origin": [1, -1],
        "kind": [0, 2],
        "ref": [2, 4],
    }


def test_compacted_log_keeps_every_record_in_order() -> None:
    """Blocks and recent rows read back as one sequence, also from an offset and after load;
    the list the engine appends to stays the same object."""
    log = AoiLog()
    rows = log.rows
    want = [(s, s % 3, -1, s % 4, s // 2) for s in range(50)]
    for k, r in enumerate(want):
        log.add(*r)
        if k in (9, 10, 31):
            log.compact()
    log.compact(min_rows=100)  # below the threshold: nothing moves
    assert log.rows is rows and len(log.rows) == 50 - 32
    assert len(log) == 50
    assert log.array().tolist() == [list(r) for r in want]
    for start in (0, 5, 10, 11, 31, 32, 49, 50):
        assert log.array(start).tolist() == [list(r) for r in want[start:]]
    assert log.columns()["ref"].tolist() == [r[4] for r in want]
    other = AoiLog()
    other.load(log.array(20))
    other.add(*want[0])
    assert other.array().tolist() == [list(r) for r in want[20:] + want[:1]]
