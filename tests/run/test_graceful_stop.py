"""SIGTERM/SIGINT: finish the step, checkpoint, one line, exit 128+signal; resume is exact."""

from __future__ import annotations

import json
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
import yaml
from builders import TINY_3DPG

from cosim import stopping
from cosim.runner import run_to_dir
from cosim.scenario import scenario_from_dict

LEARN = {
    "name": "stop",
    "seed": 5,
    "steps": 500,
    "network": {"channel": {"kind": "bernoulli", "p": 0.5}},
    "task": {"kind": "spread"},
    "learner": dict(TINY_3DPG),
    "train": {"checkpoint_every": 2, "eval_every": 10, "eval_episodes": 1},
}
NET = {
    "name": "stop-net",
    "seed": 5,
    "steps": 30_000,
    "network": {
        "topology": {"kind": "line", "n_agents": 4},
        "channel": {"kind": "bernoulli", "p": 0.3},
        "engine": "simpy",
    },
    "traffic": {"checkpoint_every": 2000},
}
OUTPUTS = ("aoi.parquet", "deliveries.parquet")


def _start(args: list[str]) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-m", "cosim", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _wait_for(path_glob: str, base: Path, proc: subprocess.Popen[str], limit: float = 120) -> None:
    end = time.monotonic() + limit
    while not list(base.glob(path_glob)):
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < end, "the run never wrote a checkpoint"
        time.sleep(0.05)


@pytest.mark.parametrize("data", [LEARN, NET], ids=["learning", "network"])
def test_sigterm_checkpoints_and_resume_equals_uninterrupted(tmp_path: Path, data: dict) -> None:
    f = tmp_path / "s.yaml"
    f.write_text(yaml.safe_dump(data))
    out = tmp_path / "cut"
    p = data["network"]["channel"]["p"]
    same = f"network.channel={{kind: bernoulli, p: {p}}}"  # spaces and braces: one shell word
    proc = _start(["run", str(f), "--set", same, "--out", str(out), "--quiet"])
    _wait_for("checkpoint.log-*.npz", out, proc)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 128 + signal.SIGTERM, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("stopped by SIGTERM after step ")
    assert lines[0].endswith(f"--out {out} --resume")
    assert not (out / "summary.json").exists()
    step = int(lines[0].split("after step ")[1].split(",")[0])
    assert 0 < step < data["steps"]
    again = shlex.split(lines[0].split("resume with: ")[1])  # the printed line, as a shell reads it
    assert again[:2] == ["cosim", "run"] and same in again
    r = subprocess.run(
        [sys.executable, "-m", "cosim", *again[1:], "--quiet"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    assert json.loads((out / "summary.json").read_text())["resumed_from_step"] == step
    run_to_dir(scenario_from_dict(data), tmp_path / "full", progress=False)
    names = OUTPUTS + (("epochs.parquet",) if "task" in data else ())
    for name in names:
        pd.testing.assert_frame_equal(
            pd.read_parquet(tmp_path / "full" / name), pd.read_parquet(out / name)
        )


def test_a_second_signal_exits_at_once(tmp_path: Path) -> None:
    f = tmp_path / "s.yaml"
    # checkpoints 20,000 steps apart: the graceful stop after the first signal waits for the
    # next one, long enough (about a second) for the second signal to land before it
    data = {**NET, "steps": 5_000_000, "traffic": {"checkpoint_every": 20_000}}
    f.write_text(yaml.safe_dump(data))
    out = tmp_path / "run"
    proc = _start(["run", str(f), "--out", str(out), "--quiet"])
    _wait_for("checkpoint.log-*.npz", out, proc)
    with stopping.handling():  # what the child does, checked in this process first
        stopping.request(signal.SIGTERM)
        assert stopping.requested() == signal.SIGTERM
    assert stopping.requested() is None
    proc.send_signal(signal.SIGTERM)
    # two signals that arrive before the child runs its handler reach it as one (a busy
    # machine may not schedule it between them), so keep signalling until one lands after
    # the first was handled: that one must kill at once, long before the graceful stop's
    # checkpoint about a second away
    end = time.monotonic() + 60
    while proc.poll() is None and time.monotonic() < end:
        time.sleep(0.05)
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
    proc.communicate(timeout=60)
    assert proc.returncode == -signal.SIGTERM  # killed by the signal itself, no grace
    assert not (out / "summary.json").exists()


def test_sweep_stops_its_workers_and_resumes(tmp_path: Path) -> None:
    data = {**LEARN, "sweep": {"seeds": [0, 1]}}  # two runs, one per worker: both stop
    f = tmp_path / "s.yaml"
    f.write_text(yaml.safe_dump(data))
    out = tmp_path / "sw"
    proc = _start(["sweep", str(f), "--out", str(out), "--workers", "2", "--quiet"])
    _wait_for("*/seed_*/checkpoint.log-*.npz", out, proc, limit=180)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=180)
    assert proc.returncode == 128 + signal.SIGTERM, err
    assert err.strip().splitlines()[-1] == f"stopped; resume with: cosim sweep {f} --out {out}"
    index = json.loads((out / "sweep.json").read_text())
    status = {r["id"]: r["status"] for r in index["runs"]}
    assert "stopped" in status.values(), status
    for run_id, st in status.items():
        d = out / run_id
        if st == "stopped":
            assert (d / "checkpoint.pt").is_file() and not (d / "summary.json").exists()
        elif st == "done":
            assert (d / "summary.json").is_file()
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "cosim",
            "sweep",
            str(f),
            "--out",
            str(out),
            "--workers",
            "2",
            "--quiet",
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == 0, r.stderr
    index = json.loads((out / "sweep.json").read_text())
    assert {r["status"] for r in index["runs"]} == {"done"}
    stopped = next(k for k, v in status.items() if v == "stopped")
    seed = int(stopped.rsplit("_", 1)[1])
    run_to_dir(scenario_from_dict({**LEARN, "seed": seed}), tmp_path / "one", progress=False)
    pd.testing.assert_frame_equal(
        pd.read_parquet(tmp_path / "one" / "epochs.parquet").drop(columns=["seed"]),
        pd.read_parquet(out / stopped / "epochs.parquet").drop(columns=["seed"]),
    )
