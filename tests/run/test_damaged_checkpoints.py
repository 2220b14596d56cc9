"""A damaged checkpoint: --resume falls back to the previous generation (one warning line)
and gets the same results; with no usable generation it is a one-line error, never a
traceback, and nothing is deleted."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest
import yaml
from builders import TINY_3DPG

LEARN = {
    "name": "dmg",
    "steps": 100,
    "task": {"kind": "spread"},
    "learner": dict(TINY_3DPG),
    "train": {"checkpoint_every": 1, "eval_every": 0},
}
NET = {
    "name": "dmg-net",
    "steps": 300,
    "network": {"channel": {"kind": "bernoulli", "p": 0.3}},
    "traffic": {"checkpoint_every": 50},
}


def _cosim(*args: str) -> subprocess.CompletedProcess[str]:
    """The CLI in this process (what the console script runs), its stderr captured."""
    import contextlib
    import io

    from cosim.cli import main

    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        rc = main(list(args))
    return subprocess.CompletedProcess(args, rc, "", err.getvalue())


def test_the_console_script_says_the_same(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    f = _interrupted_run(tmp_path, NET, "checkpoint.npz", monkeypatch)
    for name in ("checkpoint.npz", "checkpoint.npz.prev"):
        _damage(tmp_path / "run" / name, "empty")
    r = subprocess.run(
        [sys.executable, "-m", "cosim", "run", str(f), "--out", str(tmp_path / "run"), "--resume"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "Traceback" not in r.stderr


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
    monkeypatch.undo()  # the resume runs the real code
    assert (out / name).is_file()
    return f


def _damage(path: Path, how: str) -> None:
    raw = path.read_bytes()
    if how == "truncate":
        path.write_bytes(raw[: len(raw) // 2])
    elif how == "flip":
        mid = len(raw) // 3
        path.write_bytes(raw[:mid] + bytes(b ^ 0xFF for b in raw[mid : mid + 64]) + raw[mid + 64 :])
    elif how == "empty":
        path.write_bytes(b"")
    else:
        path.unlink()


def _frames(out: Path) -> dict[str, pd.DataFrame]:
    return {p.name: pd.read_parquet(p) for p in sorted(out.glob("*.parquet"))}


_REFERENCE: dict[str, dict[str, pd.DataFrame]] = {}


def _reference(kind: str, factory: pytest.TempPathFactory) -> dict[str, pd.DataFrame]:
    """The outputs of the run never interrupted (one per kind for the module)."""
    if kind not in _REFERENCE:
        out = factory.mktemp(f"ref-{kind}")
        f = out / "s.yaml"
        f.write_text(yaml.safe_dump(_kind(kind)[0]))
        assert _cosim("run", str(f), "--out", str(out / "run"), "--quiet").returncode == 0
        _REFERENCE[kind] = _frames(out / "run")
    return _REFERENCE[kind]


def _kind(kind: str) -> tuple[dict, str]:
    return (LEARN, "checkpoint.pt") if kind == "learning" else (NET, "checkpoint.npz")


@pytest.mark.parametrize("damage", ["truncate", "flip", "empty"])
@pytest.mark.parametrize("kind", ["learning", "network"])
def test_no_usable_generation_is_one_line(
    tmp_path: Path, kind: str, damage: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    data, name = _kind(kind)
    f = _interrupted_run(tmp_path, data, name, monkeypatch)
    ck, prev = tmp_path / "run" / name, tmp_path / "run" / f"{name}.prev"
    assert prev.is_file()  # the generation before the newest is kept
    _damage(ck, damage)
    _damage(prev, "flip")
    r = _cosim("run", str(f), "--out", str(tmp_path / "run"), "--resume", "--quiet")
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2, r.stderr
    assert len(lines) == 1 and lines[0].startswith("error: --resume: no usable checkpoint"), lines
    assert "newest is" in lines[0] and "previous is damaged" in lines[0]
    assert ck.is_file() and prev.is_file()  # nothing deleted
    assert not (tmp_path / "run" / "summary.json").exists()


@pytest.mark.parametrize("kind", ["learning", "network"])
def test_only_generation_damaged_is_one_line(
    tmp_path: Path, kind: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    data, name = _kind(kind)
    f = _interrupted_run(tmp_path, data, name, monkeypatch)
    ck = tmp_path / "run" / name
    (tmp_path / "run" / f"{name}.prev").unlink()
    _damage(ck, "truncate")
    r = _cosim("run", str(f), "--out", str(tmp_path / "run"), "--resume", "--quiet")
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1, r.stderr
    assert lines[0].startswith("error: --resume: checkpoint ") and "damaged" in lines[0]
    assert ck.is_file()


@pytest.mark.parametrize(
    ("kind", "damage"),
    [
        ("learning", "truncate"),
        ("learning", "missing"),
        ("network", "flip"),
        ("network", "missing"),
        ("network", "part"),
    ],
)
def test_damaged_newest_resumes_from_the_previous_generation(
    tmp_path: Path,
    kind: str,
    damage: str,
    monkeypatch: pytest.MonkeyPatch,
    tmp_path_factory: pytest.TempPathFactory,
) -> None:
    """Same outputs as a run never interrupted: the previous generation is a whole state."""
    data, name = _kind(kind)
    f = _interrupted_run(tmp_path, data, name, monkeypatch)
    run = tmp_path / "run"
    if damage == "part":  # the newest log part, which only the newest generation lists
        parts = sorted(run.glob(f"{Path(name).stem}.log-*.npz"))
        _damage(parts[-1], "truncate")
    else:
        _damage(run / name, damage)  # "missing": as if killed between the two renames
    r = _cosim("run", str(f), "--out", str(run), "--resume", "--quiet")
    assert r.returncode == 0, r.stderr
    warn = [ln for ln in r.stderr.splitlines() if ln.startswith("warning:")]
    assert len(warn) == 1 and "resuming from the previous one" in warn[0], r.stderr
    got, want = _frames(run), _reference(kind, tmp_path_factory)
    assert got.keys() == want.keys() and got
    for key in want:
        pd.testing.assert_frame_equal(got[key], want[key], check_exact=True)
    assert not list(run.glob("checkpoint*")) and not list(run.glob(".checkpoint*"))
