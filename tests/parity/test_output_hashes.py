"""Every shipped scenario at a short length, both engines, and resumed runs give the
network outputs recorded in ``tests/golden_hashes.json`` (see ``tests/harness.py``)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest
from harness import GOLDEN, Case, all_hashes, cases, portable_hashes, run_case

CASES = cases()
UPDATE = os.environ.get("COSIM_UPDATE_GOLDEN") == "1"
_found: dict[str, dict[str, str]] = {}


def _golden() -> dict[str, dict[str, str]]:
    return json.loads(GOLDEN.read_text()) if GOLDEN.is_file() else {}


def test_the_harness_covers_every_scenario_file() -> None:
    names = {c.name.split("[")[0].split("/")[0] for c in CASES}
    files = {p.stem for p in (Path(__file__).parents[2] / "scenarios").glob("*.yaml")}
    assert files <= names and any(c.name.endswith("[compiled]") for c in CASES)
    assert sum(c.name.startswith("tiny/") for c in CASES) >= 8


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_outputs_match_the_golden_hashes(case: Case, tmp_path: Path) -> None:
    got = portable_hashes(run_case(case, tmp_path / "run"))
    if UPDATE:
        _found[case.name] = got
        data = {**_golden(), **_found}
        GOLDEN.write_text(json.dumps(dict(sorted(data.items())), indent=1) + "\n")
        return
    want = _golden().get(case.name)
    assert want is not None, f"{case.name}: no golden hashes (COSIM_UPDATE_GOLDEN=1 to add)"
    assert got == want


def _crash_then_resume(case: Case, out: Path, monkeypatch: pytest.MonkeyPatch, after: int) -> None:
    """Run until just after checkpoint number ``after`` is on disk, 'die', then --resume."""
    from cosim import checkpoints
    from cosim.runner import run_to_dir
    from cosim.scenario import scenario_from_dict

    sc = scenario_from_dict(case.data)
    real, written = checkpoints.write, []

    def write(path: Path, payload: bytes) -> None:
        real(path, payload)
        written.append(path)
        if len(written) == after:
            raise RuntimeError("killed")

    monkeypatch.setattr(checkpoints, "write", write)
    with pytest.raises(RuntimeError, match="killed"):
        run_to_dir(sc, out, progress=False)
    monkeypatch.undo()
    summary = run_to_dir(sc, out, resume=True, progress=False)
    assert summary["resumed_from_step"] > 0


@pytest.mark.parametrize(
    ("name", "changes", "after"),
    [
        ("tiny/paper_exp2/lambda=e^-1/seed_0", {}, 1),  # mid-run (step 100 of 200)
        ("tiny/paper_exp2/lambda=e^-1/seed_0", {}, 2),  # the checkpoint at the last step
        ("tiny/whatif_line_flooding", {"traffic.checkpoint_every": 50}, 2),
    ],
)
def test_resumed_runs_hash_like_uninterrupted_ones(
    name: str, changes: dict, after: int, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from cosim.configload import apply_override

    case = next(c for c in CASES if c.name.startswith(name))
    data = json.loads(json.dumps(case.data))
    for key, value in changes.items():
        apply_override(data, key.split("."), value)
    case = Case(case.name, data)
    whole = all_hashes(run_case(case, tmp_path / "whole"))
    _crash_then_resume(case, tmp_path / "resumed", monkeypatch, after)
    assert all_hashes(tmp_path / "resumed") == whole
