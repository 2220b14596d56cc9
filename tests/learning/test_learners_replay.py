"""Per-agent ring buffers and sampling without replacement."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from learners.replay import BatchedReplay, _first_distinct


def _rows(start: int, n: int, width: int = 3) -> torch.Tensor:
    return torch.arange(start, start + n, dtype=torch.float32).unsqueeze(1).repeat(1, width)


def test_ring_buffer_wraps_per_agent() -> None:
    rb = BatchedReplay(2, 5, 3)
    rb.add(0, _rows(0, 3))
    rb.add(0, _rows(3, 4))  # wraps: keeps 2..6
    rb.add(1, _rows(100, 2))
    assert rb.size == [5, 2] and rb.pos == [2, 2] and rb.added == [7, 2]
    assert sorted(rb.stack()[0, :, 0].tolist()) == [2, 3, 4, 5, 6]
    assert torch.all(rb.stack()[..., 3] == 0)  # the zero column is never written
    rb.add(1, _rows(200, 12))  # oversized write keeps the newest 5
    assert sorted(rb.stack()[1, :, 0].tolist()) == [207, 208, 209, 210, 211]
    assert rb.size[1] == 5


def test_samples_are_distinct_and_within_each_replay() -> None:
    rb = BatchedReplay(3, 1000, 1)
    for i, n in enumerate((1000, 300, 64)):
        rb.add(i, _rows(0, n, 1))
    gen = torch.Generator().manual_seed(0)
    for _ in range(50):
        idx = rb.sample_indices(64, [True, True, True], gen)
        for i, n in enumerate((1000, 300, 64)):
            assert len(set(idx[i].tolist())) == 64
            assert idx[i].min() >= 0 and idx[i].max() < n
    with pytest.raises(ValueError, match=r"^batch: "):
        rb.sample_indices(65, [True, True, True], gen)


def test_sampling_is_uniform_over_rows() -> None:
    rb = BatchedReplay(1, 50, 1)
    rb.add(0, _rows(0, 50, 1))
    gen = torch.Generator().manual_seed(1)
    counts = np.zeros(50)
    pair = 0
    trials = 4000
    for _ in range(trials):
        idx = rb.sample_indices(10, [True], gen)[0]
        np.add.at(counts, idx, 1)
        pair += (0 in idx) and (1 in idx)
    expect = trials * 10 / 50
    chi2 = ((counts - expect) ** 2 / expect).sum()
    assert chi2 < 90  # 49 dof: mean 49, sd ~10
    # without replacement: P(0 and 1 both drawn) = (10/50)*(9/49)
    assert pair / trials == pytest.approx(10 / 50 * 9 / 49, abs=0.012)


def test_sampling_is_deterministic_for_a_generator_state() -> None:
    rb = BatchedReplay(2, 500, 2)
    rb.add(0, _rows(0, 500, 2))
    rb.add(1, _rows(0, 200, 2))
    a = rb.sample_indices(32, [True, True], torch.Generator().manual_seed(7))
    b = rb.sample_indices(32, [True, True], torch.Generator().manual_seed(7))
    c = rb.sample_indices(32, [True, True], torch.Generator().manual_seed(8))
    assert np.array_equal(a, b) and not np.array_equal(a, c)


@settings(max_examples=200, deadline=None)
@given(
    rows=st.lists(st.lists(st.integers(0, 40), min_size=8, max_size=8), min_size=1, max_size=4),
    batch=st.integers(1, 8),
)
def test_first_distinct_is_order_of_appearance(rows: list[list[int]], batch: int) -> None:
    draws = np.array(rows, dtype=np.int64)
    first, n_distinct = _first_distinct(draws, batch)
    for r, row in enumerate(rows):
        seen = list(dict.fromkeys(row))
        assert n_distinct[r] == len(seen)
        if len(seen) >= batch:
            assert first[r].tolist() == seen[:batch]


# --------------------------------------------------------------------- compact state
def _shared_rows(rng: np.random.Generator, n: int, width: int) -> torch.Tensor:
    rows = torch.from_numpy(rng.standard_normal((n, width)).astype(np.float32))
    rows[0, 0], rows[1, 0] = -0.0, float("nan")  # bits, not values, make a row distinct
    return rows


def test_a_state_keeps_each_shared_row_once_and_restores_the_stack_bit_for_bit() -> None:
    rng = np.random.default_rng(0)
    tuples = _shared_rows(rng, 30, 5)
    rb = BatchedReplay(3, 20, 5, own_columns=(2,))
    for agent, picks in enumerate([range(0, 30), range(5, 25), range(10, 20)]):
        rows = tuples[list(picks)].clone()
        rows[:, 2] = 10.0 * agent  # the receiver's own reward
        rb.add(agent, rows)  # agent 0 wraps its ring
    state = rb.state_dict()
    # agent 0 keeps tuples 10..29, agent 1 5..24, agent 2 10..19: 25 distinct ones
    assert state["rows"].shape == (25, 5) and state["index"].shape == (50,)
    assert state["own"][:, 0].tolist() == [0.0] * 20 + [10.0] * 20 + [20.0] * 10
    back = BatchedReplay(3, 20, 5, own_columns=(2,))
    back.load_state_dict(state)
    assert rb.stack().numpy().tobytes() == back.stack().numpy().tobytes()
    assert (back.pos, back.size, back.added) == (rb.pos, rb.size, rb.added)
    # the full stack earlier versions kept still loads
    old = BatchedReplay(3, 20, 5, own_columns=(2,))
    old.load_state_dict({"data": rb.stack(), "pos": rb.pos, "size": rb.size, "added": [0] * 3})
    assert old.stack().numpy().tobytes() == rb.stack().numpy().tobytes()


def test_a_state_of_other_sizes_is_refused() -> None:
    rb = BatchedReplay(2, 8, 4, own_columns=(1,))
    rb.add(0, _rows(0, 3, 4))
    state = rb.state_dict()
    with pytest.raises(ValueError, match=r"^rows: "):
        BatchedReplay(2, 8, 5, own_columns=(1,)).load_state_dict(state)
    with pytest.raises(ValueError, match=r"^size: "):
        BatchedReplay(2, 2, 4, own_columns=(1,)).load_state_dict(state)
    with pytest.raises(ValueError, match=r"^index: "):
        BatchedReplay(2, 8, 4, own_columns=(1,)).load_state_dict({**state, "size": [2, 0]})
    with pytest.raises(ValueError, match=r"^own_columns: "):
        BatchedReplay(2, 8, 4, own_columns=(4,))


class _NaiveReplay:
    """The full stack, written row by row: what the pooled replay must read back."""

    def __init__(self, n_agents: int, capacity: int, width: int) -> None:
        self.data = np.zeros((n_agents, capacity, width + 1), np.float32)
        self.pos = [0] * n_agents
        self.size = [0] * n_agents

    def add(self, agent: int, rows: np.ndarray) -> None:
        for row in rows:
            self.data[agent, self.pos[agent], :-1] = row
            self.pos[agent] = (self.pos[agent] + 1) % self.data.shape[1]
            self.size[agent] = min(self.size[agent] + 1, self.data.shape[1])


TUPLES = np.array(
    [[0.0, 1.0, 2.0], [-0.0, 1.0, 2.0], [float("nan"), 1.0, 2.0], [3.0, 4.0, 5.0], [3.0, 9.0, 5.0]],
    np.float32,
)


@pytest.mark.parametrize("device_path", [False, True])
@settings(max_examples=150, deadline=None)
@given(
    writes=st.lists(
        st.tuples(
            st.integers(0, 2),  # agent
            st.lists(st.tuples(st.integers(0, 4), st.integers(-2, 2)), min_size=1, max_size=9),
        ),
        max_size=12,
    )
)
def test_the_pool_reads_back_what_a_full_stack_would(writes, device_path: bool) -> None:
    """Any sequence of writes (shared tuples, their own column varying, rings wrapping, an
    oversized write) reads back bit for bit; the pool holds each referenced row once and
    frees what no ring holds any more; a state dict round trip changes nothing. Also
    through the writes a GPU replay makes (torch indexing instead of numpy views)."""
    rb, naive = BatchedReplay(3, 4, 3, own_columns=(1,)), _NaiveReplay(3, 4, 3)
    rb._host = not device_path
    for agent, picks in writes:
        rows = TUPLES[[k for k, _ in picks]].copy()
        rows[:, 1] = [own for _, own in picks]
        rb.add(agent, torch.from_numpy(rows))
        naive.add(agent, rows)
        assert rb.stack().numpy().tobytes() == naive.data.tobytes()
        held = {naive.data[i, j, [0, 2]].tobytes() for i in range(3) for j in range(naive.size[i])}
        assert rb.pooled == len(held)
    assert (rb.pos, rb.size) == (naive.pos, naive.size)
    back = BatchedReplay(3, 4, 3, own_columns=(1,))
    back.load_state_dict(rb.state_dict())
    assert back.stack().numpy().tobytes() == naive.data.tobytes()
    assert back.pooled == rb.pooled and (back.pos, back.size) == (rb.pos, rb.size)


def test_the_pool_grows_and_gathers_what_was_stored() -> None:
    rng = np.random.default_rng(3)
    rows = rng.standard_normal((5000, 6)).astype(np.float32)
    rb = BatchedReplay(2, 3000, 6)
    rb.add(0, torch.from_numpy(rows[:3000]))
    rb.add(1, torch.from_numpy(rows[2000:]))  # 1000 shared with agent 0
    assert rb.pooled == 5000 and len(rb.rows) > 5000
    idx = np.array([[0, 2999, 17], [0, 2999, 5]])
    got = rb.gather(idx).numpy()
    np.testing.assert_array_equal(got[0, :, :6], rows[[0, 2999, 17]])
    np.testing.assert_array_equal(got[1, :, :6], rows[[2000, 4999, 2005]])
    assert not got[..., 6].any()  # the zero column
    np.testing.assert_array_equal(rb.agent_rows(1).numpy()[:, :6], rows[2000:])
    np.testing.assert_array_equal(
        rb.agent_rows(1, np.array([7, 0])).numpy()[:, :6], rows[[2007, 2000]]
    )
    with pytest.raises(IndexError, match=r"^positions: "):
        rb.agent_rows(1, np.array([3000]))


def test_a_copied_replay_writes_into_its_own_pool() -> None:
    import copy

    rb = BatchedReplay(2, 4, 3, own_columns=(1,))
    rb.add(0, np.ones((2, 3), np.float32))
    twin = copy.deepcopy(rb)
    twin.add(1, np.full((1, 3), 7.0, np.float32))
    assert twin.agent_rows(1)[:, :3].tolist() == [[7.0, 7.0, 7.0]]
    assert rb.size == [2, 0] and rb.pooled == 1


def test_rows_of_other_dtypes_are_stored_as_float32() -> None:
    rb = BatchedReplay(1, 4, 2)
    rb.add(0, torch.tensor([[0.5, -2.0]], dtype=torch.bfloat16))
    rb.add(0, np.array([[0.25, 3.0]], np.float64))
    assert rb.agent_rows(0)[:, :2].tolist() == [[0.5, -2.0], [0.25, 3.0]]
    with pytest.raises(ValueError, match=r"^rows: "):
        rb.add(0, np.zeros((1, 3), np.float32))
