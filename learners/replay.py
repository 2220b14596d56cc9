"""Per-agent replay memories of global tuples, stored as one ``[agent, capacity, row]`` stack.

Each agent has its own ring buffer (the tuples that reached it through the network), but all
of them live in one tensor so that a training step gathers every agent's minibatch with one
indexing operation. A row is the learner's ``[s | a | r | s_next | bootstrap]`` (bootstrap:
0.0 after a terminal step, else 1.0) and a trailing always-zero column, which is what padded
inputs (agents with fewer observations than the widest one) gather from.

A global tuple reaches most agents, so their replays hold mostly the same rows (all but
the receiver's own reward). A state dict keeps each distinct row once, with every agent's
index into them and its own columns: at D = 8 about a seventh of the full stack.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
from torch import Tensor

__all__ = ["BatchedReplay", "distinct_rows"]


def _first_distinct(draws: np.ndarray, batch: int) -> tuple[np.ndarray, np.ndarray]:
    """Per row of ``draws``: its first ``batch`` distinct values in order of appearance, and
    how many distinct values the row has (rows with fewer than ``batch`` are padded).

    A stable sort puts the earliest occurrence first within each run of equal values; the
    positions of those first occurrences, sorted, are the order of appearance.
    """
    k = draws.shape[1]
    order = np.argsort(draws, axis=1, kind="stable")
    srt = np.take_along_axis(draws, order, axis=1)
    first = np.ones(srt.shape, dtype=bool)
    first[:, 1:] = srt[:, 1:] != srt[:, :-1]
    pos = np.where(first, order, k)
    pos.sort(axis=1)
    keep = np.minimum(pos[:, :batch], k - 1)
    return np.take_along_axis(draws, keep, axis=1), first.sum(axis=1)


HASHED_WORDS = 64
"""Words of a row the hash reads, spread over the whole row (every state, action and next
state of a global tuple): tuples of different steps differ in nearly all of them, and
rows with equal hashes are compared in full anyway."""


def _row_hash(words: np.ndarray) -> np.ndarray:
    """FNV-1a over up to ``HASHED_WORDS`` of each row's 32-bit words [N, K] -> [N] uint64."""
    step = max(1, -(-words.shape[1] // HASHED_WORDS))
    h = np.full(len(words), 0xCBF29CE484222325, np.uint64)
    for j in range(0, words.shape[1], step):
        h ^= words[:, j].astype(np.uint64)
        h *= np.uint64(0x100000001B3)
    return h


def distinct_rows(rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The distinct rows of a 2-D array, bit for bit, and each row's index among them
    (``distinct[index] == rows``): rows are grouped by a hash and checked word by word, with
    an exact sort of the rows' bytes where two different rows share a hash."""
    rows = np.ascontiguousarray(rows)
    if len(rows) == 0:
        return rows.copy(), np.zeros(0, np.int64)
    words = rows.view(np.uint8).reshape(len(rows), rows.shape[1] * rows.dtype.itemsize)
    pad = -words.shape[1] % 4
    if pad:
        words = np.concatenate([words, np.zeros((len(rows), pad), np.uint8)], axis=1)
    words = np.ascontiguousarray(words).view(np.uint32)
    _, first, index = np.unique(_row_hash(words), return_index=True, return_inverse=True)
    if all(
        np.array_equal(words[k : k + 4096], words[first[index[k : k + 4096]]])
        for k in range(0, len(words), 4096)
    ):
        return rows[first], index.astype(np.int64)
    as_bytes = rows.view(np.dtype((np.void, rows.dtype.itemsize * rows.shape[1]))).ravel()
    _, first, index = np.unique(as_bytes, return_index=True, return_inverse=True)
    return rows[first], index.astype(np.int64)


class BatchedReplay:
    """Ring buffers for ``n_agents`` agents, ``capacity`` rows of ``width`` numbers each;
    ``own_columns`` are those that differ between agents holding the same tuple (the
    receiver's reward), kept per agent in a state dict."""

    def __init__(
        self,
        n_agents: int,
        capacity: int,
        width: int,
        device: torch.device | str = "cpu",
        own_columns: Sequence[int] = (),
    ) -> None:
        if any(not 0 <= c < width for c in own_columns):
            raise ValueError(f"own_columns: must lie in [0, {width}), got {list(own_columns)}")
        self.n_agents, self.capacity, self.width = n_agents, capacity, width
        self.own_columns = sorted(set(own_columns))
        self.data = torch.zeros(n_agents, capacity, width + 1, device=device)
        self.pos = [0] * n_agents  # next write position
        self.size = [0] * n_agents
        self.added = [0] * n_agents  # total rows ever stored (diagnostics)
        self._agents = torch.arange(n_agents, device=device).unsqueeze(-1)

    @property
    def zero_column(self) -> int:
        """Index of the always-zero column of a row."""
        return self.width

    def add(self, agent: int, rows: Tensor) -> None:
        """Append ``rows`` ([n, width]) to ``agent``'s ring buffer, overwriting the oldest."""
        n = rows.shape[0]
        if n == 0:
            return
        cap = self.capacity
        if n > cap:  # only the newest ``cap`` rows survive a single oversized write
            self.pos[agent] = (self.pos[agent] + n - cap) % cap
            self.added[agent] += n - cap
            rows, n = rows[n - cap :], cap
        buf = self.data[agent]
        p = self.pos[agent]
        first = min(n, cap - p)
        buf[p : p + first, : self.width] = rows[:first]
        if first < n:
            buf[: n - first, : self.width] = rows[first:]
        self.pos[agent] = (p + n) % cap
        self.size[agent] = min(self.size[agent] + n, cap)
        self.added[agent] += n

    def sample_indices(self, batch: int, ready: list[bool], gen: torch.Generator) -> np.ndarray:
        """``[agent, batch]`` row indices, uniform without replacement within each replay.

        Draw ``2*batch`` indices with replacement and keep the first ``batch`` distinct ones
        in order of appearance: that is exactly sequential sampling without replacement,
        in O(batch) instead of the O(size) of a permutation. A row with too few distinct
        draws (only likely for replays not much larger than the batch) falls back to
        ``randperm``; that choice depends only on the draws' pattern of repeats, which is
        label-symmetric, so the result stays uniform. Agents not ``ready`` get arbitrary
        indices (their results are discarded). ``gen`` is a CPU generator; the few hundred
        integers are deduplicated in numpy, which is far cheaper than a dozen tiny torch ops.
        """
        if any(r and s < batch for s, r in zip(self.size, ready, strict=True)):
            raise ValueError(f"batch: a ready replay holds fewer than {batch} rows")
        sizes = np.array(
            [s if r else self.capacity for s, r in zip(self.size, ready, strict=True)],
            dtype=np.float64,
        )
        d, k = self.n_agents, 2 * batch
        u = torch.rand(d, k, generator=gen, dtype=torch.float64).numpy()
        draws = (u * sizes[:, None]).astype(np.int64)
        out = draws[:, :batch].copy()
        # usually the first ``batch`` draws are already distinct (one vectorised check);
        # rows with repeats take their first ``batch`` distinct draws (one vectorised pass)
        srt = np.sort(out, axis=1)
        redo = np.flatnonzero((srt[:, 1:] == srt[:, :-1]).any(axis=1))
        if redo.size:
            first, n_distinct = _first_distinct(draws[redo], batch)
            for r, i in enumerate(redo.tolist()):
                if n_distinct[r] >= batch:
                    out[i] = first[r]
                else:
                    out[i] = torch.randperm(int(sizes[i]), generator=gen)[:batch].numpy()
        return out

    def gather(self, idx: np.ndarray) -> Tensor:
        """Rows ``idx`` ([agent, batch]) of each agent's replay: ``[agent, batch, width+1]``."""
        return self.data[self._agents, torch.from_numpy(idx).to(self.data.device)]

    def state_dict(self) -> dict[str, Any]:
        """The filled rows, each distinct one once (``rows``, own columns zeroed), every
        filled row's index into them in agent order (``index``) and its own columns
        (``own``)."""
        data = self.data.cpu().numpy()
        filled = np.concatenate([data[i, :n, : self.width] for i, n in enumerate(self.size)])
        own = np.ascontiguousarray(filled[:, self.own_columns])
        filled[:, self.own_columns] = 0.0
        rows, index = distinct_rows(filled)
        return {
            "rows": torch.from_numpy(rows),
            "index": torch.from_numpy(index),
            "own": torch.from_numpy(own),
            "pos": list(self.pos),
            "size": list(self.size),
            "added": list(self.added),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`, or the full ``data`` stack earlier versions kept."""
        size = [int(s) for s in state["size"]]
        if len(size) != self.n_agents or not all(0 <= n <= self.capacity for n in size):
            raise ValueError(f"size: expected {self.n_agents} sizes in [0, {self.capacity}]")
        if "data" in state:
            data = state["data"]
            if tuple(data.shape) != tuple(self.data.shape):
                raise ValueError(
                    f"data: expected shape {tuple(self.data.shape)}, got {tuple(data.shape)}"
                )
            self.data.copy_(data)
        else:
            self.data.copy_(self._unpack(state, size))
        self.pos = [int(p) for p in state["pos"]]
        self.size = size
        self.added = [int(a) for a in state["added"]]

    def _unpack(self, state: dict[str, Any], size: list[int]) -> Tensor:
        keys = ("rows", "index", "own")
        rows, index, own = (torch.as_tensor(state[k]).cpu().numpy() for k in keys)
        n = sum(size)
        if rows.ndim != 2 or rows.shape[1] != self.width:
            raise ValueError(f"rows: expected {self.width} columns, got {rows.shape}")
        if index.shape != (n,) or own.shape != (n, len(self.own_columns)):
            raise ValueError(f"index: expected {n} filled rows, got {index.shape} / {own.shape}")
        if n and not 0 <= index.min() <= index.max() < len(rows):
            raise ValueError(f"index: must lie in [0, {len(rows)})")
        filled = rows[index]
        filled[:, self.own_columns] = own
        data = torch.zeros_like(self.data, device="cpu")
        start = 0
        for i, k in enumerate(size):
            data[i, :k, : self.width] = torch.from_numpy(filled[start : start + k])
            start += k
        return data
