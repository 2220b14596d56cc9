"""Append-only logs of fixed-width integer records (AoI changes, deliveries).

The engine appends a tuple per record, the cheapest thing a hot loop can do; a tuple of
small ints costs about 200 bytes, though, and a long multi-hop run logs millions of
deliveries. So the driver calls :meth:`RowLog.compact` between stretches of the run,
which moves the recent tuples into an int64 block (8 bytes a field) and keeps the same
list object, so that the callers holding its bound ``append`` keep working.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

__all__ = ["COMPACT_ROWS", "RowLog"]

COMPACT_ROWS = 1 << 15  # recent rows worth moving into a block


class RowLog:
    """Records ``COLUMNS`` wide: older ones in int64 blocks, the recent ones in ``rows``."""

    __slots__ = ("_blocks", "_n_blocked", "rows")
    COLUMNS: ClassVar[tuple[str, ...]] = ()

    def __init__(self) -> None:
        self.rows: list[tuple[int, ...]] = []
        self._blocks: list[np.ndarray] = []
        self._n_blocked = 0

    def __len__(self) -> int:
        return self._n_blocked + len(self.rows)

    def compact(self, min_rows: int = 0) -> None:
        """Move the recent rows into a block if there are more than ``min_rows``."""
        n = len(self.rows)
        if n == 0 or n <= min_rows:
            return
        block = np.asarray(self.rows, dtype=np.int64).reshape(n, len(self.COLUMNS))
        block.flags.writeable = False  # array() hands out views of it
        self._blocks.append(block)
        self._n_blocked += n
        self.rows.clear()

    def extend(self, block: np.ndarray) -> None:
        """Append records given as an ``[n, len(COLUMNS)]`` array (copied)."""
        if not len(block):
            return
        self.compact()
        block = np.array(block, dtype=np.int64).reshape(-1, len(self.COLUMNS))
        block.flags.writeable = False
        self._blocks.append(block)
        self._n_blocked += len(block)

    def array(self, start: int = 0) -> np.ndarray:
        """Records ``start`` onwards as one ``[n, len(COLUMNS)]`` int64 array (read-only: it
        may be a view of the log's own storage)."""
        self.compact()
        parts, first = [], 0
        for block in self._blocks:
            if first + len(block) > start:
                parts.append(block[max(0, start - first) :])
            first += len(block)
        if not parts:
            return np.zeros((0, len(self.COLUMNS)), dtype=np.int64)
        return parts[0] if len(parts) == 1 else np.concatenate(parts)

    def columns(self) -> dict[str, np.ndarray]:
        arr = self.array()
        return {c: arr[:, k] for k, c in enumerate(self.COLUMNS)}

    def load(self, arr: np.ndarray) -> None:
        """Replace the contents by ``arr`` (``[n, len(COLUMNS)]``), e.g. from a checkpoint."""
        block = np.array(arr, dtype=np.int64).reshape(-1, len(self.COLUMNS))
        block.flags.writeable = False
        self.rows.clear()
        self._blocks = [block] if len(block) else []
        self._n_blocked = len(block)
