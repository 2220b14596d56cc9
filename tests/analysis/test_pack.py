"""Packed sweeps and sweeps in parts: a report over a packed part and a new part equals the
report of the whole sweep; kept evaluations are reused only while the learners are the same."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest
import yaml
from builders import TINY_3DPG

from cosim.configload import ConfigError
from cosim.pack import KEPT, pack_sweep
from cosim.report import write_report
from cosim.results import Sweep, load_parts, load_run, load_sweep
from cosim.sweep import run_sweep

SCENARIO = {
    "name": "parts",
    "steps": 50,
    "task": {"kind": "spread"},
    "learner": TINY_3DPG,
    "train": {"eval_every": 2, "eval_episodes": 1},
    "network": {"channel": {"kind": "bernoulli", "p": 0.3679}},
    "sweep": {"seeds": [0, 1, 2], "grid": {"network.channel.p": [0.3679, 0.1353]}},
}
WALL = {"wall_s", "steps_per_s", "train_s", "agent_slots_per_s"}
"""Columns of runs.csv that are clock readings, different in every run."""


def _sweep(root: Path, name: str, seeds: list[int]) -> Path:
    data = {**SCENARIO, "sweep": {**SCENARIO["sweep"], "seeds": seeds}}
    (root / f"{name}.yaml").write_text(yaml.safe_dump(data))
    res = run_sweep(root / f"{name}.yaml", root / name, workers=0, progress=False)
    assert res.exit_code == 0, res.failed
    return root / name


@pytest.fixture(scope="module")
def parts(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("parts")
    return {
        "whole": _sweep(root, "whole", [0, 1, 2]),
        "a": _sweep(root, "a", [0, 1]),
        "b": _sweep(root, "b", [2]),
        "root": root,
    }


def _table(report: Path, name: str) -> pd.DataFrame:
    df = pd.read_csv(report / name)
    df = df.drop(columns=[c for c in df.columns if c in WALL or c.endswith("wall_s")])
    return df.sort_values(list(df.columns[:2])).reset_index(drop=True)


def test_a_packed_part_beside_a_new_part_reports_like_the_whole_sweep(
    parts: dict[str, Path],
) -> None:
    packed = parts["root"] / "a_packed"
    assert pack_sweep(parts["a"], packed, eval_episodes=3, workers=2) == 4  # 2 processes
    for run in packed.glob("*/seed_*"):
        assert sorted(p.name for p in run.iterdir()) == sorted(KEPT)
    whole = write_report(parts["whole"], parts["root"] / "rw", eval_episodes=3)
    both = write_report([packed, parts["b"]], parts["root"] / "rb", eval_episodes=3)
    runs = _table(both, "runs.csv")
    assert runs["posthoc_eval_reward"].notna().all() and len(runs) == 6
    pd.testing.assert_frame_equal(runs, _table(whole, "runs.csv"))
    summary = _table(both, "summary.csv")
    pd.testing.assert_frame_equal(summary, _table(whole, "summary.csv"))
    assert set(summary["n_seeds"]) == {3}


def test_kept_evaluations_are_reused_only_for_the_same_learners(
    parts: dict[str, Path], monkeypatch: pytest.MonkeyPatch
) -> None:
    run = load_run(next(iter(sorted(parts["b"].glob("*/seed_2")))))
    first = run.evaluate(2)
    assert run.files.evaluations.is_file()
    import cosim.evaluation

    def no_second_evaluation(*args: object, **kwargs: object) -> None:
        raise AssertionError("evaluated again")

    monkeypatch.setattr(cosim.evaluation, "episode_rewards", no_second_evaluation)
    assert run.evaluate(2) == first
    assert run.evaluation(5) is None  # another episode count is another evaluation
    with run.files.learners.open("ab") as fh:  # other learners: the kept figure is stale
        fh.write(b"\0")
    assert run.evaluation(2) is None


def test_parts_must_not_overlap_or_disagree(parts: dict[str, Path], tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"run .*seed_0 is also in"):
        load_parts([parts["whole"], parts["a"]])
    other = {**SCENARIO, "steps": 25, "sweep": {**SCENARIO["sweep"], "seeds": [5]}}
    (tmp_path / "o.yaml").write_text(yaml.safe_dump(other))
    assert run_sweep(tmp_path / "o.yaml", tmp_path / "o", workers=0, progress=False).exit_code == 0
    with pytest.raises(ConfigError, match=r"differs from the one in .* at steps$"):
        load_parts([parts["b"], tmp_path / "o"])
    with pytest.raises(ConfigError, match=r"is a run, not a sweep"):
        load_parts([parts["b"], next(parts["a"].glob("*/seed_0"))])
    combined = load_parts([parts["a"], parts["b"]])
    assert isinstance(combined, Sweep) and len(list(combined.runs())) == 6
    assert sorted(combined.table()["seed"].unique()) == [0, 1, 2]


def test_parts_may_differ_in_checkpoints_and_finish_each_others_runs(
    parts: dict[str, Path], tmp_path: Path
) -> None:
    """Seed 2 is pending in one part (its index lists it) and finished in another, which
    also checkpoints at another spacing: the two read as one sweep."""
    data = {**SCENARIO, "sweep": {**SCENARIO["sweep"], "seeds": [2]}}
    data["train"] = {**SCENARIO["train"], "checkpoint_every": 1}
    (tmp_path / "c.yaml").write_text(yaml.safe_dump(data))
    assert run_sweep(tmp_path / "c.yaml", tmp_path / "c", workers=0, progress=False).exit_code == 0
    pending = tmp_path / "a_pending"
    pending.mkdir()
    index = json.loads((parts["a"] / "sweep.json").read_text())
    index["runs"] += [
        {**r, "id": r["id"].replace("seed_0", "seed_2"), "seed": 2, "status": "pending"}
        for r in index["runs"]
        if r["seed"] == 0
    ]
    (pending / "sweep.json").write_text(json.dumps(index))
    for run in parts["a"].glob("*/seed_*"):
        dest = pending / run.relative_to(parts["a"])
        dest.mkdir(parents=True)
        for f in run.iterdir():
            (dest / f.name).write_bytes(f.read_bytes())
    combined = load_parts([pending, tmp_path / "c"])
    assert combined.missing == [] and len(list(combined.runs())) == 6
    assert set(combined.table()["status"]) == {"done"}


def test_a_pack_keeps_its_evaluations_when_the_source_cannot_be_written(
    parts: dict[str, Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import cosim.results

    def refused(path: Path, obj: object) -> None:
        raise PermissionError(f"read-only: {path}")

    monkeypatch.setattr(cosim.results, "write_json", refused)
    pack_sweep(parts["b"], tmp_path / "p", eval_episodes=4)
    for run in (tmp_path / "p").glob("*/seed_2"):
        kept = json.loads((run / "evaluations.json").read_text())
        assert (4, 0) in [(e["episodes"], e["seed"]) for e in kept]
        source = parts["b"] / run.relative_to(tmp_path / "p") / "evaluations.json"
        before = json.loads(source.read_text()) if source.is_file() else []
        assert (4, 0) not in [(e["episodes"], e["seed"]) for e in before]
    # a report asking for another episode count says which runs it has no figure for
    rep = write_report(tmp_path / "p", tmp_path / "r", eval_episodes=5)
    assert "No post-hoc evaluation on 5 episodes" in (rep / "report.md").read_text()
    assert (pd.read_csv(rep / "summary.csv")["posthoc_missing"] == 1).all()


def test_pack_refuses_an_existing_destination_and_leaves_nothing_when_it_fails(
    parts: dict[str, Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    (tmp_path / "taken").mkdir()
    with pytest.raises(ConfigError, match="already exists"):
        pack_sweep(parts["b"], tmp_path / "taken")
    import cosim.pack

    calls = []

    def failing_copy(a: Path, b: Path) -> None:
        calls.append(a)
        if len(calls) > 2:
            raise OSError("disk full")
        Path(b).write_bytes(Path(a).read_bytes())

    monkeypatch.setattr(cosim.pack.shutil, "copyfile", failing_copy)
    with pytest.raises(OSError, match="disk full"):
        pack_sweep(parts["b"], tmp_path / "dest")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["taken"]
    assert load_sweep(parts["b"]).missing == []  # the source is untouched


def test_cli_pack_and_report_of_parts(
    parts: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from cosim.cli import main

    assert main(["pack", str(parts["b"]), str(tmp_path / "p"), "--quiet"]) == 0
    assert "packed 2 runs" in capsys.readouterr().err
    assert main(["report", str(tmp_path / "p"), str(parts["a"])]) == 2
    assert capsys.readouterr().err.strip() == (
        "error: --out: is required when the report reads several directories"
    )
    assert main(["pack", str(parts["b"]), str(tmp_path / "q"), "--workers", "0"]) == 2
    assert capsys.readouterr().err.strip() == "error: --workers: must be >= 1"
    args = [str(tmp_path / "p"), str(parts["a"]), "--baseline-episodes", "0"]
    assert main(["report", *args, "--out", str(tmp_path / "r")]) == 0
    assert (tmp_path / "r" / "report.md").read_text().count("| 3 |") == 2
