"""Network-only runs stop and resume: the resumed run's results equal an uninterrupted one."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pandas as pd
import pytest

from channels.compiled import CompiledNetwork
from channels.network import Network
from cosim.configload import ConfigError
from cosim.netrun import NET_CHECKPOINT
from cosim.runner import run_to_dir
from cosim.scenario import Scenario, scenario_from_dict

TIMING = {"wall_s", "agent_slots_per_s", "resumed_from_step"}


def scenario(network: dict[str, Any], steps: int = 300, every: int = 40) -> Scenario:
    return scenario_from_dict(
        {
            "name": "resume",
            "seed": 3,
            "steps": steps,
            "network": network,
            "traffic": {
                "policy_params": 500,
                "state_dim": 6,
                "action_dim": 2,
                "checkpoint_every": every,
            },
        }
    )


NETWORKS = {
    "grid-flooding": {
        "topology": {"kind": "grid", "n_agents": 9},
        "channel": {"kind": "bernoulli", "p": 0.4, "bits_per_slot": 8000},
        "routing": {"kind": "flooding"},
    },
    "grid-flooding-simpy": {
        "topology": {"kind": "grid", "n_agents": 9},
        "channel": {"kind": "bernoulli", "p": 0.4, "bits_per_slot": 8000},
        "routing": {"kind": "flooding"},
        "engine": "simpy",
    },
    "ideal-share-compiled": {  # the compiled engine, every slot an access
        "topology": {"kind": "ring", "n_agents": 5},
        "channel": {"kind": "ideal"},
        "routing": {"kind": "flooding", "prune": False},
        "schedule": {"kind": "share", "policy_share": 0.3, "tuple_queue": 50},
        "slots_per_step": 2,
        "engine": "compiled",
    },
    "delay-and-slots": {  # deliveries still in flight at the checkpoint
        "topology": {"kind": "line", "n_agents": 4},
        "channel": {"kind": "bernoulli", "p": 0.5, "bits_per_slot": 8000},
        "routing": {"kind": "flooding"},
        "delay_slots": 5,
        "slots_per_step": 2,
    },
    "erasure-acks": {  # retransmission state
        "topology": {"kind": "star", "n_agents": 4},
        "channel": {"kind": "erasure", "q": 0.5, "ack": True, "bits_per_slot": 8000},
        "routing": {"kind": "flooding"},
    },
}


class Crash(RuntimeError):
    pass


def crash_after(monkeypatch: pytest.MonkeyPatch, slot: int) -> None:
    """Make the run die once it is asked to go past ``slot`` (either engine)."""
    for cls in (Network, CompiledNetwork):
        original = cls.run_slots

        def run_slots(self: Any, end_slot: int, original: Any = original) -> None:
            if end_slot > slot:
                raise Crash
            original(self, end_slot)

        monkeypatch.setattr(cls, "run_slots", run_slots)


def crashed_run(sc: Scenario, out: Path, slot: int) -> None:
    """Run ``sc`` into ``out`` and let it die past ``slot``, leaving its checkpoints."""
    with pytest.MonkeyPatch.context() as m:
        crash_after(m, slot)
        with pytest.raises(Crash):
            run_to_dir(sc, out, progress=False)


@pytest.mark.parametrize("name", sorted(NETWORKS))
def test_resume_after_crash_equals_uninterrupted(name: str, tmp_path: Path) -> None:
    sc = scenario(NETWORKS[name])
    full = run_to_dir(sc, tmp_path / "full", progress=False)

    cut = tmp_path / "cut"
    crashed_run(sc, cut, 130 * sc.network.slots_per_step)
    assert (cut / NET_CHECKPOINT).is_file()
    assert not (cut / "summary.json").exists()
    # checkpoints at steps 40, 80 and 120, each adding one part with the new log rows
    parts = sorted(p.name for p in cut.glob("checkpoint.log-*.npz"))
    assert parts == [f"checkpoint.log-{k:05d}.npz" for k in range(3)]

    resumed = run_to_dir(sc, cut, resume=True, progress=False)
    assert resumed["resumed_from_step"] == 120
    for f in ("deliveries.parquet", "aoi.parquet"):
        pd.testing.assert_frame_equal(
            pd.read_parquet(tmp_path / "full" / f), pd.read_parquet(cut / f)
        )
    strip = lambda s: {k: v for k, v in s.items() if k not in TIMING}  # noqa: E731
    assert strip(json.loads((cut / "summary.json").read_text())) == strip(full)
    assert not (cut / NET_CHECKPOINT).exists()  # the finished run's logs replace it
    assert not list(cut.glob("checkpoint.log-*"))


def test_checkpointing_does_not_change_results(tmp_path: Path) -> None:
    net = NETWORKS["grid-flooding"]
    run_to_dir(scenario(net, every=0), tmp_path / "plain", progress=False)
    run_to_dir(scenario(net, every=7), tmp_path / "ckpt", progress=False)
    for f in ("deliveries.parquet", "aoi.parquet"):
        assert (tmp_path / "plain" / f).read_bytes() == (tmp_path / "ckpt" / f).read_bytes()


def test_resume_without_checkpoint_is_a_user_error(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="--resume: no checkpoint"):
        run_to_dir(scenario(NETWORKS["grid-flooding"]), tmp_path / "none", resume=True)


def test_resume_with_another_scenario_is_refused(tmp_path: Path) -> None:
    sc = scenario(NETWORKS["grid-flooding"])
    crashed_run(sc, tmp_path / "cut", 100)
    other = scenario(NETWORKS["grid-flooding"], steps=400)
    with pytest.raises(ConfigError, match="scenario differs"):
        run_to_dir(other, tmp_path / "cut", resume=True, progress=False)


def test_resume_of_a_finished_run_says_so(tmp_path: Path) -> None:
    sc = scenario(NETWORKS["grid-flooding"], steps=50)
    run_to_dir(sc, tmp_path / "done", progress=False)
    with pytest.raises(ConfigError, match="holds a finished run"):
        run_to_dir(sc, tmp_path / "done", resume=True, progress=False)


def test_a_missing_log_part_is_a_user_error(tmp_path: Path) -> None:
    sc = scenario(NETWORKS["grid-flooding"])
    crashed_run(sc, tmp_path / "cut", 130)
    (tmp_path / "cut" / "checkpoint.log-00001.npz").unlink()
    with pytest.raises(ConfigError, match=r"part .* is missing"):
        run_to_dir(sc, tmp_path / "cut", resume=True, progress=False)


def test_a_checkpoint_with_the_flat_topology_of_older_versions_resumes(tmp_path: Path) -> None:
    """Before topologies were tagged kinds, every stored topology carried every kind's
    fields; such a checkpoint is the same scenario and resumes to the same results."""
    import numpy as np
    import yaml

    from cosim import checkpoints
    from cosim.checkpoints import npz_bytes, read_npz

    sc = scenario(NETWORKS["grid-flooding"])
    full = run_to_dir(sc, tmp_path / "full", progress=False)
    cut = tmp_path / "cut"
    crashed_run(sc, cut, 130)
    ck = cut / NET_CHECKPOINT
    arrays = read_npz(ck)
    meta = json.loads(str(arrays.pop("__meta__")))
    stored = yaml.safe_load(meta["config"])
    flat = {"rows": None, "cols": None, "radius": 0.35, "placement_seed": 0, "edges": []}
    stored["network"]["topology"] = {**stored["network"]["topology"], **flat}
    meta["config"] = yaml.safe_dump(stored, sort_keys=False, default_flow_style=None)
    checkpoints.write(ck, npz_bytes(__meta__=np.array(json.dumps(meta)), **arrays))

    resumed = run_to_dir(sc, cut, resume=True, progress=False)
    assert resumed["resumed_from_step"] == 120
    strip = lambda s: {k: v for k, v in s.items() if k not in TIMING}  # noqa: E731
    assert strip(resumed) == strip(full)
    meta["config"] = meta["config"].replace("n_agents: 9", "n_agents: 10")
    crashed_run(sc, tmp_path / "other", 130)
    ck2 = tmp_path / "other" / NET_CHECKPOINT
    checkpoints.write(ck2, npz_bytes(__meta__=np.array(json.dumps(meta)), **arrays))
    with pytest.raises(ConfigError, match="the scenario differs"):
        run_to_dir(sc, tmp_path / "other", resume=True, progress=False)
