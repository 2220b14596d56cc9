"""One sweep at a time per output directory: OUT/.sweep.lock, its refusals and takeovers."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import yaml

import cosim.sweep
from cosim.cli import main
from cosim.configload import ConfigError
from cosim.sweep import LOCK, run_sweep

SCENARIO = {
    "name": "t",
    "steps": 200,
    "network": {
        "topology": {"kind": "full", "n_agents": 2},
        "channel": {"kind": "bernoulli", "p": 0.3},
    },
    "traffic": {},
    "sweep": {"seeds": [0, 1]},
}


def _write(path: Path, data: dict) -> Path:
    path.write_text(yaml.safe_dump(data))
    return path


def _lock(out: Path, pid: int, host: str | None = None) -> Path:
    out.mkdir(parents=True, exist_ok=True)
    holder = {"pid": pid, "host": host or socket.gethostname(), "started": "2024-01-01T00:00:00"}
    (out / LOCK).write_text(json.dumps(holder))
    return out / LOCK


def _tree(d: Path) -> dict[str, tuple[int, bytes | None]]:
    """Every path under ``d`` with its mtime and content: what "nothing changed" compares."""
    return {
        str(p.relative_to(d)): (p.stat().st_mtime_ns, p.read_bytes() if p.is_file() else None)
        for p in sorted(d.rglob("*"))
    }


def _sweep(f: Path, out: Path, *extra: str) -> list[str]:
    return ["sweep", str(f), "--out", str(out), "--workers", "0", "--quiet", *extra]


def _lines(text: str) -> list[str]:
    return text.strip().splitlines()


@pytest.fixture
def live_pid() -> Iterator[int]:
    """The pid of a process that runs for the duration of the test (a sibling sweep)."""
    proc = subprocess.Popen(["sleep", "60"])
    try:
        yield proc.pid
    finally:
        proc.kill()
        proc.wait()


@pytest.fixture
def dead_pid() -> int:
    """The pid of a process that has ended (and been reaped)."""
    proc = subprocess.Popen(["true"])
    proc.wait()
    return proc.pid


@pytest.fixture
def half_done(tmp_path: Path) -> tuple[Path, Path]:
    """A sweep directory a second sweep would change: one run finished, one partial."""
    f, out = _write(tmp_path / "s.yaml", SCENARIO), tmp_path / "out"
    run_sweep(f, out, workers=0, progress=False)
    (out / "t/seed_1/summary.json").unlink()
    return f, out


def test_live_lock_refuses_with_one_line_and_changes_nothing(
    half_done: tuple[Path, Path], live_pid: int, capsys: pytest.CaptureFixture[str]
) -> None:
    f, out = half_done
    _lock(out, live_pid)
    before = _tree(out)
    assert main(_sweep(f, out)) == 2
    err = _lines(capsys.readouterr().err)
    assert len(err) == 1, err
    assert err[0].startswith(f"error: --out: {out} is in use by another sweep (pid {live_pid} ")
    assert f"on {socket.gethostname()}" in err[0]
    assert _tree(out) == before  # the partial run is not deleted, sweep.json not rewritten


def test_a_running_sweep_is_refused_and_its_lock_removed_after_sigint(tmp_path: Path) -> None:
    """A real sibling sweep (local process pool) holds the lock while it runs; Ctrl-C stops
    it gracefully and the lock goes with it."""
    data = {**SCENARIO, "steps": 2_000_000}
    f, out = _write(tmp_path / "s.yaml", data), tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-m", "cosim", "sweep", str(f), "--out", str(out), "--workers", "1"],
        start_new_session=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.monotonic() + 60
        while not (out / "sweep.json").is_file():
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline
            time.sleep(0.02)
        holder = json.loads((out / LOCK).read_text())
        assert holder["pid"] == proc.pid and holder["host"] == socket.gethostname()
        with pytest.raises(ConfigError, match=f"in use by another sweep \\(pid {proc.pid} "):
            run_sweep(f, out, workers=0, progress=False)
        time.sleep(1.0)  # the spawned worker starts its first run
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 130, err
    assert not (out / LOCK).exists()
    assert "warning" not in err


def test_stale_lock_of_this_host_is_taken_over_with_a_warning(
    tmp_path: Path, dead_pid: int, capsys: pytest.CaptureFixture[str]
) -> None:
    f, out = _write(tmp_path / "s.yaml", SCENARIO), tmp_path / "out"
    lock = _lock(out, dead_pid)
    assert main(_sweep(f, out)) == 0
    err = _lines(capsys.readouterr().err)
    warnings = [line for line in err if line.startswith("warning:")]
    assert warnings == [
        f"warning: {lock}: taking over a lock of a sweep that is no longer running "
        f"(pid {dead_pid} on {socket.gethostname()}, started 2024-01-01T00:00:00)"
    ]
    assert not lock.exists()
    assert len(list(out.glob("t/seed_*/summary.json"))) == 2


def test_lock_naming_this_very_process_is_stale(tmp_path: Path) -> None:
    """A container restarted with the same pids: the pid is ours, but we hold no lock."""
    f, out = _write(tmp_path / "s.yaml", SCENARIO), tmp_path / "out"
    _lock(out, os.getpid())
    assert run_sweep(f, out, workers=0, progress=False).exit_code == 0
    assert not (out / LOCK).exists()


@pytest.mark.parametrize(
    "content", [b"", b"{not json", b'{"pid": 0, "host": "x"}', b"[1, 2]"], ids=repr
)
def test_unreadable_lock_is_taken_over(
    tmp_path: Path, content: bytes, capsys: pytest.CaptureFixture[str]
) -> None:
    f, out = _write(tmp_path / "s.yaml", SCENARIO), tmp_path / "out"
    out.mkdir()
    (out / LOCK).write_bytes(content)
    assert run_sweep(f, out, workers=0, progress=False).exit_code == 0
    err = _lines(capsys.readouterr().err)
    assert err == [f"warning: {out / LOCK}: taking over a lock that cannot be read"]
    assert not (out / LOCK).exists()
    assert sorted(p.name for p in out.iterdir()) == ["sweep.json", "t"]  # nothing left aside


def test_lock_of_another_host_is_honoured(
    half_done: tuple[Path, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    f, out = half_done
    lock = _lock(out, 12345, host="elsewhere.example")
    before = _tree(out)
    assert main(_sweep(f, out)) == 2
    err = _lines(capsys.readouterr().err)
    assert err == [
        f"error: --out: {out} is in use by another sweep (pid 12345 on elsewhere.example, "
        f"started 2024-01-01T00:00:00); if that sweep is no longer running, delete {lock} "
        "and run again"
    ]
    assert _tree(out) == before


def test_lock_is_held_while_the_runs_run_and_removed_after(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    f, out = _write(tmp_path / "s.yaml", SCENARIO), tmp_path / "out"
    seen = []
    real = cosim.sweep.run_to_dir

    def spying(sc, path, **kw):  # type: ignore[no-untyped-def]
        seen.append(json.loads((out / LOCK).read_text()))
        return real(sc, path, **kw)

    monkeypatch.setattr(cosim.sweep, "run_to_dir", spying)
    assert run_sweep(f, out, workers=0, progress=False).exit_code == 0
    assert [(h["pid"], h["host"]) for h in seen] == [(os.getpid(), socket.gethostname())] * 2
    assert not (out / LOCK).exists()
    # the next sweep into the same directory takes the lock anew (and finds nothing to do)
    assert run_sweep(f, out, workers=0, progress=False).skipped == 2


def test_lock_is_removed_after_a_failing_run_and_an_escaping_error(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    f, out = _write(tmp_path / "s.yaml", SCENARIO), tmp_path / "out"
    real = cosim.sweep.run_to_dir

    def failing(sc, path, **kw):  # type: ignore[no-untyped-def]
        if sc.seed == 1:
            raise RuntimeError("boom")
        return real(sc, path, **kw)

    monkeypatch.setattr(cosim.sweep, "run_to_dir", failing)
    assert run_sweep(f, out, workers=0, progress=False).exit_code == 1
    assert not (out / LOCK).exists()

    def interrupted(sc, path, **kw):  # type: ignore[no-untyped-def]
        raise KeyboardInterrupt

    monkeypatch.setattr(cosim.sweep, "run_to_dir", interrupted)
    with pytest.raises(KeyboardInterrupt):
        run_sweep(f, out, workers=0, progress=False)
    assert not (out / LOCK).exists()


def test_an_invalid_sweep_creates_no_directory(tmp_path: Path) -> None:
    f = _write(tmp_path / "s.yaml", {**SCENARIO, "sweep": {"grid": {"network.chanel.p": [0.1]}}})
    with pytest.raises(ConfigError):
        run_sweep(f, tmp_path / "out", workers=0, progress=False)
    assert not (tmp_path / "out").exists()


def test_dask_backend_takes_the_lock_before_connecting(tmp_path: Path, live_pid: int) -> None:
    f, out = _write(tmp_path / "s.yaml", SCENARIO), tmp_path / "out"
    _lock(out, live_pid)
    with pytest.raises(ConfigError, match=f"^--out: .* in use by another sweep \\(pid {live_pid} "):
        run_sweep(f, out, backend="dask", scheduler="tcp://127.0.0.1:9", progress=False)
    assert sorted(p.name for p in out.iterdir()) == [LOCK]


def test_dask_backend_holds_the_lock(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import logging

    distributed = pytest.importorskip("distributed")
    f, out = _write(tmp_path / "s.yaml", SCENARIO), tmp_path / "out"
    seen = []
    real = cosim.sweep.run_to_dir

    def spying(sc, path, **kw):  # type: ignore[no-untyped-def]
        seen.append(json.loads((out / LOCK).read_text())["pid"])
        return real(sc, path, **kw)

    monkeypatch.setattr(cosim.sweep, "run_to_dir", spying)
    with distributed.LocalCluster(
        n_workers=1,
        threads_per_worker=1,
        processes=False,
        dashboard_address=":0",
        silence_logs=logging.ERROR,
    ) as cluster:
        res = run_sweep(f, out, backend="dask", scheduler=cluster.scheduler_address, progress=False)
    assert (res.ran, res.failed) == (2, [])
    assert seen == [os.getpid()] * 2
    assert not (out / LOCK).exists()
