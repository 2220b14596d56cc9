"""The run's log outputs (``deliveries.parquet``, ``aoi.parquet``) and the AoI summary.

A log that never left memory is written in one piece, as always. A log that spooled to
disk during the run (see ``channels.logs.RowLog.spool_into``) is written piece by piece, so
the writing costs about one spool file of memory, not the whole log:

- deliveries keep their order: each spool file becomes one row group;
- AoI records are kept sorted by series (receiver, origin, kind) and step, with the last
  record of a series within a step: a pass counts the rows per receiver, then groups of
  receivers holding at most a spool file's worth of rows are gathered from every file,
  sorted and written in turn, and the summary is computed group by group (a series never
  spans two groups, so the result is that of the whole log).

The frames read back equal those of the one-piece path; only the files' row groups differ.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from channels import logs as rowlogs
from channels.aoi import AoiLog
from channels.network import DeliveryLog
from channels.packets import KIND_NAMES
from cosim.analytics import aoi_frame, aoi_summary
from cosim.outputs import write_parquet
from cosim.rundir import RunDir

__all__ = ["deliveries_frame", "spool_logs", "write_logs"]

SPOOL_PREFIX = ".spool"
"""Spool files of a run directory: ``.spool-aoi-NNNNN.npy``, ``.spool-deliveries-NNNNN.npy``."""


def spool_logs(net: Any, out: Path) -> None:
    """Let the network's logs spill to ``out`` once they grow past ``SPOOL_ROWS`` rows,
    after clearing what an earlier, interrupted run spooled there."""
    for old in out.glob(f"{SPOOL_PREFIX}-*.npy"):
        old.unlink(missing_ok=True)
    net.aoi.spool_into(out / f"{SPOOL_PREFIX}-aoi")
    net.deliveries.spool_into(out / f"{SPOOL_PREFIX}-deliveries")


def write_logs(net: Any, out: Path, steps: int) -> pd.DataFrame:
    """Write both log files into ``out``; return the AoI summary (one row per series)."""
    files = RunDir(out)
    if not (net.deliveries.spooled or net.aoi.spooled):
        write_parquet(files.deliveries, deliveries_frame(net.deliveries))
        aoi = aoi_frame(net.aoi)
        write_parquet(files.aoi, aoi)
        return aoi_summary(aoi, steps)
    _write_chunks(
        files.deliveries,
        _delivery_frames(net.deliveries),
        deliveries_frame(DeliveryLog()),
    )
    summaries: list[pd.DataFrame] = []
    empty = aoi_frame(AoiLog())
    _write_chunks(files.aoi, _aoi_frames(net.aoi, steps, summaries), empty)
    if not summaries:
        return aoi_summary(empty, steps)
    return pd.concat(summaries, ignore_index=True)


def deliveries_frame(log: DeliveryLog) -> pd.DataFrame:
    """The delivery log as a DataFrame (``kind`` as a category)."""
    c = log.columns()
    return pd.DataFrame(
        {
            "slot": np.asarray(c["slot"], dtype=np.int64),
            "receiver": np.asarray(c["receiver"], dtype=np.int32),
            "origin": np.asarray(c["origin"], dtype=np.int32),
            "sender": np.asarray(c["sender"], dtype=np.int32),
            "kind": pd.Categorical.from_codes(
                np.asarray(c["kind"], dtype=np.int8), list(KIND_NAMES)
            ),
            "seq": np.asarray(c["seq"], dtype=np.int64),
            "fragment": np.asarray(c["fragment"], dtype=np.int32),
            "count": np.asarray(c["count"], dtype=np.int32),
            "hops": np.asarray(c["hops"], dtype=np.int32),
            "bits": np.asarray(c["bits"], dtype=np.int64),
            "new": np.asarray(c["new"], dtype=bool),
        }
    )


def _as_log(cls: type, block: np.ndarray) -> Any:
    log = cls()
    log.load(block)
    return log


def _delivery_frames(log: DeliveryLog) -> Any:
    for block in log.chunks():
        yield deliveries_frame(_as_log(DeliveryLog, np.asarray(block)))


def _aoi_frames(log: AoiLog, steps: int, summaries: list[pd.DataFrame]) -> Any:
    col = AoiLog.COLUMNS.index("receiver")
    counts = np.zeros(0, np.int64)
    for block in log.chunks():
        c = np.bincount(np.asarray(block[:, col]))
        counts = np.pad(counts, (0, max(0, len(c) - len(counts))))
        counts[: len(c)] += c
    start = 0
    while start < len(counts):
        end, rows = start, 0
        while end < len(counts) and (end == start or rows + counts[end] <= rowlogs.SPOOL_ROWS):
            rows += int(counts[end])
            end += 1
        parts = [
            np.asarray(block[(block[:, col] >= start) & (block[:, col] < end)])
            for block in log.chunks()
        ]
        group = aoi_frame(_as_log(AoiLog, np.concatenate(parts)))  # sorted, deduplicated
        if len(group):
            summaries.append(aoi_summary(group, steps))
            yield group
        start = end


def _write_chunks(path: Path, frames: Any, empty: pd.DataFrame) -> None:
    """Parquet written a frame (row group) at a time, atomically like ``write_parquet``
    (``empty``, the frame of no rows, when there are none)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    os.close(fd)
    writer = None
    try:
        for df in frames:
            table = pa.Table.from_pandas(df, preserve_index=False)
            if writer is None:
                writer = pq.ParquetWriter(tmp, table.schema, compression="zstd")
            writer.write_table(table)
        if writer is None:  # nothing logged
            return write_parquet(path, empty)
        writer.close()
        writer = None
        os.replace(tmp, path)
    except BaseException:
        if writer is not None:
            writer.close()
        Path(tmp).unlink(missing_ok=True)
        raise
    finally:
        Path(tmp).unlink(missing_ok=True)
