"""Logs spooled to disk during a run: the same outputs as logs kept in memory."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from builders import TINY_3DPG

from channels import logs as rowlogs
from channels.aoi import AoiLog
from cosim.runner import run_to_dir
from cosim.scenario import scenario_from_dict

GRID = {
    "name": "spool",
    "seed": 3,
    "steps": 400,
    "network": {
        "topology": {"kind": "grid", "n_agents": 9},
        "channel": {"kind": "bernoulli", "p": 0.4, "bits_per_slot": 3000},
        "routing": {"kind": "flooding"},
    },
    "traffic": {"policy_params": 300, "state_dim": 4, "action_dim": 2, "checkpoint_every": 150},
}
LEARN = {
    "name": "spool-learn",
    "steps": 150,
    "network": {"channel": {"kind": "bernoulli", "p": 0.5, "bits_per_slot": 15000}},
    "task": {"kind": "spread"},
    "learner": dict(TINY_3DPG),
    "train": {"eval_every": 0, "checkpoint_every": 2},
}


def _outputs(out: Path) -> tuple[dict[str, pd.DataFrame], dict]:
    frames = {p.name: pd.read_parquet(p) for p in sorted(out.glob("*.parquet"))}
    summary = json.loads((out / "summary.json").read_text())
    for key in ("wall_s", "agent_slots_per_s", "steps_per_s", "train_s"):
        summary.pop(key, None)
    return frames, summary


def _same(a: Path, b: Path) -> None:
    fa, sa = _outputs(a)
    fb, sb = _outputs(b)
    assert fa.keys() == fb.keys()
    for name in fa:
        pd.testing.assert_frame_equal(fa[name], fb[name], check_exact=True)
    assert sa == sb


@pytest.mark.parametrize(
    ("data", "engine"), [(GRID, "simpy"), (GRID, "compiled"), (LEARN, "simpy")]
)
def test_spooled_logs_give_the_same_outputs(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, data: dict, engine: str
) -> None:
    data = {**data, "network": {**data["network"], "engine": engine}}
    run_to_dir(scenario_from_dict(data), tmp_path / "memory", progress=False)
    spilled: list[int] = []
    real = rowlogs.RowLog._spill

    def spill(self: rowlogs.RowLog) -> None:
        spilled.append(self._n_blocked)
        real(self)

    monkeypatch.setattr(rowlogs, "SPOOL_ROWS", 200)
    monkeypatch.setattr(rowlogs.RowLog, "_spill", spill)
    run_to_dir(scenario_from_dict(data), tmp_path / "spooled", progress=False)
    # several files per log, read back one at a time (the learning run's few rows: one)
    assert len(spilled) >= (1 if "task" in data else 3)
    _same(tmp_path / "memory", tmp_path / "spooled")
    assert not list((tmp_path / "spooled").glob(".spool-*"))  # removed once written


def test_a_spooled_run_resumes_to_the_same_outputs(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import channels.network

    sc = scenario_from_dict(GRID)
    run_to_dir(sc, tmp_path / "memory", progress=False)
    monkeypatch.setattr(rowlogs, "SPOOL_ROWS", 300)
    real = channels.network.Network.run_slots

    def crash(self, end_slot):  # type: ignore[no-untyped-def]
        if end_slot > 320:
            raise RuntimeError("killed")
        return real(self, end_slot)

    monkeypatch.setattr(channels.network.Network, "run_slots", crash)
    data = {**GRID, "network": {**GRID["network"], "engine": "simpy"}}
    sc = scenario_from_dict(data)
    with pytest.raises(RuntimeError, match="killed"):
        run_to_dir(sc, tmp_path / "spooled", progress=False)
    assert list((tmp_path / "spooled").glob(".spool-*.npy"))
    monkeypatch.setattr(channels.network.Network, "run_slots", real)
    run_to_dir(sc, tmp_path / "spooled", resume=True, progress=False)
    ref = scenario_from_dict({**GRID, "network": {**GRID["network"], "engine": "simpy"}})
    run_to_dir(ref, tmp_path / "ref", progress=False)
    fa, _ = _outputs(tmp_path / "ref")
    fb, _ = _outputs(tmp_path / "spooled")
    for name in fa:
        pd.testing.assert_frame_equal(fa[name], fb[name], check_exact=True)


def test_chunks_and_array_read_spool_files_and_memory_alike(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(rowlogs, "SPOOL_ROWS", 10)
    log = AoiLog()
    log.spool_into(tmp_path / "s")
    rows = np.arange(5 * 57).reshape(57, 5)
    for r in rows:
        log.add(*map(int, r))
        if r[0] % 7 == 0:
            log.compact()
    log.compact()
    assert log.spooled and len(log) == 57
    for start in (0, 9, 10, 30, 56, 57):
        np.testing.assert_array_equal(log.array(start), rows[start:])
        assert sum(len(c) for c in log.chunks(start)) == 57 - start
