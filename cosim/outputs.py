"""Writing run results: atomic files, so a crash never leaves a half-written result."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any

import pandas as pd


def check_writable(out: Path) -> None:
    """Fail at once, in one line, when ``out`` cannot take files (a read-only filesystem, no
    permission, a file in the way), rather than after the run has computed its results."""
    from cosim.configload import ConfigError

    here = out
    while not here.exists() and here != here.parent:  # creates nothing: the run will
        here = here.parent
    try:
        if not here.is_dir():
            raise NotADirectoryError(20, "Not a directory", str(here))
        fd, probe = tempfile.mkstemp(prefix=".write-probe.", dir=here)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise ConfigError("--out", f"{out} cannot be written: {exc.strerror or exc}") from None


def atomic_write_bytes(path: Path, data: bytes, *, durable: bool = False) -> None:
    """Write to a temporary file beside ``path``, then rename: a reader sees the old file
    or the whole new one, never a part. ``durable`` also flushes it to disk before the
    rename (checkpoints: they must survive a crash of the machine, not only of the run)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            if durable:
                fh.flush()
                os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_text(path: Path, text: str) -> None:
    atomic_write_bytes(path, text.encode())


def write_json(path: Path, obj: Any) -> None:
    write_text(path, json.dumps(obj, indent=2, sort_keys=False) + "\n")


def write_parquet(path: Path, df: pd.DataFrame) -> None:
    """Parquet without pandas' wall-clock metadata, so equal frames give equal files."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    path.parent.mkdir(parents=True, exist_ok=True)
    table = pa.Table.from_pandas(df, preserve_index=False)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    os.close(fd)
    try:
        pq.write_table(table, tmp, compression="zstd")
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
