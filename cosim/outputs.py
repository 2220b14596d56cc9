"""Writing run results: atomic files, so a crash never leaves a half-written result."""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from pathlib import Path
from typing import Any

import pandas as pd

SEAL = b"COSIMCK1"
"""Magic of a sealed file: the magic, the SHA-256 of the payload, the payload."""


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


def damaged(path: Path, exc: BaseException) -> Exception:
    """The one-line error for a checkpoint file that cannot be read back."""
    from cosim.configload import ConfigError

    why = " ".join(str(exc).split())[:120] or type(exc).__name__
    return ConfigError(
        "--resume",
        f"checkpoint {path} is damaged and cannot be read ({why}); "
        f"delete {path.parent} to run it again from the start",
    )


def seal(data: bytes) -> bytes:
    """``data`` behind a checksum, so damage on disk is found when it is read back."""
    return SEAL + hashlib.sha256(data).digest() + data


def read_sealed(path: Path) -> bytes:
    """The payload of a file written with :func:`seal` (checked), or of an older unsealed
    file as it is; a damaged one raises the one-line :func:`damaged` error."""
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise damaged(path, exc) from None
    if not raw.startswith(SEAL):
        return raw
    n = len(SEAL)
    digest, payload = raw[n : n + 32], raw[n + 32 :]
    if hashlib.sha256(payload).digest() != digest:
        raise damaged(path, ValueError("checksum mismatch"))
    return payload
