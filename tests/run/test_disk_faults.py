"""A full disk or an unwritable output directory: one line, a distinct exit code, and no run
left looking complete (``summary.json`` is the completion mark, written last)."""

from __future__ import annotations

import contextlib
import errno
import io
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest
import yaml
from builders import TINY_3DPG

from cosim import checkpoints
from cosim.cli import EXIT_NO_SPACE, EXIT_USER_ERROR, main

LEARN = {
    "name": "disk",
    "steps": 150,
    "task": {"kind": "spread"},
    "learner": dict(TINY_3DPG),
    "train": {"checkpoint_every": 1, "eval_every": 0},
}


def _cli(*args: str) -> tuple[int, str]:
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        rc = main(list(args))
    return rc, err.getvalue()


def _scenario(tmp: Path) -> Path:
    f = tmp / "s.yaml"
    f.write_text(yaml.safe_dump(LEARN))
    return f


def _no_space(path: object) -> OSError:
    return OSError(errno.ENOSPC, "No space left on device", str(path))


def _assert_not_complete(out: Path) -> None:
    assert not (out / "summary.json").exists()
    assert not [p for p in out.iterdir() if p.name.startswith(".")]  # no temporary files


def test_disk_full_while_writing_the_results(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import pyarrow.parquet as pq

    real = pq.write_table

    def write_table(table, where, **kw):  # type: ignore[no-untyped-def]
        if "epochs" in str(where):
            with open(where, "wb") as fh:  # a part of it made it to disk
                fh.write(b"PAR1")
            raise _no_space(where)
        return real(table, where, **kw)

    monkeypatch.setattr(pq, "write_table", write_table)
    out = tmp_path / "run"
    rc, err = _cli("run", str(_scenario(tmp_path)), "--out", str(out), "--quiet")
    assert rc == EXIT_NO_SPACE, err
    assert len(err.strip().splitlines()) == 1
    assert err.startswith("error: --out: no space left writing ") and "epochs.parquet" in err
    _assert_not_complete(out)
    assert not (out / "epochs.parquet").exists()


def test_disk_full_while_checkpointing_then_resume(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The checkpoint being written is lost, the one before is kept, and resuming gives
    the results of a run never interrupted."""
    f = _scenario(tmp_path)
    assert _cli("run", str(f), "--out", str(tmp_path / "ref"), "--quiet")[0] == 0
    real, calls = checkpoints.seal, []

    def seal(data: bytes) -> bytes:
        calls.append(1)
        if len(calls) == 3:
            raise _no_space("checkpoint.pt")
        return real(data)

    monkeypatch.setattr(checkpoints, "seal", seal)
    out = tmp_path / "run"
    rc, err = _cli("run", str(f), "--out", str(out), "--quiet")
    assert rc == EXIT_NO_SPACE and len(err.strip().splitlines()) == 1, err
    _assert_not_complete(out)
    assert (out / "checkpoint.pt").is_file()  # the second epoch's, whole
    monkeypatch.undo()
    rc, err = _cli("run", str(f), "--out", str(out), "--resume", "--quiet")
    assert rc == 0, err
    for name in ("epochs.parquet", "aoi.parquet", "deliveries.parquet"):
        pd.testing.assert_frame_equal(
            pd.read_parquet(out / name), pd.read_parquet(tmp_path / "ref" / name)
        )


@pytest.mark.parametrize("code", [errno.EROFS, errno.EACCES])
def test_read_only_output_is_refused_before_the_run(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, code: int
) -> None:
    import cosim.outputs
    import cosim.runner

    def mkstemp(*a: object, **kw: object) -> tuple[int, str]:
        raise OSError(code, "Read-only file system" if code == errno.EROFS else "Permission")

    def never(*a: object, **kw: object) -> None:
        raise AssertionError("the run started")

    monkeypatch.setattr(cosim.outputs.tempfile, "mkstemp", mkstemp)
    monkeypatch.setattr(cosim.runner, "run_to_dir", never)
    rc, err = _cli("run", str(_scenario(tmp_path)), "--out", str(tmp_path / "o"), "--quiet")
    assert rc == EXIT_USER_ERROR and len(err.strip().splitlines()) == 1, err
    assert err.startswith(f"error: --out: {tmp_path / 'o'} cannot be written: ")


def test_a_write_refused_mid_run_is_one_line(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Permissions taken away while the run goes on."""
    import cosim.outputs

    real = cosim.outputs.atomic_write_bytes

    def refuse(path: Path, data: bytes, **kw: object) -> None:
        if path.name == "config.yaml":
            raise OSError(errno.EACCES, "Permission denied", str(path))
        real(path, data, **kw)  # type: ignore[arg-type]

    monkeypatch.setattr(cosim.outputs, "atomic_write_bytes", refuse)
    out = tmp_path / "run"
    rc, err = _cli("run", str(_scenario(tmp_path)), "--out", str(out), "--quiet")
    assert rc == EXIT_USER_ERROR and len(err.strip().splitlines()) == 1, err
    assert "cannot write" in err and "config.yaml" in err
    _assert_not_complete(out)


def test_output_under_a_file_through_the_console_script(tmp_path: Path) -> None:
    blocker = tmp_path / "a-file"
    blocker.write_text("x")
    f = _scenario(tmp_path)
    for cmd in (["run", str(f)], ["sweep", str(f)]):
        r = subprocess.run(
            [sys.executable, "-m", "cosim", *cmd, "--out", str(blocker / "out"), "--quiet"],
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
        assert r.stderr.startswith("error: --out: ") and "cannot be written" in r.stderr
