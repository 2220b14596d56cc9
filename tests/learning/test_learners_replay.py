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
    assert sorted(rb.data[0, :, 0].tolist()) == [2, 3, 4, 5, 6]
    assert torch.all(rb.data[..., 3] == 0)  # the zero column is never written
    rb.add(1, _rows(200, 12))  # oversized write keeps the newest 5
    assert sorted(rb.data[1, :, 0].tolist()) == [207, 208, 209, 210, 211]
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
