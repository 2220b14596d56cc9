"""Same scenario + seed: byte-identical result files; another seed: other results."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pandas as pd
import pytest

from cosim.runner import run_to_dir
from cosim.scenario import Scenario, scenario_from_dict

FILES = ("deliveries.parquet", "aoi.parquet")


def scenario(seed: int, channel: dict[str, object]) -> Scenario:
    return scenario_from_dict(
        {
            "name": "det",
            "seed": seed,
            "steps": 800,
            "network": {
                "topology": {"kind": "grid", "n_agents": 4},
                "channel": channel,
                "routing": {"kind": "flooding"},
            },
            "traffic": {"policy_params": 500, "state_dim": 6, "action_dim": 2},
        }
    )


CHANNELS = [
    {"kind": "bernoulli", "p": 0.3, "bits_per_slot": 8000},
    {"kind": "aloha", "p": 0.3, "bits_per_slot": 8000},
    {"kind": "erasure", "q": 0.6, "ack": True, "bits_per_slot": 8000},
    {"kind": "gilbert_elliott", "bits_per_slot": 8000},
]


@pytest.mark.parametrize("channel", CHANNELS, ids=lambda c: str(c["kind"]))
def test_same_seed_same_bytes_other_seed_other_results(
    tmp_path: Path, channel: dict[str, object]
) -> None:
    a, b, c = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    sa = run_to_dir(scenario(7, channel), a, progress=False)
    sb = run_to_dir(scenario(7, channel), b, progress=False)
    run_to_dir(scenario(8, channel), c, progress=False)
    for name in FILES:
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
        assert (a / name).read_bytes() != (c / name).read_bytes(), name
    assert (a / "config.yaml").read_text() == (b / "config.yaml").read_text()
    # the summaries agree except for the wall-clock fields
    drop = ("wall_s", "agent_slots_per_s")
    assert {k: v for k, v in sa.items() if k not in drop} == {
        k: v for k, v in sb.items() if k not in drop
    }
    da = pd.read_parquet(a / "deliveries.parquet")
    dc = pd.read_parquet(c / "deliveries.parquet")
    assert len(da) > 300
    assert not (len(da) == len(dc) and (da.to_numpy() == dc.to_numpy()).all())


def test_outputs_are_independent_of_run_order(tmp_path: Path) -> None:
    """A run is not affected by another one in the same process (no global RNG state)."""
    ch = CHANNELS[0]
    run_to_dir(scenario(7, ch), tmp_path / "first", progress=False)
    run_to_dir(dataclasses.replace(scenario(9, ch), steps=500), tmp_path / "other", progress=False)
    run_to_dir(scenario(7, ch), tmp_path / "again", progress=False)
    for name in FILES:
        assert (tmp_path / "first" / name).read_bytes() == (tmp_path / "again" / name).read_bytes()
    summary = json.loads((tmp_path / "first" / "summary.json").read_text())
    assert summary["seed"] == 7 and summary["steps"] == 800
