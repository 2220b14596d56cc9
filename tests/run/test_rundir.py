"""A run directory holds exactly the files `cosim.rundir` names, and the readers find them."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from builders import TINY_3DPG

from cosim.results import load_run
from cosim.rundir import CHECKPOINTS, RUN_FILES, RunDir
from cosim.runner import run_to_dir
from cosim.scenario import scenario_from_dict


def _scenario(learning: bool) -> Any:
    data: dict[str, Any] = {
        "name": "rundir",
        "seed": 0,
        "steps": 60,
        "network": {"topology": {"kind": "full", "n_agents": 2}, "channel": {"kind": "ideal"}},
    }
    if learning:
        data |= {
            "task": {"kind": "spread", "horizon": 20},
            "learner": TINY_3DPG,
            "train": {"eval_every": 0, "eval_episodes": 1, "checkpoint_every": 1},
        }
    else:
        data |= {"traffic": {"checkpoint_every": 10}}
    return scenario_from_dict(data)


@pytest.mark.parametrize("learning", [False, True])
def test_a_finished_run_holds_the_named_files_and_nothing_else(
    tmp_path: Path, learning: bool
) -> None:
    out = tmp_path / "run"
    run_to_dir(_scenario(learning), out, progress=False)
    files = RunDir(out)
    written = {p.name for p in out.iterdir()}
    expected = {files.config, files.summary, files.aoi, files.deliveries}
    if learning:
        expected |= {files.epochs, files.learners}
    assert written == {p.name for p in expected}
    assert written <= set(RUN_FILES) and not written & set(CHECKPOINTS)
    assert files.finished
    run = load_run(out)
    assert run.files == files and run.has_epochs is learning
    assert len(run.aoi()) > 0 and len(run.deliveries()) > 0
