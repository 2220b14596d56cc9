"""Every scenario shipped in scenarios/ is run: tiny ones whole, full-size ones shortened."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from cosim.runner import run_to_dir
from cosim.scenario import load_scenario, read_yaml, scenario_to_dict
from cosim.sweep import run_sweep

ROOT = Path(__file__).resolve().parents[2] / "scenarios"
TINY = sorted((ROOT / "tiny").glob("*.yaml"))
FULL = sorted(ROOT.glob("*.yaml"))


def test_the_folder_has_tiny_versions_of_each_kind() -> None:
    names = {p.stem for p in TINY}
    assert {"paper_exp1", "paper_exp2", "whatif_policy_share", "whatif_aloha"} <= names
    assert {p.stem for p in FULL} <= names | {"whatif_line_flooding", "whatif_grid_flooding"}


def _run(path: Path, out: Path, overrides: list[str]) -> None:
    data = read_yaml(path)
    if "sweep" in data:
        res = run_sweep(path, out, overrides=overrides, workers=0, progress=False)
        assert not res.failed, res.failed
        index = json.loads((out / "sweep.json").read_text())
        runs = index["runs"] if isinstance(index, dict) else index
        assert runs and all(r["status"] == "done" for r in runs)
    else:
        summary = run_to_dir(load_scenario(path, overrides), out, progress=False)
        assert summary["steps"] > 0
        assert (out / "summary.json").exists()


@pytest.mark.parametrize("path", TINY, ids=lambda p: p.stem)
def test_tiny_scenario_runs(path: Path, tmp_path: Path) -> None:
    _run(path, tmp_path / path.stem, [])


@pytest.mark.parametrize("path", FULL, ids=lambda p: p.stem)
def test_full_scenario_runs_shortened(path: Path, tmp_path: Path) -> None:
    """The full-size files validate in every sweep combination and run for a few steps."""
    overrides = ["steps=40"]
    if "sweep" in read_yaml(path):
        overrides.append("sweep.seeds=[0]")
    _run(path, tmp_path / path.stem, overrides)


@pytest.mark.parametrize(
    ("d", "sets"), [(4, "[0, 4, 8, 3]"), (8, "[0, 8, 16, 7]")], ids=["d4", "d8"]
)
def test_entity_sweep_files_are_the_sharp_files_with_the_reported_sets(d: int, sets: str) -> None:
    """multihop_entity_dD.yaml resolves to the config of the documented runs:
    multihop_sharp_dD.yaml with the entity actor's and the schedule's ``--set``s."""
    entity = scenario_to_dict(load_scenario(ROOT / f"multihop_entity_d{d}.yaml"))
    sharp = scenario_to_dict(
        load_scenario(
            ROOT / f"multihop_sharp_d{d}.yaml",
            [
                f"learner.actor={{kind: entity, sets: {sets}, width: 16, layers: 2, heads: 4, "
                "out_init: 0.01}",
                "network.schedule={kind: share, policy_share: 0.5}",
            ],
        )
    )
    entity.pop("sweep")
    sharp.pop("sweep")
    assert entity == sharp
