"""The PettingZoo adapter trains: 3DPG over the simulated network on mpe2 simple_spread_v4."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

pytest.importorskip("mpe2")

from cosim.runner import run_to_dir
from cosim.scenario import scenario_from_dict


def test_3dpg_trains_on_mpe2_simple_spread(tmp_path: Path) -> None:
    sc = scenario_from_dict(
        {
            "name": "mpe2-spread",
            "seed": 1,
            "steps": 200,  # 8 episodes of mpe2's 25 cycles
            "network": {
                "topology": {"kind": "full", "n_agents": 2},
                "channel": {"kind": "bernoulli", "p": 0.5, "bits_per_slot": 15000},
            },
            "task": {
                "kind": "pettingzoo",
                "env": "mpe2.simple_spread_v4",
                "kwargs": {"N": 2, "continuous_actions": True},
            },
            "learner": {
                "kind": "3dpg",
                "critic": {"hidden": [32, 16]},
                "batch_size": 16,
                "learning_starts": 32,
            },
            "train": {"eval_every": 4, "eval_episodes": 1},
        }
    )
    summary = run_to_dir(sc, tmp_path, progress=False)
    ep = pd.read_parquet(tmp_path / "epochs.parquet")
    assert len(ep) == 8
    assert np.isfinite(ep["reward"]).all()
    assert ep["losses_critic_0"].notna().any()  # training steps really ran
    assert np.isfinite(summary["final_eval_reward"])
    kinds = {a["kind"] for a in summary["aoi"]}
    assert {"policy", "data"} <= kinds  # policies and tuples travelled over the network
    assert 0.0 < summary["availability"][0]["fraction"] < 1.0
