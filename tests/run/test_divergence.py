"""A diverging learner is a result: one line, exit 3, the finished epochs written."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest
import yaml

from cosim.divergence import Diverged, check_actions, check_metrics

DIVERGING = {
    "name": "div",
    "steps": 125,
    "task": {"kind": "spread"},
    "learner": {
        "kind": "3dpg",
        "critic": {"hidden": [16, 8]},
        "batch_size": 8,
        "learning_starts": 40,
        "optimizer": {"schedule": "constant", "critic_lr": 1e30, "actor_lr": 1e30},
    },
    "train": {"eval_every": 1, "eval_episodes": 1},
}


def test_checks_name_the_agent_and_quantity() -> None:
    import numpy as np

    check_actions(3, [np.zeros(2), np.ones(2)])
    with pytest.raises(Diverged) as exc:
        check_actions(7, [np.zeros(2), np.array([0.1, np.nan])])
    assert (exc.value.step, exc.value.agent, exc.value.quantity) == (7, 1, "action")
    with pytest.raises(Diverged) as exc:
        check_metrics(9, {"losses/critic/0": 1.0, "losses/actor/1": float("inf")})
    assert str(exc.value) == "diverged at step 9: agent 1's losses/actor is inf"
    # SimPy re-raises a process's exception as type(e)(*e.args): the fields survive
    again = type(exc.value)(*exc.value.args)
    assert str(again) == str(exc.value)


def _cosim(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "cosim", *args], capture_output=True, text=True, timeout=300
    )


def test_cli_run_that_diverges(tmp_path: Path) -> None:
    f = tmp_path / "s.yaml"
    f.write_text(yaml.safe_dump(DIVERGING))
    out = tmp_path / "run"
    r = _cosim("run", str(f), "--out", str(out), "--quiet")
    assert r.returncode == 3, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("diverged at step "), r.stderr
    assert "Traceback" not in r.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "diverged"
    info = summary["diverged"]
    assert info["step"] >= 39 and info["agent"] in (0, 1)
    epochs = pd.read_parquet(out / "epochs.parquet")
    assert len(epochs) == summary["epochs"] == info["step"] // 25
    assert not (out / "learners.pt").exists()


def test_sweep_records_the_diverged_run_and_goes_on(tmp_path: Path) -> None:
    from cosim.report import write_report
    from cosim.sweep import run_sweep

    data = dict(DIVERGING)
    data["sweep"] = {
        "seeds": [0],
        "configs": [
            {"label": "wild"},
            {
                "label": "calm",
                "set": {"learner.optimizer.critic_lr": 1e-3, "learner.optimizer.actor_lr": 1e-3},
            },
        ],
    }
    f = tmp_path / "s.yaml"
    f.write_text(yaml.safe_dump(data))
    res = run_sweep(f, tmp_path / "out", workers=0, progress=False)
    assert res.exit_code == 0 and res.diverged == ["wild/seed_0"]
    index = json.loads((tmp_path / "out" / "sweep.json").read_text())
    status = {r["id"]: r["status"] for r in index["runs"]}
    assert status == {"wild/seed_0": "diverged", "calm/seed_0": "done"}
    # resumed: the diverged run is a finished result, not redone
    again = run_sweep(f, tmp_path / "out", workers=0, progress=False)
    assert again.ran == 0 and again.skipped == 2
    index = json.loads((tmp_path / "out" / "sweep.json").read_text())
    assert {r["id"]: r["status"] for r in index["runs"]} == status
    rep = write_report(tmp_path / "out", tmp_path / "rep")
    table = pd.read_csv(rep / "summary.csv").set_index("label")
    assert table.loc["wild", "diverged"] == 1 and table.loc["calm", "diverged"] == 0
    assert pd.isna(table.loc["wild", "final_train_reward"])
    assert "Diverged (stopped on a non-finite number" in (rep / "report.md").read_text()
