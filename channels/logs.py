"""Append-only logs of fixed-width integer records (AoI changes, deliveries).

The engine appends a tuple per record, the cheapest thing a hot loop can do; a tuple of
small ints costs about 200 bytes, though, and a long multi-hop run logs millions of
deliveries. So the driver calls :meth:`RowLog.compact` between stretches of the run,
which moves the recent tuples into an int64 block (8 bytes a field) and keeps the same
list object, so that the callers holding its bound ``append`` keep working.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import ClassVar

import numpy as np

__all__ = ["COMPACT_ROWS", "SPOOL_ROWS", "RowLog"]

COMPACT_ROWS = 1 << 15  # recent rows worth moving into a block
SPOOL_ROWS = 1 << 21
"""Rows held in memory before a log with a spool directory writes them out (2 M rows: about
176 MB of deliveries); what is written out is read back one file at a time."""


class RowLog:
    """Records ``COLUMNS`` wide: older ones in int64 blocks, the recent ones in ``rows``."""

    __slots__ = ("_blocks", "_n_blocked", "_n_spooled", "_spool", "_spool_to", "rows")
    COLUMNS: ClassVar[tuple[str, ...]] = ()

    def __init__(self) -> None:
        self.rows: list[tuple[int, ...]] = []
        self._blocks: list[np.ndarray] = []
        self._n_blocked = 0
        self._spool: list[tuple[Path, int]] = []  # files written out, oldest first, and rows
        self._n_spooled = 0
        self._spool_to: Path | None = None  # the prefix of the spool's file names

    def __len__(self) -> int:
        return self._n_spooled + self._n_blocked + len(self.rows)

    def spool_into(self, prefix: Path) -> None:
        """Keep at most about ``SPOOL_ROWS`` rows in memory from now on: older blocks go to
        ``<prefix>-NNNNN.npy`` files (a long dense run's logs then cost disk, not memory)."""
        self._spool_to = prefix

    @property
    def spooled(self) -> bool:
        """Whether some rows live in spool files (then read them with :meth:`chunks`)."""
        return bool(self._spool)

    def spool_files(self) -> list[Path]:
        return [path for path, _ in self._spool]

    def _spill(self) -> None:
        assert self._spool_to is not None
        path = self._spool_to.with_name(f"{self._spool_to.name}-{len(self._spool):05d}.npy")
        block = np.concatenate(self._blocks) if len(self._blocks) > 1 else self._blocks[0]
        path.parent.mkdir(parents=True, exist_ok=True)
        np.save(path, block, allow_pickle=False)
        self._spool.append((path, len(block)))
        self._n_spooled += len(block)
        self._blocks, self._n_blocked = [], 0

    def chunks(self, start: int = 0) -> Iterator[np.ndarray]:
        """Records ``start`` onwards, a spool file or the blocks in memory at a time (each a
        read-only ``[n, len(COLUMNS)]`` int64 array)."""
        self.compact()
        first = 0
        for path, n in self._spool:
            if first + n > start:
                arr = np.load(path, mmap_mode="r", allow_pickle=False)
                yield arr[max(0, start - first) :]
                del arr
            first += n
        for block in self._blocks:
            if first + len(block) > start:
                yield block[max(0, start - first) :]
            first += len(block)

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
        if self._spool_to is not None and self._n_blocked >= SPOOL_ROWS:
            self._spill()

    def extend(self, block: np.ndarray) -> None:
        """Append records given as an ``[n, len(COLUMNS)]`` array (copied)."""
        if not len(block):
            return
        self.compact()
        block = np.array(block, dtype=np.int64).reshape(-1, len(self.COLUMNS))
        block.flags.writeable = False
        self._blocks.append(block)
        self._n_blocked += len(block)
        if self._spool_to is not None and self._n_blocked >= SPOOL_ROWS:
            self._spill()

    def array(self, start: int = 0) -> np.ndarray:
        """Records ``start`` onwards as one ``[n, len(COLUMNS)]`` int64 array (read-only: it
        may be a view of the log's own storage)."""
        parts = list(self.chunks(start))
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
        self._spool, self._n_spooled = [], 0  # files of a run before: overwritten next
        if self._spool_to is not None and self._n_blocked >= SPOOL_ROWS:
            self._spill()
