"""kill -9 at any moment: resuming gives the results of a run never interrupted.

Real processes are killed with SIGKILL (no handler, no cleanup): ``cosim run`` at seeded
random times after its first checkpoint, a ``cosim sweep`` with two workers mid-way, and a
network-only run before each of its file-system changes in turn (every rename and unlink
of a checkpoint, a log part, an output), so that a kill inside checkpoint writing is not
left to chance.
"""

from __future__ import annotations

import json
import math
import os
import random
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd
import pytest
import yaml
from builders import TINY_3DPG

from cosim.cli import main
from cosim.runner import run_to_dir
from cosim.scenario import scenario_from_dict

WALL = {"wall_s", "agent_slots_per_s", "steps_per_s", "train_s", "resumed_from_step"}
NET = {
    "name": "k9-net",
    "seed": 7,
    "steps": 10_000,
    "network": {
        "topology": {"kind": "line", "n_agents": 4},
        "channel": {"kind": "bernoulli", "p": 0.3},
        "engine": "simpy",
    },
    "traffic": {"checkpoint_every": 400},
}
LEARN = {
    "name": "k9-learn",
    "seed": 5,
    "steps": 500,
    "network": {"channel": {"kind": "bernoulli", "p": 0.5}},
    "task": {"kind": "spread"},
    "learner": dict(TINY_3DPG),
    "train": {"checkpoint_every": 2, "eval_every": 10, "eval_episodes": 1},
}
SWEEP = {
    **NET,
    "name": "k9-sweep",
    "traffic": {"checkpoint_every": 300},
    "sweep": {"seeds": [0, 1], "grid": {"steps": [1500, 4500]}},
}
FAULTS = {**NET, "name": "k9-faults", "steps": 400, "traffic": {"checkpoint_every": 100}}

_rng = random.Random(20240917)
KILLS = {  # when to kill (after the first checkpoint): fractions of the run
    kind: [round(_rng.uniform(0.05, 0.25), 3), round(_rng.uniform(0.4, 0.7), 3)]
    for kind in ("network", "learning")
}


def _write(path: Path, data: dict) -> Path:
    path.write_text(yaml.safe_dump(data))
    return path


def _start(*args: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-m", "cosim", *args, "--quiet"],
        start_new_session=True,  # its own process group: the sweep's workers die with it
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )


def _checkpointed(d: Path) -> bool:
    """Whether ``d`` holds a checkpoint of either generation."""
    return any(p.is_file() for p in d.glob("checkpoint.*") if ".log-" not in p.name)


def _same(a: Any, b: Any, where: str) -> None:
    """Deep equality of learner states: tensors bit for bit, NaN equal to NaN."""
    import torch

    assert type(a) is type(b), where
    if isinstance(a, torch.Tensor):
        assert a.dtype == b.dtype and a.shape == b.shape, where
        assert torch.equal(a, b) or torch.allclose(a, b, rtol=0, atol=0, equal_nan=True), where
    elif isinstance(a, dict):
        assert a.keys() == b.keys(), where
        for k in a:
            _same(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, list | tuple):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _same(x, y, f"{where}[{i}]")
    elif isinstance(a, float) and math.isnan(a):
        assert math.isnan(b), where
    else:
        assert a == b, where


def _summary(d: Path) -> dict[str, Any]:
    summary = json.loads((d / "summary.json").read_text())
    return {k: v for k, v in summary.items() if k not in WALL}


def _temporary(name: str) -> bool:
    """A temporary file of an atomic write: what a kill during the write leaves behind."""
    return name.startswith(".")


def _temporary_or_checkpoint(name: str) -> bool:
    """... or a checkpoint file: what a kill while a finished run removes them leaves."""
    return _temporary(name) or name.startswith("checkpoint.")


def _assert_same_outputs(
    got: Path, want: Path, *, leftover: Callable[[str], bool] = _temporary
) -> None:
    """The same files, beside the ``leftover`` ones that a kill may leave (until the run
    is tidied, see the last tests); parquet byte for byte (the writer is deterministic;
    the frames are compared for the message when not), summary.json but for wall-clock fields and
    ``resumed_from_step``, config.yaml, and learners.pt tensor for tensor."""
    files = sorted(p.name for p in want.iterdir())
    assert sorted(p.name for p in got.iterdir() if not leftover(p.name)) == files, got
    for name in files:
        if name.endswith(".parquet") and (got / name).read_bytes() != (want / name).read_bytes():
            pd.testing.assert_frame_equal(  # says where they differ
                pd.read_parquet(got / name), pd.read_parquet(want / name), obj=f"{got}/{name}"
            )
            raise AssertionError(f"{got}/{name}: equal frames in different files")
    assert _summary(got) == _summary(want), got
    assert (got / "config.yaml").read_text() == (want / "config.yaml").read_text()
    if (want / "learners.pt").is_file():
        import torch

        _same(
            torch.load(got / "learners.pt", weights_only=True),
            torch.load(want / "learners.pt", weights_only=True),
            f"{got}/learners.pt",
        )


def _parts(d: Path) -> int:
    """How many checkpoints a run wrote so far (each adds one log part)."""
    return len(list(d.glob("checkpoint.log-*.npz")))


SCENARIOS = {"network": NET, "learning": LEARN}


def _intervals(kind: str) -> int:
    """How many checkpoints the whole run writes."""
    data = SCENARIOS[kind]
    if kind == "network":
        return data["steps"] // data["traffic"]["checkpoint_every"] - 1
    return data["steps"] // (25 * data["train"]["checkpoint_every"])  # spread: 25-step epochs


@dataclass
class Killed:
    scenario: Path
    out: Path
    frac: float
    returncode: int | None = None
    stderr: str = ""


@pytest.fixture(scope="module")
def killed_runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, list[Killed]]:
    """``cosim run`` of each scenario, started at once (two per kind) and killed at its
    fractions of the run. A kill time is measured in the run's own progress: f n intervals
    (n: its checkpoint intervals, at least one) after its first checkpoint, the whole
    intervals counted in checkpoints written and the fraction of the last one at the pace of
    its intervals so far, and at the latest when the next checkpoint appears; so a loaded
    machine, slow or uneven, cannot push the kill past the end of the run."""
    tmp = tmp_path_factory.mktemp("killed")
    runs = {
        kind: [
            Killed(_write(tmp / f"{kind}.yaml", SCENARIOS[kind]), tmp / f"{kind}{i}", frac)
            for i, frac in enumerate(fracs)
        ]
        for kind, fracs in KILLS.items()
    }
    todo = [
        (kind, r, _start("run", str(r.scenario), "--out", str(r.out)))
        for kind, rs in runs.items()
        for r in rs
    ]
    seen: dict[Path, list[float]] = {r.out: [] for _, r, _ in todo}  # when each part appeared
    try:
        deadline = time.monotonic() + 120
        while any(proc.poll() is None for _, _, proc in todo):
            assert time.monotonic() < deadline, "no checkpoints in time"
            now = time.monotonic()
            for kind, r, proc in todo:
                times = seen[r.out]
                if proc.poll() is not None:
                    continue
                while _parts(r.out) > len(times):
                    times.append(now)
                where = max(1.0, r.frac * _intervals(kind))  # intervals after the first
                k = 1 + int(where)  # checkpoints written when the last stretch starts
                if len(times) > k:  # the next checkpoint is there: now, at the latest
                    os.killpg(proc.pid, signal.SIGKILL)
                elif len(times) == k:
                    pace = (times[-1] - times[0]) / (k - 1)
                    if now >= times[-1] + (where - int(where)) * pace:
                        os.killpg(proc.pid, signal.SIGKILL)
            time.sleep(0.002)
    finally:
        for _, r, proc in todo:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
            r.stderr = proc.communicate()[1]
            r.returncode = proc.returncode
    return runs


@pytest.mark.parametrize("kind", ["network", "learning"])
def test_run_killed_at_random_times_resumes_to_the_same_results(
    kind: str, killed_runs: dict[str, list[Killed]], tmp_path: Path
) -> None:
    want = tmp_path / "full"
    run_to_dir(scenario_from_dict(SCENARIOS[kind]), want, progress=False)
    for r in killed_runs[kind]:
        why = f"killed at {r.frac:.0%} of the run: {r.stderr}"
        assert r.returncode == -signal.SIGKILL, f"ended by itself, {why}"
        assert not (r.out / "summary.json").exists(), f"killed too late, {why}"
        assert _checkpointed(r.out)
        assert main(["run", str(r.scenario), "--out", str(r.out), "--resume", "--quiet"]) == 0
        resumed = json.loads((r.out / "summary.json").read_text())["resumed_from_step"]
        assert 0 < resumed < SCENARIOS[kind]["steps"]
        _assert_same_outputs(r.out, want)


def _results(out: Path) -> dict[str, Path]:
    index = json.loads((out / "sweep.json").read_text())
    return {r["id"]: out / r["id"] for r in index["runs"]}


def _run_states(out: Path) -> dict[str, str]:
    """Each run directory so far: finished (has summary.json), checkpointed or started."""
    state = {}
    for d in out.glob("*/seed_*"):
        if (d / "summary.json").is_file():
            state[f"{d.parent.name}/{d.name}"] = "finished"
        elif d.is_dir():
            state[f"{d.parent.name}/{d.name}"] = "checkpointed" if _checkpointed(d) else "started"
    return state


def _kill_sweep_midway(f: Path, out: Path, delay: float) -> dict[str, str] | None:
    """Run a sweep of 2 workers and kill its process group once a run has finished and
    another has checkpointed (plus ``delay`` seconds); the runs' states then, or None when
    the sweep was not caught mid-way (it ended first, or the delay let every run finish)."""
    proc = _start("sweep", str(f), "--out", str(out), "--workers", "2")
    try:
        deadline = time.monotonic() + 120
        while True:  # mid-way: a run finished and another one checkpointed, not finished
            state = _run_states(out)
            if "finished" in state.values() and "checkpointed" in state.values():
                break
            if proc.poll() is not None or time.monotonic() > deadline:
                break
            time.sleep(0.005)
        time.sleep(delay)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)  # the whole group: the workers too
        proc.communicate()
    state = _run_states(out)
    finished = [r for r, s in state.items() if s == "finished"]
    partial = [r for r, s in state.items() if s == "checkpointed"]
    if proc.returncode != -signal.SIGKILL or not 0 < len(finished) < 4 or not partial:
        return None
    return state


def test_sweep_killed_midway_resumes_to_the_same_results(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from cosim.sweep import LOCK, run_sweep

    f = _write(tmp_path / "s.yaml", SWEEP)
    ref = tmp_path / "ref"
    assert run_sweep(f, ref, workers=0, progress=False).exit_code == 0
    want = _results(ref)
    assert len(want) == 4

    out = tmp_path / "out"
    for attempt in range(3):  # a loaded machine can miss the window: start again
        state = _kill_sweep_midway(f, out, random.Random(7 + attempt).uniform(0.0, 0.3))
        if state is not None:
            break
        shutil.rmtree(out, ignore_errors=True)
    assert state is not None, "three sweeps in a row were not killed mid-way"
    finished = {r for r, s in state.items() if s == "finished"}
    partial = {r for r, s in state.items() if s == "checkpointed"}
    for run_id in finished:  # a run that looks complete is complete
        _assert_same_outputs(out / run_id, want[run_id], leftover=_temporary_or_checkpoint)
    mtimes = {r: (out / r / "summary.json").stat().st_mtime_ns for r in finished}
    capsys.readouterr()

    res = run_sweep(f, out, workers=0, progress=False)
    err = capsys.readouterr().err.strip().splitlines()
    lock_lines = [line for line in err if LOCK in line]  # the killed sweep left its lock
    assert len(lock_lines) == 1, err
    assert "taking over a lock of a sweep that is no longer running" in lock_lines[0]
    assert (res.skipped, res.ran, res.failed) == (len(finished), 4 - len(finished), [])
    for r, mtime in mtimes.items():
        assert (out / r / "summary.json").stat().st_mtime_ns == mtime, r
    for run_id, d in _results(out).items():
        _assert_same_outputs(
            d, want[run_id], leftover=_temporary_or_checkpoint if run_id in finished else _temporary
        )
        summary = json.loads((d / "summary.json").read_text())
        if run_id in partial:  # continued from its checkpoint, not run again from the start
            assert summary.get("resumed_from_step", 0) > 0, run_id
    assert not (out / LOCK).exists()


DRIVER = r"""
import json, os, re, signal, sys
from pathlib import Path

from cosim.runner import run_to_dir
from cosim.scenario import load_scenario

sc = load_scenario(Path(sys.argv[1]), [])
base = Path(sys.argv[2]).absolute()
OPS = ("replace", "rename", "unlink", "remove", "link")
REAL = {name: getattr(os, name) for name in OPS}


def hook(out, kill_at, log):
    def wrap(name):
        real = REAL[name]

        def op(src, *args, **kwargs):
            if str(src).startswith(str(out) + os.sep):
                dst = f" -> {os.path.relpath(args[0], out)}" if args else ""
                what = re.sub(r"^(\..+)\.[^.]+$", r"\1.*", os.path.relpath(src, out))  # temp
                log.append(f"{name} {what}{dst}")
                if len(log) == kill_at:
                    os.kill(os.getpid(), signal.SIGKILL)
            return real(src, *args, **kwargs)

        return op

    for name in OPS:
        setattr(os, name, wrap(name))


events = []
hook(base / "full", 0, events)
run_to_dir(sc, base / "full", progress=False)
for name, real in REAL.items():
    setattr(os, name, real)
running, status = {}, {}
for k in range(1, len(events) + 1):
    if len(running) == 2:
        pid, st = os.wait()
        status[running.pop(pid)] = st
    pid = os.fork()
    if pid == 0:
        hook(base / f"kill_{k:03d}", k, [])
        try:
            run_to_dir(sc, base / f"kill_{k:03d}", progress=False)
        finally:
            os._exit(0)
    running[pid] = k
while running:
    pid, st = os.wait()
    status[running.pop(pid)] = st
print(json.dumps([
    {
        "dir": f"kill_{k:03d}",
        "before": events[k - 1],
        "killed": os.WIFSIGNALED(status[k]) and os.WTERMSIG(status[k]) == signal.SIGKILL,
    }
    for k in range(1, len(events) + 1)
]))
"""


@pytest.fixture(scope="module")
def killed_at_every_change(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[dict]]:
    """A network-only run killed before each of its renames and unlinks, one dir each
    (``full``: the run not killed)."""
    tmp = tmp_path_factory.mktemp("faults")
    f = _write(tmp / "s.yaml", FAULTS)
    res = subprocess.run(
        [sys.executable, "-c", DRIVER, str(f), str(tmp)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert res.returncode == 0, res.stderr
    cases = json.loads(res.stdout.strip().splitlines()[-1])
    assert all(c["killed"] for c in cases), cases
    events = [c["before"] for c in cases]
    assert sum("checkpoint.npz" in e for e in events) >= 3  # the checkpoint writes are in
    assert any(e.startswith("unlink checkpoint") for e in events)  # and their removal
    return tmp, cases


@pytest.fixture(scope="module")
def carried_on(killed_at_every_change: tuple[Path, list[dict]]) -> dict[str, tuple[int, Path]]:
    """Each killed run (a copy) carried on as a sweep would: tidied if finished,
    ``--resume``d if it has a checkpoint, run again if not; (exit code, directory)."""
    from cosim.checkpoints import tidy_finished

    tmp, cases = killed_at_every_change
    f, done = tmp / "s.yaml", {}
    for case in cases:
        d = tmp / "carried_on" / case["dir"]
        shutil.copytree(tmp / case["dir"], d)
        rc = 0
        if (d / "summary.json").is_file():
            tidy_finished(d)  # what the sweep's scan does to a finished run
        else:
            resume = ["--resume"] if _checkpointed(d) else []
            rc = main(["run", str(f), "--out", str(d), "--quiet", *resume])
        done[case["dir"]] = rc, d
    return done


def test_a_kill_before_any_file_change_resumes_to_the_same_results(
    killed_at_every_change: tuple[Path, list[dict]], carried_on: dict[str, tuple[int, Path]]
) -> None:
    from cosim.sweep import _has_checkpoint

    tmp, cases = killed_at_every_change
    for case in cases:
        killed, what = tmp / case["dir"], f"killed before {case['before']}"
        rc, d = carried_on[case["dir"]]
        assert rc == 0, what
        if (killed / "summary.json").is_file():  # finished: complete, whatever else is left
            _assert_same_outputs(d, tmp / "full", leftover=_temporary_or_checkpoint)
            continue
        # a sweep continues a partial run from its checkpoint rather than deleting it
        assert _has_checkpoint(False, killed) == _checkpointed(killed), what
        if _checkpointed(killed):
            assert json.loads((d / "summary.json").read_text())["resumed_from_step"] > 0, what
        _assert_same_outputs(d, tmp / "full")


def test_resume_of_a_run_killed_while_its_checkpoint_is_removed(
    killed_at_every_change: tuple[Path, list[dict]],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    tmp, cases = killed_at_every_change
    problems = []
    for case in cases:
        killed = tmp / case["dir"]
        if not ((killed / "summary.json").is_file() and _checkpointed(killed)):
            continue
        d = tmp_path / case["dir"]
        shutil.copytree(killed, d)
        rc = main(["run", str(tmp / "s.yaml"), "--out", str(d), "--resume", "--quiet"])
        err = capsys.readouterr().err
        if rc == 0:
            _assert_same_outputs(d, tmp / "full")
        elif "holds a finished run" not in err:
            problems.append(f"killed before {case['before']}: {err.strip()}")
    assert not problems, "\n".join(problems)


def test_a_finished_run_holds_its_outputs_only(
    killed_at_every_change: tuple[Path, list[dict]], carried_on: dict[str, tuple[int, Path]]
) -> None:
    tmp, cases = killed_at_every_change
    want = sorted(p.name for p in (tmp / "full").iterdir())
    left = {}
    for case in cases:
        _, d = carried_on[case["dir"]]
        got = sorted(p.name for p in d.iterdir())
        if got != want:
            left[f"killed before {case['before']}"] = sorted(set(got) - set(want))
    assert not left, left
