"""AoI against hop distance: the hop counts of each topology, and the report's table
against the closed form of a lone flooding source on a line."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from channels.config import topology
from channels.topology import hop_distances
from cosim.analytics import pair_hops
from cosim.report import write_report
from cosim.runner import run_to_dir
from cosim.scenario import scenario_from_dict


def test_hop_distances_of_the_rule_topologies() -> None:
    line = hop_distances(topology("line", n_agents=4))
    np.testing.assert_array_equal(line, np.abs(np.subtract.outer(np.arange(4), np.arange(4))))
    ring = hop_distances(topology("ring", n_agents=6))
    assert ring[0].tolist() == [0, 1, 2, 3, 2, 1]
    grid = hop_distances(topology("grid", n_agents=6, rows=2))  # 2 x 3
    assert grid[0].tolist() == [0, 1, 2, 1, 2, 3]  # Manhattan distance
    full = hop_distances(topology("full", n_agents=3))
    np.testing.assert_array_equal(full, 1 - np.eye(3, dtype=int))
    apart = hop_distances(topology("edges", n_agents=3, edges=((0, 1),), allow_disconnected=True))
    assert apart[0].tolist() == [0, 1, -1] and (apart == apart.T).all()


def test_the_ideal_channel_is_one_hop_whatever_the_topology() -> None:
    cfg = {"network": {"topology": {"kind": "line", "n_agents": 4}, "channel": {"kind": "ideal"}}}
    np.testing.assert_array_equal(pair_hops(cfg, 4), 1 - np.eye(4, dtype=int))


@pytest.mark.parametrize("p", [0.3, 0.6])
def test_report_table_matches_the_line_flooding_closed_form(tmp_path: Path, p: float) -> None:
    """Node 0 alone floods one-fragment policies down a line of 5 (relays send the newest
    copy they hold): the mean age at hop d is d / p - 1."""
    sc = scenario_from_dict(
        {
            "name": "hops",
            "seed": 5,
            "steps": 20000,
            "network": {
                "topology": {"kind": "line", "n_agents": 5},
                "channel": {"kind": "bernoulli", "p": p, "bits_per_slot": 15000},
                "routing": {"kind": "flooding", "relay_share": 1.0},
            },
            "traffic": {"policy_params": 29, "state_dim": 0, "action_dim": 0, "sources": [0]},
        }
    )
    run_to_dir(sc, tmp_path / "run", progress=False)
    out = write_report(tmp_path / "run", tmp_path / "report")
    table = pd.read_csv(out / "aoi_hops.csv")
    pol = table[table["kind"] == "policy"].sort_values("hops")
    assert pol["hops"].tolist() == [1, 2, 3, 4]
    np.testing.assert_allclose(pol["reference"], np.arange(1, 5) / p - 1)
    np.testing.assert_allclose(pol["mean"], pol["reference"], rtol=0.06)
    assert (out / "aoi_hops.png").is_file()
    assert "## AoI by hop distance" in (out / "report.md").read_text()
