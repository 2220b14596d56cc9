"""Network-only runs: the ``traffic`` stand-in feeding the simulated network."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from channels import ItemSizes, Network
from channels.network import DeliveryLog
from channels.packets import KIND_NAMES
from cosim.analytics import aoi_frame, aoi_summary
from cosim.outputs import write_json, write_parquet, write_text
from cosim.progress import Progress
from cosim.scenario import Scenario, TrafficConfig, dump_scenario


def seeds(root: int) -> dict[str, np.random.SeedSequence]:
    """Independent streams per component, derived from the scenario seed."""
    ss = np.random.SeedSequence(root)
    net, task, learner, extra = ss.spawn(4)
    return {"network": net, "task": task, "learner": learner, "extra": extra}


def traffic_sizes(sc: Scenario, traffic: TrafficConfig) -> list[ItemSizes]:
    enc = sc.network.encoding
    budget = sc.network.channel.budget_bits
    values = 2 * traffic.state_dim + traffic.action_dim
    return [ItemSizes(traffic.policy_params, values, enc, budget) for _ in range(sc.n_agents)]


def build_traffic_network(sc: Scenario) -> Network:
    traffic = sc.traffic or TrafficConfig()
    sources = None
    if traffic.sources is not None:
        chosen = set(traffic.sources)
        sources = [i in chosen for i in range(sc.n_agents)]
    try:
        return Network(
            sc.network,
            traffic_sizes(sc, traffic),
            rng=np.random.default_rng(seeds(sc.seed)["network"]),
            sources=sources,
            replay_capacity=sc.aoi.replay_window,
            end_slot=sc.slots,
        )
    except ValueError as exc:
        from cosim.configload import ConfigError

        field, _, problem = str(exc).partition(": ")
        raise ConfigError(f"network.{field}", problem) from None


@dataclass
class RunResult:
    network: Network
    steps: int
    wall_s: float
    extra: dict[str, Any]


def run_traffic(sc: Scenario, *, progress: bool | None = None) -> RunResult:
    """Run a network-only scenario to the end."""
    net = build_traffic_network(sc)
    t0 = time.perf_counter()
    slots = sc.slots
    chunks = 100
    with Progress(sc.steps, f"{sc.name}", enabled=progress) as bar:
        for end in sorted({max(1, slots * c // chunks) for c in range(1, chunks + 1)}):
            net.run_slots(end)
            bar.update(end // sc.network.slots_per_step)
    return RunResult(net, sc.steps, time.perf_counter() - t0, {})


def deliveries_frame(log: DeliveryLog) -> pd.DataFrame:
    c = log.columns()
    return pd.DataFrame(
        {
            "slot": np.asarray(c["slot"], dtype=np.int64),
            "receiver": np.asarray(c["receiver"], dtype=np.int32),
            "origin": np.asarray(c["origin"], dtype=np.int32),
            "sender": np.asarray(c["sender"], dtype=np.int32),
            "kind": pd.Categorical.from_codes(
                np.asarray(c["kind"], dtype=np.int8), list(KIND_NAMES)
            ),
            "seq": np.asarray(c["seq"], dtype=np.int64),
            "fragment": np.asarray(c["fragment"], dtype=np.int32),
            "count": np.asarray(c["count"], dtype=np.int32),
            "hops": np.asarray(c["hops"], dtype=np.int32),
            "bits": np.asarray(c["bits"], dtype=np.int64),
            "new": np.asarray(c["new"], dtype=bool),
        }
    )


def network_summary(sc: Scenario, res: RunResult) -> dict[str, Any]:
    net = res.network
    aoi = aoi_summary(aoi_frame(net.aoi), res.steps)
    agent_slots = sc.slots * sc.n_agents
    return {
        "name": sc.name,
        "seed": sc.seed,
        "steps": res.steps,
        "slots": sc.slots,
        "wall_s": round(res.wall_s, 4),
        "agent_slots_per_s": agent_slots / res.wall_s if res.wall_s > 0 else None,
        "packets_sent": net.sent_packets,
        "bits_sent": net.sent_bits,
        "aoi": [
            {
                "receiver": int(r.receiver),
                "origin": int(r.origin),
                "kind": r.kind,
                "mean": float(r.mean),
                "peak_mean": float(r.peak_mean),
                "p99": float(r.p99),
                "max": float(r.max),
            }
            for r in aoi.itertuples()
        ],
        "availability": [
            {"agent": i, "fraction": f} for i, f in enumerate(net.availability(res.steps))
        ],
        **res.extra,
    }


def write_network_outputs(sc: Scenario, res: RunResult, out: Path) -> dict[str, Any]:
    """config.yaml, deliveries.parquet, aoi.parquet; summary.json last (the completion mark)."""
    out.mkdir(parents=True, exist_ok=True)
    write_text(out / "config.yaml", dump_scenario(sc))
    write_parquet(out / "deliveries.parquet", deliveries_frame(res.network.deliveries))
    write_parquet(out / "aoi.parquet", aoi_frame(res.network.aoi))
    summary = network_summary(sc, res)
    write_json(out / "summary.json", summary)
    return summary
