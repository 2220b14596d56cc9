"""Per-agent replay memories of global tuples, each distinct row stored once.

Each agent has its own ring buffer (the tuples that reached it through the network). A
global tuple reaches most agents, so their replays hold mostly the same rows: all but the
receiver's own reward. The rows therefore live in one shared pool, each distinct one
once, and an agent's ring holds the pool slot of each of its rows and its own columns.
A training step gathers every agent's minibatch with one index over the pool. A row is the
learner's ``[s | a | r | s_next | bootstrap]`` (bootstrap: 0.0 after a terminal step, else
1.0) and a trailing always-zero column, which is what padded inputs (agents with fewer
observations than the widest one) gather from.

Rows are matched by a 128-bit BLAKE2 digest of their bytes (own columns zeroed), the way
content-addressed stores are: two different rows would have to share a digest for a
replay to return a wrong one (odds of about 1e-27 for a million rows). Slot 0 is a row of
zeros that unfilled ring entries point to, so they read as zeros. At D = 8 the pool holds
about an eighth of the rows the agents' rings refer to, and a state dict keeps the same.
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
from torch import Tensor

__all__ = ["BatchedReplay"]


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


class BatchedReplay:
    """Ring buffers for ``n_agents`` agents, ``capacity`` rows of ``width`` numbers each,
    over one pool of distinct rows; ``own_columns`` are those that differ between agents
    holding the same tuple (the receiver's reward), kept per agent, beside the pool."""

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
        self._own_idx = np.array(self.own_columns, np.intp)
        self.device = torch.device(device)
        self._host = self.device.type == "cpu"
        self.pos = [0] * n_agents  # next write position
        self.size = [0] * n_agents
        self.added = [0] * n_agents  # total rows ever stored (diagnostics)
        self._clear()

    def _clear(self) -> None:
        """An empty pool (slot 0: the zero row) and rings that all point at slot 0."""
        d, cap = self.n_agents, self.capacity
        self.rows = torch.zeros(min(cap, 1024) + 1, self.width + 1, device=self.device)
        """The pool: slot 0 the zero row, then distinct rows (own columns zero), in no order."""
        self.slots = np.zeros((d, cap), np.int64)
        """The pool slot of every ring entry [agent, position] (0: unfilled)."""
        self.own = torch.zeros(d * cap, len(self.own_columns), device=self.device)
        """Every ring entry's own columns, flat: agent * capacity + position."""
        self._refs = np.zeros(len(self.rows), np.int64)  # ring entries per slot (not 0's)
        self._key: list[bytes | None] = [None] * len(self.rows)
        self._slot_of: dict[bytes, int] = {}
        self._free = list(range(len(self.rows) - 1, 0, -1))  # popped from the end: 1 first

    @property
    def zero_column(self) -> int:
        """Index of the always-zero column of a row."""
        return self.width

    @property
    def pooled(self) -> int:
        """Distinct rows the pool holds now."""
        return len(self._slot_of)

    def add(self, agent: int, rows: Tensor | np.ndarray) -> None:
        """Append ``rows`` ([n, width]) to ``agent``'s ring buffer, overwriting the oldest."""
        if rows.ndim != 2 or rows.shape[1] != self.width:
            raise ValueError(f"rows: expected [n, {self.width}], got {list(rows.shape)}")
        n = rows.shape[0]
        if n == 0:
            return
        if isinstance(rows, Tensor):
            rows = rows.detach().to("cpu", torch.float32).numpy()
        block = np.ascontiguousarray(rows, dtype=np.float32)
        cap = self.capacity
        if n > cap:  # only the newest ``cap`` rows survive a single oversized write
            self.pos[agent] = (self.pos[agent] + n - cap) % cap
            self.added[agent] += n - cap
            block, n = block[n - cap :], cap
        own = block[:, self._own_idx]
        shared = block.copy()
        shared[:, self._own_idx] = 0.0
        p = self.pos[agent]
        new_slots, new_rows = [], []
        ring, refs, slot_of = self.slots[agent], self._refs, self._slot_of
        for j in range(n):
            key = hashlib.blake2b(shared[j].data, digest_size=16).digest()
            slot = slot_of.get(key)
            if slot is None:
                slot = self._take(key)
                refs = self._refs  # a grown pool has new counts
                new_slots.append(slot)
                new_rows.append(j)
            refs[slot] += 1
            q = (p + j) % cap
            old = int(ring[q])
            if old:
                self._release(old)
            ring[q] = slot
        entries = agent * cap + (p + np.arange(n)) % cap
        if self._host:  # numpy's fancy assignment (views made here, so copies stay whole)
            if new_slots:
                self.rows.numpy()[new_slots, : self.width] = shared[new_rows]
            self.own.numpy()[entries] = own
        else:
            if new_slots:
                data = torch.from_numpy(shared[new_rows]).to(self.device)
                self.rows[new_slots, : self.width] = data
            flat = torch.from_numpy(entries).to(self.device)
            self.own[flat] = torch.from_numpy(own).to(self.device)
        self.pos[agent] = (p + n) % cap
        self.size[agent] = min(self.size[agent] + n, cap)
        self.added[agent] += n

    def _take(self, key: bytes) -> int:
        """A free slot for the row with ``key`` (the pool grows by a quarter when none is
        left: a copy of the pool each time, a quarter of it unused at most)."""
        if not self._free:
            old = len(self.rows)
            grow = max(old // 4, 1024)
            self.rows = torch.cat([self.rows, self.rows.new_zeros(grow, self.width + 1)])
            self._refs = np.concatenate([self._refs, np.zeros(grow, np.int64)])
            self._key += [None] * grow
            self._free = list(range(old + grow - 1, old - 1, -1))
        slot = self._free.pop()
        self._slot_of[key] = slot
        self._key[slot] = key
        return slot

    def _release(self, slot: int) -> None:
        """One ring entry fewer points at ``slot``; an unused slot is freed (slot 0, the zero
        row of unfilled entries, never is)."""
        if slot == 0:
            return
        self._refs[slot] -= 1
        if self._refs[slot] == 0:
            key = self._key[slot]
            assert key is not None
            del self._slot_of[key]
            self._key[slot] = None
            self._free.append(slot)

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

    def gather_flat(self, flat: np.ndarray, out: Tensor | None = None) -> Tensor:
        """The rows at ring entries ``flat`` (agent * capacity + position, [n]), with their
        own columns: ``[n, width+1]``, written into ``out`` when given."""
        slots = torch.from_numpy(self.slots.reshape(-1)[flat]).to(self.device)
        out = torch.index_select(self.rows, 0, slots, out=out)
        if self.own_columns:
            entries = torch.from_numpy(np.asarray(flat, np.int64)).to(self.device)
            out[:, self.own_columns] = self.own[entries]
        return out

    def gather(self, idx: np.ndarray) -> Tensor:
        """Rows ``idx`` ([agent, batch]) of each agent's replay: ``[agent, batch, width+1]``."""
        flat = (idx + np.arange(self.n_agents)[:, None] * self.capacity).reshape(-1)
        return self.gather_flat(flat).view(*idx.shape, self.width + 1)

    def agent_rows(self, agent: int, positions: np.ndarray | None = None) -> Tensor:
        """``agent``'s filled rows in ring order (the order they sit in, not of arrival), or
        only those at ring ``positions``."""
        size = self.size[agent]
        where = np.arange(size) if positions is None else np.asarray(positions, np.int64)
        if where.size and not 0 <= where.min() <= where.max() < size:
            raise IndexError(f"positions: must lie in [0, {size})")
        return self.gather_flat(agent * self.capacity + where)

    def stack(self) -> Tensor:
        """The full ``[agent, capacity, width+1]`` stack, zeros where a ring is unfilled (what
        states of format 1 and 2 kept; a copy, D times the pool's memory at worst)."""
        idx = np.tile(np.arange(self.capacity), (self.n_agents, 1))
        return self.gather(idx)

    def state_dict(self) -> dict[str, Any]:
        """The filled rows, each distinct one once (``rows``, own columns zeroed), every
        filled row's index into them in agent order (``index``) and its own columns
        (``own``)."""
        filled = [self.slots[i, :n] for i, n in enumerate(self.size)]
        entries = np.concatenate(
            [i * self.capacity + np.arange(n) for i, n in enumerate(self.size)]
        )
        used, index = np.unique(np.concatenate(filled), return_inverse=True)
        return {
            "rows": self.rows[torch.from_numpy(used).to(self.device), : self.width].cpu(),
            "index": torch.from_numpy(index.astype(np.int64)),
            "own": self.own[torch.from_numpy(entries).to(self.device)].cpu(),
            "pos": list(self.pos),
            "size": list(self.size),
            "added": list(self.added),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`, or the full ``data`` stack earlier versions kept."""
        size = [int(s) for s in state["size"]]
        if len(size) != self.n_agents or not all(0 <= n <= self.capacity for n in size):
            raise ValueError(f"size: expected {self.n_agents} sizes in [0, {self.capacity}]")
        pos = [int(p) for p in state["pos"]]
        if len(pos) != self.n_agents or not all(0 <= p < self.capacity for p in pos):
            raise ValueError(f"pos: expected {self.n_agents} positions in [0, {self.capacity})")
        per_agent = (
            self._unpack_stack(state, size) if "data" in state else self._unpack(state, size)
        )
        self._clear()
        for i, rows in enumerate(per_agent):
            self.pos[i] = 0
            self.add(i, rows)
        self.pos, self.size = pos, size
        self.added = [int(a) for a in state["added"]]

    def _unpack_stack(self, state: dict[str, Any], size: list[int]) -> list[np.ndarray]:
        data = torch.as_tensor(state["data"]).cpu()
        want = (self.n_agents, self.capacity, self.width + 1)
        if tuple(data.shape) != want:
            raise ValueError(f"data: expected shape {want}, got {tuple(data.shape)}")
        return [data[i, :n, : self.width].numpy() for i, n in enumerate(size)]

    def _unpack(self, state: dict[str, Any], size: list[int]) -> list[np.ndarray]:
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
        return np.split(filled, np.cumsum(size)[:-1])
