"""Checkpoints of both kinds of run, in one place: their payloads (a network-only run's
``numpy.savez`` arrays with the metadata as JSON, a learning run's ``torch.save`` blob), the
append-only log parts they list, and the two generations every checkpoint is kept in, so a
damaged newest one still leaves a way back.

Every checkpoint (a learning run's ``checkpoint.pt``, a network-only run's
``checkpoint.npz``) is written sealed (a SHA-256 of its payload in front), flushed to disk
and renamed into place; the one it replaces is kept as ``<name>.prev``. The order is: the new
file is complete on disk under a temporary name, the current one becomes the previous, the
new one becomes the current. A crash at any point leaves at least one complete generation.

Resuming tries the newest generation and, if it is damaged (truncated, a flipped bit, a log
part missing or short), the previous one, saying so in one line. The append-only log parts
need no generations of their own: a checkpoint lists the parts it needs, a newer part is
written under a new name before its checkpoint, so the previous generation's parts are never
overwritten while it is still the previous one.
"""

from __future__ import annotations

import hashlib
import io
import os
import sys
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

import numpy as np

from cosim.configload import ConfigError
from cosim.outputs import atomic_write_bytes
from cosim.rundir import CHECKPOINTS, RUN_FILES, RunDir, log_parts_glob

if TYPE_CHECKING:
    from channels.engine import NetworkEngine

__all__ = [
    "DamagedCheckpoint",
    "LogParts",
    "check_resumable",
    "damaged",
    "exists",
    "load_log_parts",
    "load_newest",
    "npz_bytes",
    "previous",
    "read_npz",
    "read_sealed",
    "read_torch",
    "remove",
    "save_log_part",
    "seal",
    "torch_bytes",
    "write",
]

SEAL = b"COSIMCK1"
"""Magic of a sealed file: the magic, the SHA-256 of the payload, the payload."""

T = TypeVar("T")


class DamagedCheckpoint(ConfigError):
    """A checkpoint file (or a part it lists) that cannot be read back as written."""


def damaged(path: Path, exc: BaseException) -> DamagedCheckpoint:
    """The one-line error for a checkpoint file that cannot be read back."""
    why = " ".join(str(exc).split())[:120] or type(exc).__name__
    return DamagedCheckpoint(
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


def previous(path: Path) -> Path:
    """Where the generation before ``path`` is kept."""
    return path.with_name(path.name + ".prev")


def set_aside(path: Path) -> Path:
    """Where a damaged newest generation is kept once the previous one replaced it."""
    return path.with_name(path.name + ".damaged")


def exists(path: Path) -> bool:
    """Whether a run left a checkpoint at ``path`` (either generation)."""
    return path.is_file() or previous(path).is_file()


def write(path: Path, payload: bytes) -> None:
    """Write ``payload`` sealed as the newest generation at ``path``, keeping the current
    one as the previous generation (see the module docstring for the order)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(seal(payload))
            fh.flush()
            os.fsync(fh.fileno())
        if path.is_file():
            os.replace(path, previous(path))
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    _sync_dir(path.parent)


def _sync_dir(directory: Path) -> None:
    """Flush the renames themselves (the directory entries) where the platform allows it."""
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def load_newest(path: Path, load: Callable[[Path], T]) -> T:
    """``load(path)``, or ``load`` of the previous generation when the newest is damaged or
    missing (one line on stderr says so); a one-line error when neither can be used."""
    prev = previous(path)
    if not path.is_file():
        if not prev.is_file():
            raise ConfigError("--resume", f"no checkpoint in {path.parent}")
        newest_problem = "missing"
    else:
        try:
            return load(path)
        except DamagedCheckpoint as exc:
            if not prev.is_file():
                raise
            newest_problem = _why(exc)
    try:
        result = load(prev)
    except DamagedCheckpoint as exc:
        raise ConfigError(
            "--resume",
            f"no usable checkpoint in {path.parent}: the newest is {newest_problem}, the "
            f"previous is {_why(exc)}; delete {path.parent} to run it again from the start",
        ) from None
    # the previous generation becomes the newest again, so the next checkpoint keeps it as
    # its previous one; a damaged newest is set aside for inspection, not deleted
    if path.is_file():
        os.replace(path, set_aside(path))
    os.replace(prev, path)
    print(
        f"warning: checkpoint {path.name} is {newest_problem}; resuming from the previous "
        f"one (the damaged file is kept as {set_aside(path).name})",
        file=sys.stderr,
        flush=True,
    )
    return result


def _why(exc: DamagedCheckpoint) -> str:
    text = exc.problem
    return "damaged" + (f" ({text.split('(', 1)[1].split(')', 1)[0]})" if "(" in text else "")


def remove(path: Path, parts_glob: str | None = None) -> None:
    """Delete both generations of a checkpoint, then the log parts matching ``parts_glob``
    and temporary files a kill left behind (a finished run's outputs replace them). The
    generations go first: a kill part way leaves parts no checkpoint lists, never a
    checkpoint whose parts are gone."""
    for p in (path, previous(path), set_aside(path)):
        p.unlink(missing_ok=True)
    if parts_glob:
        for part in path.parent.glob(parts_glob):
            part.unlink(missing_ok=True)
    for tmp in path.parent.glob(f".{path.name}.*"):
        tmp.unlink(missing_ok=True)


def tidy_finished(out: Path) -> None:
    """Remove what a finished run (``summary.json`` present) no longer needs: checkpoints a
    kill left while they were being removed, and temporary files of interrupted writes."""
    if not RunDir(out).finished:
        return
    for name in CHECKPOINTS:
        remove(out / name, log_parts_glob(name))
        for tmp in out.glob(f".{Path(name).stem}.log-*.npz.*"):
            tmp.unlink(missing_ok=True)
    for name in RUN_FILES:
        for tmp in out.glob(f".{name}.*"):
            tmp.unlink(missing_ok=True)
    for spool in out.glob(".spool-*.npy"):  # logs spooled during the run, now written
        spool.unlink(missing_ok=True)


@dataclass
class LogParts:
    """The append-only part files that hold a checkpointed run's logs.

    The AoI and delivery logs only grow, so each checkpoint writes just the rows added
    since the previous one into a new part file, and the checkpoint proper (the network
    state, rewritten each time) lists the parts. A long run's checkpoints then cost what
    was added, not the whole log again.
    """

    files: list[str]
    saved: tuple[int, int] = (0, 0)  # AoI rows, delivery rows already in the parts


def npz_bytes(**arrays: np.ndarray) -> bytes:
    """A network-only checkpoint's or a log part's payload (``numpy.savez``, no pickles)."""
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def read_npz(path: Path) -> dict[str, np.ndarray]:
    """All arrays of a checkpoint or log part (checksum checked; older files too)."""
    data = read_sealed(path)
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except Exception as exc:  # truncated or corrupted: zip or npy header errors
        raise damaged(path, exc) from None


def save_log_part(
    net: NetworkEngine, path: Path, parts: LogParts
) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """Write the log rows added since the last checkpoint as the next part file beside
    ``path``; return the network state and the arrays left for the checkpoint proper.

    The part goes first: a crash before the checkpoint is rewritten leaves the previous
    checkpoint, which lists only the parts before this one (this one is overwritten next).
    """
    state, arrays = net.state_dict(parts.saved)
    name = f"{path.stem}.log-{len(parts.files):05d}.npz"
    part = npz_bytes(aoi_rows=arrays.pop("aoi_rows"), delivery_rows=arrays.pop("delivery_rows"))
    atomic_write_bytes(path.with_name(name), seal(part), durable=True)
    parts.files.append(name)
    parts.saved = (state["log_rows"][0], state["log_rows"][1])
    return state, arrays


def load_log_parts(
    path: Path, files: list[str], counted: list[int]
) -> tuple[LogParts, dict[str, np.ndarray]]:
    """Read the log parts a checkpoint lists (``aoi_rows``, ``delivery_rows``), checking
    that they add up to the rows the checkpoint ``counted``."""
    logs: dict[str, list[np.ndarray]] = {"aoi_rows": [], "delivery_rows": []}
    for name in files:
        part = path.with_name(name)
        if not part.is_file():
            raise ConfigError("--resume", f"checkpoint part {part} is missing")
        z = read_npz(part)
        for key, chunks in logs.items():
            if key not in z:
                raise damaged(part, KeyError(key))
            chunks.append(z[key])
    from channels.network import DeliveryLog

    widths = {"aoi_rows": 5, "delivery_rows": len(DeliveryLog.COLUMNS)}
    arrays = {
        key: np.concatenate(chunks).reshape(-1, widths[key])
        if chunks
        else np.zeros((0, widths[key]), np.int64)
        for key, chunks in logs.items()
    }
    saved = (len(arrays["aoi_rows"]), len(arrays["delivery_rows"]))
    if list(saved) != list(counted):
        raise ConfigError("--resume", f"checkpoint parts in {path.parent} do not add up")
    return LogParts(list(files), saved), arrays


def torch_bytes(blob: dict[str, Any]) -> bytes:
    """A learning checkpoint's payload: ``torch.save`` of tensors, plain containers and
    JSON strings only, so it loads back with ``weights_only=True``."""
    import torch

    buf = io.BytesIO()
    torch.save(blob, buf)
    return buf.getvalue()


def read_torch(path: Path) -> dict[str, Any]:
    """The blob of a learning checkpoint (checksum checked; older unsealed files too)."""
    import torch

    data = read_sealed(path)
    try:
        return torch.load(io.BytesIO(data), weights_only=True)
    except Exception as exc:  # truncated or corrupted: zip or pickle errors
        raise damaged(path, exc) from None


def check_resumable(path: Path, setting: str) -> None:
    """Refuse ``--resume`` in one line where there is nothing to resume from: a finished run
    (tidied first), or no checkpoint at ``path`` (``setting`` turns checkpoints on)."""
    out = path.parent
    if RunDir(out).finished:
        tidy_finished(out)
        raise ConfigError(
            "--resume", f"{out} holds a finished run; run without --resume to redo it"
        )
    if not exists(path):
        raise ConfigError("--resume", f"no checkpoint in {out} (set {setting})")
