"""cosim.results: runs and sweeps read back as tidy DataFrames."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

from cosim.analytics import expand
from cosim.configload import ConfigError
from cosim.results import Sweep, age_counts, age_stats, ccdf_from_counts, load, load_run, load_sweep
from cosim.sweep import run_sweep

SCENARIO = {
    "name": "r",
    "steps": 300,
    "network": {
        "topology": {"kind": "full", "n_agents": 2},
        "channel": {"kind": "bernoulli", "p": 0.3},
    },
    "traffic": {},
    "sweep": {
        "seeds": [0, 1],
        "grid": {"network.channel.p": [0.3679, 0.05]},
        "configs": [
            {
                "label": "random",
                "with_grid": False,
                "set": {
                    "traffic": None,
                    "task": {"kind": "spread"},
                    "learner": {"kind": "random"},
                    "train": {"eval_every": 2, "eval_episodes": 1},
                },
            },
            {"label": "net"},
        ],
    },
}


@pytest.fixture(scope="module")
def sweep_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    tmp = tmp_path_factory.mktemp("res")
    (tmp / "s.yaml").write_text(yaml.safe_dump(SCENARIO))
    res = run_sweep(tmp / "s.yaml", tmp / "out", workers=0, progress=False)
    assert res.exit_code == 0, res.failed
    return tmp / "out"


def test_load_run(sweep_dir: Path) -> None:
    run = load_run(sweep_dir / "random/seed_1")
    assert run.config["learner"]["kind"] == "random" and run.config["seed"] == 1
    assert run.summary == json.loads((sweep_dir / "random/seed_1/summary.json").read_text())
    ep = run.epochs()
    assert list(ep["epoch"]) == list(range(len(ep))) and len(ep) == 300 // 25
    assert {"reward", "reward_0", "reward_1", "eval_reward", "step"} <= set(ep.columns)
    pd.testing.assert_frame_equal(
        run.aoi(), pd.read_parquet(sweep_dir / "random/seed_1/aoi.parquet")
    )
    assert list(run.deliveries(["slot", "kind"]).columns) == ["slot", "kind"]
    assert load_run(sweep_dir / "net,p=0.05/seed_0").epochs().empty


def test_sweep_epochs_are_tidy(sweep_dir: Path) -> None:
    sw = load_sweep(sweep_dir)
    assert sw.labels == ["random", "net,p=0.3679", "net,p=0.05"]
    assert set(sw.keys) == {
        "traffic",
        "task.kind",
        "learner.kind",
        "train.eval_every",
        "train.eval_episodes",
        "network.channel.p",
    }
    assert sw.keys[-1] == "network.channel.p"  # config sets first, then the grid
    ep = sw.epochs()
    assert list(ep.columns[:3]) == ["run", "label", "seed"]
    assert set(ep["run"]) == {"random/seed_0", "random/seed_1"}  # network-only runs have none
    one = (
        ep[ep["run"] == "random/seed_1"]
        .drop(columns=["run", "label", *sw.keys])
        .reset_index(drop=True)
    )
    pd.testing.assert_frame_equal(
        one, load_run(sweep_dir / "random/seed_1").epochs(), check_like=True
    )
    assert (ep["learner.kind"] == "random").all() and (ep["network.channel.p"] == 0.3).all()


def test_summaries_and_aoi_summary(sweep_dir: Path) -> None:
    sw = load_sweep(sweep_dir)
    s = sw.summaries().set_index("run")
    assert len(s) == 6
    raw = json.loads((sweep_dir / "net,p=0.05/seed_1/summary.json").read_text())
    row = s.loc["net,p=0.05/seed_1"]
    assert row["wall_s"] == raw["wall_s"] and row["network.channel.p"] == 0.05 and row["seed"] == 1
    assert row["steps_per_s"] == pytest.approx(raw["steps"] / raw["wall_s"])
    frac = [a["fraction"] for a in raw["availability"]]
    assert row["availability"] == pytest.approx(np.mean(frac)) and row["availability_1"] == frac[1]
    assert s.loc["random/seed_0", "final_eval_reward"] == pytest.approx(
        json.loads((sweep_dir / "random/seed_0/summary.json").read_text())["final_eval_reward"]
    )
    a = sw.aoi_summary()
    assert {"receiver", "origin", "kind", "mean", "peak_mean", "p99", "max"} <= set(a.columns)
    mine = a[(a["run"] == "net,p=0.05/seed_1") & (a["kind"] == "policy") & (a["receiver"] == 0)]
    want = next(x for x in raw["aoi"] if x["kind"] == "policy" and x["receiver"] == 0)
    assert mine["mean"].item() == want["mean"]


def test_deliveries_are_read_only_when_asked(sweep_dir: Path) -> None:
    sw = load_sweep(sweep_dir)
    pairs = list(sw.iter_deliveries(columns=["slot", "bits"]))
    assert [r for r, _ in pairs] == [e.id for e in sw.entries]
    d = sw.deliveries(columns=["slot", "bits"], runs=["net,p=0.05/seed_0"])
    assert set(d["run"]) == {"net,p=0.05/seed_0"}
    assert d["bits"].sum() == pairs[4][1]["bits"].sum()


def test_age_counts_match_the_per_step_expansion(sweep_dir: Path) -> None:
    run = load_run(sweep_dir / "net,p=0.05/seed_0")
    pol = run.aoi()[run.aoi()["kind"] == "policy"]
    ages = expand(pol, run.steps).to_numpy().ravel()
    ages = ages[~np.isnan(ages)].astype(int)
    counts = age_counts(pol, run.steps)
    np.testing.assert_array_equal(counts, np.bincount(ages, minlength=len(counts)))
    st = age_stats(counts, over=50)
    assert st["mean"] == pytest.approx(ages.mean()) and st["p_over"] == pytest.approx(
        (ages > 50).mean()
    )
    assert 0 < st["p_over"] < 1
    c = ccdf_from_counts(counts).set_index("x")["p"]
    assert c[50] == pytest.approx(st["p_over"]) and c.iloc[-1] == 0
    np.testing.assert_array_equal(run.age_counts("policy", receivers=[0, 1]), counts)


def test_load_detects_runs_and_sweeps(sweep_dir: Path) -> None:
    assert isinstance(load(sweep_dir), Sweep)
    assert load(sweep_dir / "random/seed_0").summary["seed"] == 0
    one = Sweep.of_run(load_run(sweep_dir / "random/seed_0"))
    assert one.labels == ["r"] and len(one.epochs()) == 12


def test_missing_runs_are_listed_not_loaded(tmp_path: Path, sweep_dir: Path) -> None:
    import shutil

    copy = tmp_path / "copy"
    shutil.copytree(sweep_dir, copy)
    (copy / "net,p=0.05/seed_1/summary.json").unlink()
    sw = load_sweep(copy)
    assert [e.id for e in sw.missing] == ["net,p=0.05/seed_1"]
    assert len(sw.summaries()) == 5
    assert sw.table().set_index("run").loc["net,p=0.05/seed_1", "status"] == "done"  # index said so
    with pytest.raises(ConfigError, match="unfinished run"):
        load_run(copy / "net,p=0.05/seed_1")


@pytest.mark.parametrize("make", ["empty", "missing", "file"])
def test_not_a_run_or_sweep(tmp_path: Path, make: str) -> None:
    d = tmp_path / "d"
    if make == "empty":
        d.mkdir()
    elif make == "file":
        d.write_text("x")
    with pytest.raises(ConfigError) as err:
        load(d)
    assert err.value.path == str(d)
    assert (
        "not found" if make == "missing" else "is not a run or sweep directory"
    ) in err.value.problem


def test_trained_learners_load_back(tmp_path: Path) -> None:
    import torch

    from cosim.runner import run_to_dir
    from cosim.scenario import scenario_from_dict

    data = {
        "name": "t",
        "steps": 150,
        "network": {"topology": {"kind": "full", "n_agents": 2}, "channel": {"kind": "ideal"}},
        "task": {"kind": "spread"},
        "learner": {
            "kind": "3dpg",
            "critic": {"hidden": [16, 8]},
            "batch_size": 8,
            "learning_starts": 16,
            "replay_capacity": 100,
        },
        "train": {"eval_every": 0, "eval_episodes": 1},
    }
    run_to_dir(scenario_from_dict(data), tmp_path / "t", progress=False)
    ln = load_run(tmp_path / "t").learners()
    state = torch.load(tmp_path / "t" / "learners.pt", weights_only=True)
    for i in range(2):
        want = state["actors"][0, i, i, ln.real_index[i]].numpy()
        assert np.array_equal(ln.policy_params(i), want)
    # the ideal channel stores one tuple per agent per step: training from the 16th step on
    assert list(ln.actor_opt.steps) == [150 - 16 + 1] * 2
    acts = ln.act([np.zeros(6, np.float32)] * 2, explore=False)
    assert [a.shape for a in acts] == [(2,), (2,)]


def test_network_only_run_has_no_learners(sweep_dir: Path) -> None:
    with pytest.raises(ConfigError, match=r"has no learners.pt \(a network-only run\)"):
        load_run(sweep_dir / "net,p=0.05/seed_0").learners()
    assert load_run(sweep_dir / "random/seed_0").learners().n_agents == 2


def test_a_run_written_with_the_old_flat_topology_loads_as_a_scenario(
    sweep_dir: Path, tmp_path: Path
) -> None:
    """Runs of versions before the tagged topologies stored every kind's fields; they load,
    and their config builds a scenario again (what diagnose and the reports do)."""
    import shutil

    from cosim.scenario import scenario_from_dict

    old = tmp_path / "old_run"
    shutil.copytree(sweep_dir / "random/seed_1", old)
    config = yaml.safe_load((old / "config.yaml").read_text())
    config["network"]["topology"].update(
        {"rows": None, "cols": None, "radius": 0.35, "placement_seed": 0, "edges": []}
    )
    (old / "config.yaml").write_text(yaml.safe_dump(config, sort_keys=False))
    run = load_run(old)
    assert "radius" not in run.config["network"]["topology"]
    assert scenario_from_dict(run.config).network.topology.kind == "full"
    assert run.learners() is not None
