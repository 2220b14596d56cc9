"""The command line, run as users run it: ``python -m cosim ...`` in a subprocess."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest
import yaml

from cosim.scenario import load_scenario, scenario_from_dict

SCENARIO = """\
name: cli-test
seed: 3
steps: 400
network:
  topology: {kind: line, n_agents: 3}
  channel: {kind: bernoulli, p: 0.5, bits_per_slot: 15000}
  routing: {kind: flooding}
traffic: {policy_params: 200, state_dim: 6, action_dim: 2}
"""


def cosim(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "cosim", *args], cwd=cwd, capture_output=True, text=True, timeout=60
    )


@pytest.fixture
def scenario_file(tmp_path: Path) -> Path:
    f = tmp_path / "s.yaml"
    f.write_text(SCENARIO)
    return f


def assert_user_error(proc: subprocess.CompletedProcess[str], prefix: str) -> None:
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("error: " + prefix), lines[0]
    assert "Traceback" not in proc.stderr


def test_validate_prints_the_resolved_config(tmp_path: Path, scenario_file: Path) -> None:
    proc = cosim("validate", str(scenario_file), "--set", "network.channel.p=e^-2", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    data = yaml.safe_load(proc.stdout)
    # every default is spelled out
    assert data["network"]["routing"]["relay_order"] == "freshest"
    assert data["network"]["encoding"] == {"value": "float32", "header_bits": 64}
    assert data["network"]["channel"]["p"] == pytest.approx(math.exp(-2))
    # and it is a valid scenario again, equal to what the file + override resolve to
    assert scenario_from_dict(data) == load_scenario(scenario_file, ["network.channel.p=e^-2"])


@pytest.mark.parametrize("args", [["validate", "SCENARIO"], ["validate", "--help"]])
@pytest.mark.parametrize("unbuffered", [False, True])
def test_closed_stdout_stops_quietly(
    tmp_path: Path, scenario_file: Path, args: list[str], unbuffered: bool
) -> None:
    """``cosim validate x.yaml | head`` with the reader gone: no traceback, exit 141, with
    standard output buffered (the output then meets the closed pipe at the last flush) or
    not."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONUNBUFFERED"}
    if unbuffered:
        env["PYTHONUNBUFFERED"] = "1"
    argv = [str(scenario_file) if a == "SCENARIO" else a for a in args]
    proc = subprocess.Popen(
        [sys.executable, "-m", "cosim", *argv],
        cwd=tmp_path,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    assert proc.stdout is not None and proc.stderr is not None
    proc.stdout.close()  # long before the interpreter has started and written
    err = proc.stderr.read().decode()
    # argparse itself drops a failed write of --help unbuffered, and exits 0
    expected = {0, 141} if "--help" in args and unbuffered else {141}
    assert proc.wait(timeout=60) in expected, err
    assert err == ""


def test_validate_default_scenario(tmp_path: Path) -> None:
    proc = cosim("validate", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    data = yaml.safe_load(proc.stdout)
    assert data["network"]["channel"] == {
        "kind": "bernoulli",
        "p": pytest.approx(math.exp(-2)),
        "bits_per_slot": 15000,
    }
    assert data["learner"]["kind"] == "3dpg"
    assert data["task"]["coordination"] is True


def test_bad_override_is_one_line_exit_2(tmp_path: Path, scenario_file: Path) -> None:
    proc = cosim("validate", str(scenario_file), "--set", "network.channel.p=2", cwd=tmp_path)
    assert_user_error(proc, "network.channel.p: must be <= 1.0")
    assert proc.stdout == ""


@pytest.mark.parametrize(
    ("text", "prefix"),
    [
        (
            SCENARIO.replace("routing: {kind: flooding}", "routing: {kind: flooding, hops: 3}"),
            "network.routing.hops: unknown key",
        ),
        (SCENARIO.replace("p: 0.5", "p: [0.5]"), "network.channel.p: must be a number"),
        ("network: [unclosed\n", "{file}: not valid YAML"),
        ("", "{file}: the file is empty"),
    ],
    ids=["unknown-key", "wrong-type", "bad-yaml", "empty"],
)
def test_bad_file_is_one_line_exit_2(tmp_path: Path, text: str, prefix: str) -> None:
    f = tmp_path / "bad.yaml"
    f.write_text(text)
    assert_user_error(cosim("validate", str(f), cwd=tmp_path), prefix.format(file=f))


def test_missing_file(tmp_path: Path) -> None:
    assert_user_error(cosim("validate", "nope.yaml", cwd=tmp_path), "nope.yaml: file not found")


def test_run_writes_results(tmp_path: Path, scenario_file: Path) -> None:
    out = tmp_path / "out"
    proc = cosim("run", str(scenario_file), "--out", str(out), "--quiet", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout.strip().splitlines()[-1])["steps"] == 400
    assert {p.name for p in out.iterdir()} >= {
        "config.yaml",
        "deliveries.parquet",
        "aoi.parquet",
        "summary.json",
    }
    assert not [p for p in out.iterdir() if p.name.startswith(".")]  # no temporary files left
    assert load_scenario(out / "config.yaml") == load_scenario(scenario_file)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["steps"] == 400 and summary["wall_s"] >= 0
    aoi = summary["aoi"]
    assert aoi and all(
        set(a) == {"receiver", "origin", "kind", "mean", "peak_mean", "p99", "max"} for a in aoi
    )
    kinds = {a["kind"] for a in aoi}
    assert kinds == {"policy", "data", "global", "replay"}
    assert {(a["receiver"], a["origin"]) for a in aoi if a["kind"] == "policy"} == {
        (i, j) for i in range(3) for j in range(3) if i != j
    }
    for a in aoi:
        assert 0 <= a["mean"] <= a["max"] and a["p99"] <= a["max"]
    assert [x["agent"] for x in summary["availability"]] == [0, 1, 2]
    assert all(0.0 <= x["fraction"] <= 1.0 for x in summary["availability"])
    d = pd.read_parquet(out / "deliveries.parquet")
    assert list(d.columns) == [
        "slot",
        "receiver",
        "origin",
        "sender",
        "kind",
        "seq",
        "fragment",
        "count",
        "hops",
        "bits",
        "new",
    ]
    a = pd.read_parquet(out / "aoi.parquet")
    assert list(a.columns) == ["step", "receiver", "origin", "kind", "ref"]
    assert len(d) > 100 and len(a) > 50


@pytest.mark.parametrize(
    ("override", "prefix"),
    [
        ("network.channel.p=2", "network.channel.p: "),
        ("network.channel.bits_per_slot=200", "network.channel.bits_per_slot: "),  # caught at build
        (
            "network.topology={kind: edges, n_agents: 3, edges: [[0, 1]]}",
            "network.",
        ),  # disconnected
    ],
    ids=["bound", "tuple-too-big", "disconnected"],
)
def test_run_user_error_leaves_no_output(
    tmp_path: Path, scenario_file: Path, override: str, prefix: str
) -> None:
    out = tmp_path / "never"
    proc = cosim(
        "run", str(scenario_file), "--set", override, "--out", str(out), "--quiet", cwd=tmp_path
    )
    assert_user_error(proc, prefix)
    assert not out.exists()
    assert not (tmp_path / "runs").exists()


def test_bench_refuses_bad_counts(tmp_path: Path) -> None:
    assert_user_error(cosim("bench", "train", "--agents", "0", cwd=tmp_path), "--agents: must be")
    proc = cosim("bench", "step", "--slots-per-step", "1,x", cwd=tmp_path)
    assert_user_error(proc, "--slots-per-step: must be positive integers")
    proc = cosim("bench", "train", "--slots-per-step", "8", cwd=tmp_path)
    assert_user_error(proc, "--slots-per-step: is for `bench step`")
    proc = cosim("bench", "actor", "--agents", "2,1", cwd=tmp_path)
    assert_user_error(proc, "--agents: the actor bench needs >= 2 agents, got 1")
    assert proc.stdout == ""  # refused before any case ran
    proc = cosim("bench", "heap", "--agents", "1", cwd=tmp_path)
    assert_user_error(proc, "--agents: the heap bench needs >= 2 agents, got 1")
    proc = cosim("bench", "heap", "--threads", "2", cwd=tmp_path)
    assert_user_error(proc, "--threads: the heap bench runs one torch thread")
