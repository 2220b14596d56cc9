"""Sweep execution: resume after an interruption, skipping finished runs, failures, Dask."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
import yaml

import cosim.sweep
from cosim.sweep import run_sweep

WALL = {"wall_s", "agent_slots_per_s", "steps_per_s", "train_s"}
SCENARIO = {
    "name": "t",
    "steps": 300,
    "network": {
        "topology": {"kind": "full", "n_agents": 2},
        "channel": {"kind": "bernoulli", "p": 0.3},
    },
    "traffic": {},
    "sweep": {"seeds": [0, 1], "grid": {"network.channel.p": [0.3679, 0.05]}},
}


def _write(path: Path, data: dict) -> Path:
    path.write_text(yaml.safe_dump(data))
    return path


def _results(out: Path) -> dict[str, dict]:
    """Per run: summary minus wall-clock fields, and every parquet as a DataFrame."""
    index = json.loads((out / "sweep.json").read_text())
    res = {}
    for r in index["runs"]:
        d = out / r["id"]
        summary = json.loads((d / "summary.json").read_text())
        res[r["id"]] = {
            "status": r["status"],
            "summary": {k: v for k, v in summary.items() if k not in WALL},
            "config": (d / "config.yaml").read_text(),
            **{p.name: pd.read_parquet(p) for p in sorted(d.glob("*.parquet"))},
        }
    return res


def _assert_same(a: dict[str, dict], b: dict[str, dict]) -> None:
    assert a.keys() == b.keys()
    for run_id in a:
        ra, rb = a[run_id], b[run_id]
        assert ra.keys() == rb.keys(), run_id
        for k in ra:
            if isinstance(ra[k], pd.DataFrame):
                pd.testing.assert_frame_equal(ra[k], rb[k], obj=f"{run_id}/{k}")
            else:
                assert ra[k] == rb[k], (run_id, k)


def _status(out: Path) -> dict[str, str]:
    try:
        return {r["id"]: r["status"] for r in json.loads((out / "sweep.json").read_text())["runs"]}
    except (OSError, ValueError):
        return {}


def _count_runs(monkeypatch: pytest.MonkeyPatch, out: Path) -> list[str]:
    """The run ids the sweep runs from now on (in this process), in order."""
    calls: list[str] = []
    real = cosim.sweep.run_to_dir

    def counting(sc, path, **kw):  # type: ignore[no-untyped-def]
        calls.append(str(Path(path).relative_to(out)))
        return real(sc, path, **kw)

    monkeypatch.setattr(cosim.sweep, "run_to_dir", counting)
    return calls


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> dict[str, dict]:
    tmp = tmp_path_factory.mktemp("ref")
    res = run_sweep(_write(tmp / "s.yaml", SCENARIO), tmp / "out", workers=0, progress=False)
    assert res.exit_code == 0 and res.ran == 4
    return _results(tmp / "out")


def test_runs_differ_by_seed_and_p(reference: dict[str, dict]) -> None:
    """Guards the comparisons below: equal results must not come from equal runs."""
    a, b = reference["p=0.3679/seed_0"], reference["p=0.3679/seed_1"]
    assert not a["deliveries.parquet"].equals(b["deliveries.parquet"])
    assert a["summary"]["packets_sent"] != reference["p=0.05/seed_0"]["summary"]["packets_sent"]


def test_resume_redoes_partial_and_missing_runs_and_skips_finished(
    tmp_path: Path, reference: dict[str, dict], monkeypatch: pytest.MonkeyPatch
) -> None:
    f, out = _write(tmp_path / "s.yaml", SCENARIO), tmp_path / "out"
    run_sweep(f, out, workers=0, progress=False)
    partial = out / "p=0.05/seed_0"
    (partial / "summary.json").unlink()  # killed while writing: parquet there, no completion mark
    (partial / "aoi.parquet").write_bytes(b"garbage")
    (partial / "stale.tmp").write_text("x")
    missing = out / "p=0.05/seed_1"
    for p in missing.iterdir():
        p.unlink()
    missing.rmdir()
    kept = {
        r: (out / r / "summary.json").stat().st_mtime_ns
        for r in ("p=0.3679/seed_0", "p=0.3679/seed_1")
    }

    calls = _count_runs(monkeypatch, out)
    res = run_sweep(f, out, workers=0, progress=False)
    assert sorted(calls) == ["p=0.05/seed_0", "p=0.05/seed_1"]
    assert (res.skipped, res.ran, res.failed) == (2, 2, [])
    assert not (partial / "stale.tmp").exists()
    for r, mtime in kept.items():
        assert (out / r / "summary.json").stat().st_mtime_ns == mtime
    _assert_same(_results(out), reference)

    calls.clear()
    again = run_sweep(f, out, workers=0, progress=False)
    assert calls == [] and again.skipped == 4


def test_killed_sweep_resumes_to_the_same_results(tmp_path: Path) -> None:
    """A real interruption: kill the CLI (and its worker) after its first finished run."""
    data = {
        **SCENARIO,
        "sweep": {
            "seeds": [0],
            "configs": [
                {"label": "short"},
                {"label": "long", "set": {"steps": 20000, "network.channel.p": 0.3679}},
            ],
        },
    }
    f = _write(tmp_path / "s.yaml", data)
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "cosim",
            "sweep",
            str(f),
            "--out",
            str(out),
            "--workers",
            "1",
            "--quiet",
        ],
        start_new_session=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    try:
        deadline = time.monotonic() + 60
        while _status(out).get("short/seed_0") != "done":
            assert proc.poll() is None, proc.stderr.read() if proc.stderr else ""
            assert time.monotonic() < deadline, "first run did not finish"
            time.sleep(0.01)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    assert not (out / "long/seed_0/summary.json").exists(), "killed too late: nothing to resume"
    assert _status(out) == {"short/seed_0": "done", "long/seed_0": "pending"}
    mtime = (out / "short/seed_0/summary.json").stat().st_mtime_ns

    res = run_sweep(f, out, workers=0, progress=False)
    assert (res.skipped, res.ran) == (1, 1)
    assert (out / "short/seed_0/summary.json").stat().st_mtime_ns == mtime
    run_sweep(f, tmp_path / "ref", workers=0, progress=False)
    _assert_same(_results(out), _results(tmp_path / "ref"))


def test_process_pool_gives_the_same_results(tmp_path: Path, reference: dict[str, dict]) -> None:
    out = tmp_path / "out"
    res = run_sweep(_write(tmp_path / "s.yaml", SCENARIO), out, workers=2, progress=False)
    assert res.exit_code == 0
    _assert_same(_results(out), reference)


def test_dask_backend_gives_the_same_results(tmp_path: Path, reference: dict[str, dict]) -> None:
    import logging

    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(
        n_workers=1,
        threads_per_worker=1,
        processes=False,
        dashboard_address=":0",
        silence_logs=logging.ERROR,
    ) as cluster:
        out = tmp_path / "out"
        res = run_sweep(
            _write(tmp_path / "s.yaml", SCENARIO),
            out,
            backend="dask",
            scheduler=cluster.scheduler_address,
            progress=False,
        )
        assert "run_one" in cluster.scheduler.task_prefixes  # the runs went through the scheduler
    assert (res.ran, res.failed) == (4, [])
    _assert_same(_results(out), reference)


def test_a_failing_run_does_not_stop_the_others(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    f, out = _write(tmp_path / "s.yaml", SCENARIO), tmp_path / "out"
    real = cosim.sweep.run_to_dir

    def flaky(sc, path, **kw):  # type: ignore[no-untyped-def]
        if sc.seed == 1 and sc.network.channel.p == 0.05:
            Path(path).mkdir(parents=True)
            raise RuntimeError("boom")
        return real(sc, path, **kw)

    monkeypatch.setattr(cosim.sweep, "run_to_dir", flaky)
    res = run_sweep(f, out, workers=0, progress=False)
    assert res.exit_code == 1 and res.ran == 4
    assert [(r, "boom" in m, user) for r, m, user in res.failed] == [("p=0.05/seed_1", True, False)]
    index = {r["id"]: r for r in json.loads((out / "sweep.json").read_text())["runs"]}
    assert (
        index["p=0.05/seed_1"]["status"] == "failed" and "boom" in index["p=0.05/seed_1"]["error"]
    )
    assert sum(r["status"] == "done" for r in index.values()) == 3
    assert "RuntimeError: boom" in (out / "p=0.05/seed_1/error.txt").read_text()

    monkeypatch.setattr(cosim.sweep, "run_to_dir", real)
    again = run_sweep(f, out, workers=0, progress=False)
    assert (again.skipped, again.ran, again.exit_code) == (3, 1, 0)


CLI_WITH_FAILING_RUN = """
import sys
import cosim.sweep
real = cosim.sweep.run_to_dir
def flaky(sc, path, **kw):
    if sc.seed == 1:
        raise RuntimeError("boom")
    return real(sc, path, **kw)
cosim.sweep.run_to_dir = flaky
from cosim.cli import main
sys.exit(main(sys.argv[1:]))
"""


def test_cli_exit_code_is_nonzero_when_a_run_fails(tmp_path: Path) -> None:
    f = _write(tmp_path / "s.yaml", {**SCENARIO, "sweep": {"seeds": [0, 1]}})
    out = tmp_path / "out"
    res = subprocess.run(
        [
            sys.executable,
            "-c",
            CLI_WITH_FAILING_RUN,
            "sweep",
            str(f),
            "--out",
            str(out),
            "--workers",
            "0",
            "--quiet",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert res.returncode == 1, res.stderr
    assert "error: run t/seed_1: RuntimeError: boom" in res.stderr and "1 failed" in res.stderr
    assert "Traceback" not in res.stderr
    assert (out / "t/seed_0/summary.json").is_file()


def test_finished_run_of_another_config_is_not_reused(tmp_path: Path) -> None:
    from cosim.configload import ConfigError

    f, out = _write(tmp_path / "s.yaml", SCENARIO), tmp_path / "out"
    run_sweep(f, out, workers=0, progress=False)
    with pytest.raises(ConfigError, match="different config"):
        run_sweep(f, out, overrides=["steps=301"], workers=0, progress=False)


def test_a_cosim_run_of_the_sweep_file_is_adopted_and_its_results_kept(
    tmp_path: Path, reference: dict[str, dict], monkeypatch: pytest.MonkeyPatch
) -> None:
    """A run made by hand (``cosim run FILE --set ...``) stores the file's sweep section in
    its config; placed where the sweep would write that run, the sweep takes it as done."""
    from cosim.runner import run_to_dir
    from cosim.scenario import load_scenario

    f, out = _write(tmp_path / "s.yaml", SCENARIO), tmp_path / "out"
    by_hand = load_scenario(f, ["network.channel.p=0.05", "seed=1"])
    assert by_hand.sweep is not None  # the stored config keeps the sweep section
    run_to_dir(by_hand, out / "p=0.05/seed_1", progress=False)
    assert "sweep:" in (out / "p=0.05/seed_1/config.yaml").read_text()
    calls = _count_runs(monkeypatch, out)
    res = run_sweep(f, out, workers=0, progress=False)
    assert "p=0.05/seed_1" not in calls and (res.skipped, res.ran) == (1, 3)
    _assert_same(
        {k: {**v, "config": None} for k, v in _results(out).items()},
        {k: {**v, "config": None} for k, v in reference.items()},
    )
    # and a report reads it beside another part of the sweep (whose runs have no sweep section)
    from cosim.results import load_parts

    monkeypatch.undo()  # the counting wrapper knows only `out`
    more = tmp_path / "more"
    assert run_sweep(f, more, overrides=["sweep.seeds=[2]"], workers=0, progress=False).ran == 2
    both = load_parts([out, more])
    assert sorted(both.summaries()["seed"]) == [0, 0, 1, 1, 2, 2]
    # a run by hand of another config at that place is still refused
    run_to_dir(load_scenario(f, ["network.channel.p=0.06", "seed=1"]), tmp_path / "other")
    from cosim.configload import ConfigError

    for p in (out / "p=0.05/seed_1").iterdir():
        p.unlink()
    (out / "p=0.05/seed_1").rmdir()
    (tmp_path / "other").rename(out / "p=0.05/seed_1")
    with pytest.raises(ConfigError, match="different config"):
        run_sweep(f, out, workers=0, progress=False)


def test_partial_learning_run_continues_from_its_checkpoint(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import cosim.lockstep

    data = {
        **SCENARIO,
        "traffic": None,
        "task": {"kind": "spread"},
        "learner": {"kind": "random"},
        "train": {"eval_every": 2, "eval_episodes": 1, "checkpoint_every": 2},
        "sweep": {"seeds": [0]},
    }
    f = _write(tmp_path / "s.yaml", data)
    run_sweep(f, tmp_path / "ref", workers=0, progress=False)

    real, saved = cosim.lockstep.save_checkpoint, []

    def crash_after_second(ls, path):  # type: ignore[no-untyped-def]
        real(ls, path)
        saved.append(ls.steps_done)
        if len(saved) == 2:
            raise RuntimeError("killed")

    monkeypatch.setattr(cosim.lockstep, "save_checkpoint", crash_after_second)
    out = tmp_path / "out"
    assert run_sweep(f, out, workers=0, progress=False).exit_code == 1
    assert saved == [50, 100] and (out / "t/seed_0/checkpoint.pt").is_file()
    assert not (out / "t/seed_0/summary.json").exists()

    monkeypatch.setattr(cosim.lockstep, "save_checkpoint", real)
    res = run_sweep(f, out, workers=0, progress=False)
    assert (res.ran, res.exit_code) == (1, 0)
    got, want = _results(out), _results(tmp_path / "ref")
    assert got["t/seed_0"]["summary"].pop("resumed_from_step") == 100
    assert want["t/seed_0"]["summary"].pop("resumed_from_step") is None
    _assert_same(got, want)


def test_ctrl_c_stops_the_workers_at_once(tmp_path: Path) -> None:
    """Each worker must not go on to finish the runs already queued for it."""
    data = {**SCENARIO, "steps": 2_000_000, "sweep": {"seeds": [0, 1, 2, 3]}}
    f, out = _write(tmp_path / "s.yaml", data), tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-m", "cosim", "sweep", str(f), "--out", str(out), "--workers", "2"],
        start_new_session=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.monotonic() + 60
        while not _status(out):
            assert proc.poll() is None and time.monotonic() < deadline
            time.sleep(0.02)
        time.sleep(1.5)  # the spawned workers start their first runs
        os.killpg(proc.pid, signal.SIGINT)  # what Ctrl-C in a terminal sends
        t0 = time.monotonic()
        rc = proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert rc == 130 and time.monotonic() - t0 < 10
    # a run the signal found started is checkpointed and marked stopped, the rest stay queued
    assert set(_status(out).values()) <= {"pending", "stopped"}
    assert "pending" in _status(out).values()
    assert not list(out.glob("*/seed_*/summary.json"))
