"""Network-only runs: the ``traffic`` stand-in feeding the simulated network."""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from channels.engine import NetworkEngine, build_network, choose_engine
from cosim import checkpoints, rundir
from cosim.analytics import aoi_frame, aoi_summary
from cosim.checkpoints import (
    LogParts,
    damaged,
    load_log_parts,
    npz_bytes,
    read_npz,
    save_log_part,
)
from cosim.configload import ConfigError, section_errors
from cosim.driver import drive
from cosim.logfiles import spool_logs, write_logs
from cosim.outputs import write_json, write_text
from cosim.progress import Progress
from cosim.rundir import RunDir
from cosim.scenario import (
    Scenario,
    TrafficConfig,
    dump_scenario,
    same_scenario,
    traffic_sizes,
)


def seeds(root: int) -> dict[str, np.random.SeedSequence]:
    """Independent streams per component, derived from the scenario seed."""
    ss = np.random.SeedSequence(root)
    net, task, learner, extra = ss.spawn(4)
    return {"network": net, "task": task, "learner": learner, "extra": extra}


def build_traffic_network(sc: Scenario, start_slot: int = 0) -> NetworkEngine:
    """The scenario's network fed by its traffic; ``start_slot`` > 0 when resuming."""
    traffic = sc.traffic or TrafficConfig()
    sources = None
    if traffic.sources is not None:
        chosen = set(traffic.sources)
        sources = [i in chosen for i in range(sc.n_agents)]
    with section_errors("network", all_values=True):
        return build_network(
            sc.network,
            traffic_sizes(sc, traffic),
            rng=np.random.default_rng(seeds(sc.seed)["network"]),
            engine=_engine(sc, traffic),
            start_slot=start_slot,
            sources=sources,
            replay_capacity=sc.aoi.replay_window,
            end_slot=sc.slots,
        )


def _engine(sc: Scenario, traffic: TrafficConfig) -> str:
    """``network.engine`` resolved (``channels.engine.choose_engine``); asking for the
    compiled engine where it cannot run is a one-line error."""
    engine, reason = choose_engine(
        sc.network, traffic_sizes(sc, traffic), sc.slots, sc.aoi.replay_window
    )
    if sc.network.engine == "compiled" and reason is not None:
        raise ConfigError("network.engine", f"the compiled engine cannot run {reason}")
    return engine


@dataclass
class RunResult:
    network: NetworkEngine
    steps: int
    wall_s: float
    extra: dict[str, Any]


NET_CHECKPOINT = rundir.NETWORK_CHECKPOINT


def save_traffic_checkpoint(
    net: NetworkEngine, sc: Scenario, path: Path, steps: int, wall: float, parts: LogParts
) -> None:
    """The network after ``steps`` steps, atomically: a new log part, then the state."""
    state, arrays = save_log_part(net, path, parts)
    meta = {
        "config": dump_scenario(sc),
        "steps_done": steps,
        "wall_s": wall,
        "log_parts": parts.files,
        "network": state,
    }
    checkpoints.write(path, npz_bytes(__meta__=np.array(json.dumps(meta)), **arrays))


def load_traffic_checkpoint(sc: Scenario, path: Path) -> tuple[NetworkEngine, int, float, LogParts]:
    """Rebuild the network saved in ``path`` (or in its previous generation when the newest
    is damaged): (network, steps done, wall seconds so far, the log parts to continue)."""
    checkpoints.check_resumable(path, "traffic.checkpoint_every")
    return checkpoints.load_newest(path, lambda p: _load_traffic_generation(sc, p))


def _load_traffic_generation(
    sc: Scenario, path: Path
) -> tuple[NetworkEngine, int, float, LogParts]:
    arrays = read_npz(path)
    try:
        meta = json.loads(str(arrays.pop("__meta__")))
    except Exception as exc:  # not a checkpoint of ours
        raise damaged(path, exc) from None
    if not same_scenario(meta["config"], sc):
        raise ConfigError("--resume", f"the scenario differs from the one checkpointed in {path}")
    state = meta["network"]
    parts, logs = load_log_parts(path, meta["log_parts"], state["log_rows"])
    arrays.update(logs)
    steps = int(meta["steps_done"])
    net = build_traffic_network(sc, start_slot=steps * sc.network.slots_per_step)
    saved = state.get("engine", "simpy")
    if saved != net.engine:  # auto resolved otherwise than when the run started
        raise ConfigError(
            "--resume",
            f"the checkpoint in {path.parent} was written by the {saved} engine, this run "
            f"would use the {net.engine} engine (set network.engine: {saved})",
        )
    net.load_state_dict(state, arrays)
    return net, steps, float(meta["wall_s"]), parts


def _notice(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def _stops(steps: int, done: int, every: int) -> list[int]:
    """Step counts to run to: a hundred progress updates plus the checkpoints."""
    marks = {max(1, steps * c // 100) for c in range(1, 101)}
    if every:
        marks.update(range(every, steps, every))
    return sorted(m for m in marks if m > done)


class TrafficStretches:
    """A network-only run for :func:`cosim.driver.drive`: the network advanced to the next
    progress mark or checkpoint step at a time; every stop is a boundary."""

    def __init__(
        self, sc: Scenario, net: NetworkEngine, done: int, wall_before: float, parts: LogParts
    ) -> None:
        self.sc, self.net, self.steps_done = sc, net, done
        self.every = (sc.traffic or TrafficConfig()).checkpoint_every
        self.wall_before, self.parts = wall_before, parts
        self.t0 = time.perf_counter()

    def stops(self, steps: int) -> list[int]:
        return _stops(steps, self.steps_done, self.every)

    def advance(self, step: int) -> None:
        self.net.run_slots(step * self.sc.network.slots_per_step)
        self.net.compact_logs()
        self.steps_done = step

    def at_boundary(self) -> bool:
        return True

    def checkpoint_due(self, step: int, steps: int) -> bool:
        return bool(self.every) and step % self.every == 0 and step < steps

    def wall(self) -> float:
        return self.wall_before + time.perf_counter() - self.t0

    def save_checkpoint(self, path: Path) -> None:
        save_traffic_checkpoint(self.net, self.sc, path, self.steps_done, self.wall(), self.parts)

    def bar_text(self) -> str:
        return ""

    def finish(self) -> None:
        return None


def run_traffic(
    sc: Scenario,
    *,
    progress: bool | None = None,
    checkpoint: Path | None = None,
    resume: bool = False,
) -> RunResult:
    """Run a network-only scenario to the end, checkpointing into ``checkpoint`` every
    ``traffic.checkpoint_every`` steps; ``resume`` continues from that file."""
    if resume:
        assert checkpoint is not None
        net, done, wall_before, parts = load_traffic_checkpoint(sc, checkpoint)
    else:
        net, done, wall_before, parts = build_traffic_network(sc), 0, 0.0, LogParts([])
    if checkpoint is not None:  # a run directory: long logs spool there, not in memory
        spool_logs(net, checkpoint.parent)
    if net.engine == "compiled":  # load the kernels before the clock starts
        from channels.compiled import warm_up

        warm_up(_notice if Progress.shows(progress) else None)
    run = TrafficStretches(sc, net, done, wall_before, parts)
    due = checkpoint if run.every else None
    drive(run, sc.steps, sc.name, progress=progress, checkpoint=due, stop_path=checkpoint)
    extra = {"resumed_from_step": done} if resume else {}
    return RunResult(net, sc.steps, run.wall(), extra)


def network_summary(
    sc: Scenario, res: RunResult, aoi: pd.DataFrame | None = None
) -> dict[str, Any]:
    """What ``summary.json`` holds; ``aoi``: the AoI summary if already computed (by
    :func:`cosim.logfiles.write_logs`)."""
    net = res.network
    if aoi is None:
        aoi = aoi_summary(aoi_frame(net.aoi), res.steps)
    agent_slots = sc.slots * sc.n_agents
    return {
        "name": sc.name,
        "seed": sc.seed,
        "steps": res.steps,
        "slots": sc.slots,
        "engine": net.engine,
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


def write_run_outputs(
    sc: Scenario,
    res: RunResult,
    out: Path,
    more: Callable[[RunDir], None] | None = None,
) -> dict[str, Any]:
    """The one output writer of every run: config.yaml, deliveries.parquet, aoi.parquet,
    then what ``more`` writes (a learning run's epochs and learners), summary.json last
    (the completion mark).

    The checkpoint the run kept is removed afterwards: the outputs replace it.
    """
    out.mkdir(parents=True, exist_ok=True)
    files = RunDir(out)
    write_text(files.config, dump_scenario(sc))
    aoi = write_logs(res.network, out, res.steps)
    if more is not None:
        more(files)
    summary = network_summary(sc, res, aoi)
    write_json(files.summary, summary)
    checkpoints.tidy_finished(out)
    return summary
