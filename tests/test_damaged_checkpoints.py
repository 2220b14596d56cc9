"""A checkpoint damaged on disk is a one-line error on --resume, never a traceback."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import yaml

LEARN = {
    "name": "dmg",
    "steps": 100,
    "task": {"kind": "spread"},
    "learner": {
        "kind": "3dpg",
        "critic": {"hidden": [16, 8]},
        "batch_size": 8,
        "learning_starts": 16,
    },
    "train": {"checkpoint_every": 1, "eval_every": 0},
}
NET = {
    "name": "dmg-net",
    "steps": 300,
    "network": {"channel": {"kind": "bernoulli", "p": 0.3}},
    "traffic": {"checkpoint_every": 50},
}


def _cosim(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "cosim", *args], capture_output=True, text=True, timeout=300
    )


class Crash(RuntimeError):
    pass


def _interrupted_run(tmp: Path, data: dict, name: str, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A run left with its checkpoint, as after a crash half way."""
    from channels.compiled import CompiledNetwork
    from channels.network import Network
    from cosim.lockstep import Lockstep
    from cosim.netrun import run_traffic
    from cosim.scenario import scenario_from_dict

    f = tmp / "s.yaml"
    f.write_text(yaml.safe_dump(data))
    out = tmp / "run"
    out.mkdir()
    sc = scenario_from_dict(data)
    if "traffic" in data:
        for cls in (Network, CompiledNetwork):

            def run_slots(self, end_slot, original=cls.run_slots):
                if end_slot > 200:
                    raise Crash
                return original(self, end_slot)

            monkeypatch.setattr(cls, "run_slots", run_slots)
        with pytest.raises(Crash):
            run_traffic(sc, progress=False, checkpoint=out / name)
    else:
        ls = Lockstep(sc)
        ls.checkpoint_path = out / name
        inner = ls.learners.train_step

        def train_step() -> dict[str, float]:
            if ls.steps_done == 60:
                raise Crash
            return inner()

        ls.learners.train_step = train_step  # type: ignore[method-assign]
        with pytest.raises(Crash):
            ls.run(progress=False)
    assert (out / name).is_file()
    return f


@pytest.mark.parametrize("damage", ["truncate", "flip", "empty"])
@pytest.mark.parametrize("kind", ["learning", "network"])
def test_damaged_checkpoint_is_one_line(
    tmp_path: Path, kind: str, damage: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    data, name = (LEARN, "checkpoint.pt") if kind == "learning" else (NET, "checkpoint.npz")
    f = _interrupted_run(tmp_path, data, name, monkeypatch)
    ck = tmp_path / "run" / name
    raw = ck.read_bytes()
    if damage == "truncate":
        ck.write_bytes(raw[: len(raw) // 2])
    elif damage == "flip":
        mid = len(raw) // 3
        ck.write_bytes(raw[:mid] + bytes(b ^ 0xFF for b in raw[mid : mid + 64]) + raw[mid + 64 :])
    else:
        ck.write_bytes(b"")
    r = _cosim("run", str(f), "--out", str(tmp_path / "run"), "--resume", "--quiet")
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2, r.stderr
    assert len(lines) == 1 and lines[0].startswith("error: --resume: checkpoint "), r.stderr
    assert "damaged" in lines[0] and ck.is_file()  # nothing deleted
    assert not (tmp_path / "run" / "summary.json").exists()
