"""Speed benchmarks: figures printed as JSON lines, never asserted in unit tests."""

from __future__ import annotations

import functools
import math
import os
import time
from pathlib import Path
from typing import Any

import numpy as np
import simpy

from cosim.netrun import build_traffic_network
from cosim.scenario import scenario_from_dict


def _case(name: str, topology: dict[str, Any], channel: dict[str, Any], routing: str) -> Any:
    """A network-only benchmark scenario with the paper's schedule and message sizes."""

    def make(steps: int) -> dict[str, Any]:
        return {
            "name": name,
            "steps": steps,
            "network": {
                "topology": topology,
                "channel": channel,
                "routing": {"kind": routing},
                "schedule": {"kind": "alternate", "tuples_per_batch": 33},
            },
            "traffic": {"policy_params": 986, "state_dim": 6, "action_dim": 2},
        }

    return make


_BERN = {"kind": "bernoulli", "bits_per_slot": 15000}
_paper_2agent = _case(
    "paper-2agent-e4", {"kind": "full", "n_agents": 2}, {**_BERN, "p": math.exp(-4)}, "flooding"
)
_grid64 = _case(
    "grid8x8-flooding-e1",
    {"kind": "grid", "n_agents": 64, "rows": 8, "cols": 8},
    {**_BERN, "p": math.exp(-1)},
    "flooding",
)
# many agents that all hear each other every step: D^2 receptions per step
_full32_ideal = _case("full32-ideal", {"kind": "full", "n_agents": 32}, {"kind": "ideal"}, "none")


# case: (scenario builder, steps, target agent-slots/s or None)
CASES: dict[str, tuple[Any, int, float | None]] = {
    "paper-2agent-e4": (_paper_2agent, 1_000_000, 5.0e6),
    "grid8x8-flooding-e1": (_grid64, 2_000, 0.5e6),
    "full32-ideal": (_full32_ideal, 400, None),
}


def per_slot_events_rate(n_agents: int, p: float, slots: int, seed: int = 0) -> float:
    """Agent-slots/s of the textbook SimPy design, measured here as a same-run baseline:
    one process per agent that wakes every slot and draws its Bernoulli access, and does
    nothing else. Any engine that spends an event per agent per slot costs at least this."""
    env = simpy.Environment()
    rng = np.random.default_rng(seed)
    accesses = [0]

    def agent():  # type: ignore[no-untyped-def]
        draw = rng.random
        while True:
            yield env.timeout(1)
            if draw() < p:
                accesses[0] += 1

    for _ in range(n_agents):
        env.process(agent())
    t0 = time.perf_counter()
    env.run(until=slots)
    return n_agents * slots / (time.perf_counter() - t0)


def time_case(data: dict[str, Any], repeats: int = 3, engine: str = "auto") -> dict[str, Any]:
    """Best of ``repeats`` runs of the scenario on ``engine`` (the kernels are loaded or
    compiled before timing)."""
    data = {**data, "network": {**data["network"], "engine": engine}}
    sc = scenario_from_dict(data)
    best = math.inf
    for _ in range(repeats):
        net = build_traffic_network(sc)
        if getattr(net, "engine", "simpy") == "compiled":
            from channels.compiled import warm_up

            warm_up()
        t0 = time.perf_counter()
        net.run_slots(sc.slots)
        best = min(best, time.perf_counter() - t0)
    agent_slots = sc.slots * sc.n_agents
    return {
        "case": sc.name,
        "engine": getattr(net, "engine", "simpy"),
        "agents": sc.n_agents,
        "slots": sc.slots,
        "wall_s": round(best, 4),
        "agent_slots_per_s": round(agent_slots / best),
        "packets": net.sent_packets,
        "receptions": len(net.deliveries),
        "receptions_per_s": round(len(net.deliveries) / best),
    }


def bench_network(quick: bool = False) -> list[dict[str, Any]]:
    """One line per case, with the issue's target beside the measured figure and two
    baselines measured in the same run: the SimPy engine on the same scenario, and the
    textbook per-slot SimPy design doing no work at all."""
    lines = []
    for make, steps, target in CASES.values():
        n = steps // 10 if quick else steps
        line = time_case(make(n), repeats=1 if quick else 3)
        line["target_agent_slots_per_s"] = target
        line["ratio_to_target"] = (
            round(line["agent_slots_per_s"] / target, 3) if target is not None else None
        )
        if line["engine"] != "simpy":
            simpy_line = time_case(make(n), repeats=1, engine="simpy")
            if (simpy_line["packets"], simpy_line["receptions"]) != (
                line["packets"],
                line["receptions"],
            ):
                raise RuntimeError(f"{line['case']}: the engines disagree")
            base = simpy_line["agent_slots_per_s"]
            line["simpy_engine_agent_slots_per_s"] = base
            line["ratio_to_simpy_engine"] = round(line["agent_slots_per_s"] / base, 2)
        channel = make(n)["network"]["channel"]
        base_slots = max(1000, min(n, 400_000 // line["agents"]) // (10 if quick else 1))
        base = per_slot_events_rate(line["agents"], channel.get("p", 1.0), base_slots)
        line["per_slot_events_agent_slots_per_s"] = round(base)
        line["ratio_to_per_slot_events"] = round(line["agent_slots_per_s"] / base, 2)
        lines.append(line)
    return lines


def bench_train(
    steps: int = 200, agents: int = 2, threads: int | None = None, activation: str = "gelu"
) -> dict[str, Any]:
    from learners.bench import train_bench

    return train_bench(steps=steps, n_agents=agents, threads=threads, critic_activation=activation)


# case: (scenario builder, steps) of the long-run memory benchmark
MEMORY_CASES: dict[str, tuple[Any, int]] = {
    "paper-2agent-e4": (_paper_2agent, 1_000_000),
    "grid8x8-flooding-e1": (_grid64, 100_000),
}


def _rss_bytes() -> int:
    """Resident set size of this process now (Linux ``/proc``; 0 elsewhere)."""
    try:
        with open("/proc/self/statm") as fh:
            return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError):
        return 0


def memory_profile(data: dict[str, Any], stretches: int = 20) -> dict[str, Any]:
    """Run a network-only scenario in ``stretches`` as ``cosim run`` does (compacting the
    logs between them, spooling them to disk past ``channels.logs.SPOOL_ROWS`` rows) and
    record the RSS after each. Meant to run in a fresh process (see :func:`bench_memory`)."""
    import tempfile

    from cosim.logfiles import spool_logs

    sc = scenario_from_dict(data)
    net = build_traffic_network(sc)
    if getattr(net, "engine", "simpy") == "compiled":
        from channels.compiled import warm_up

        warm_up()
    spool = tempfile.TemporaryDirectory(prefix="cosim-bench-")
    spool_logs(net, Path(spool.name))  # as cosim run does into its run directory
    k = sc.network.slots_per_step
    marks = [max(1, sc.steps * (i + 1) // stretches) for i in range(stretches)]
    rss, rows = [], []
    for step in marks:
        net.run_slots(step * k)
        net.compact_logs()
        rss.append(_rss_bytes())
        rows.append((len(net.deliveries), len(net.aoi)))
    spooled = net.deliveries.spooled or net.aoi.spooled
    spool.cleanup()
    warm = stretches // 10  # after the first tenth: kernels, buffers, the first blocks
    grown = max(rss[warm:]) - rss[warm]
    logged = sum(rows[-1]) - sum(rows[warm])
    half = (warm + stretches) // 2
    first, second = max(rss[warm:half]), max(rss[half:])
    return {
        "case": sc.name,
        "engine": getattr(net, "engine", "simpy"),
        "steps": sc.steps,
        "record_deliveries": sc.network.record_deliveries,
        "delivery_rows": rows[-1][0],
        "aoi_rows": rows[-1][1],
        "rss_mib_after_warmup": round(rss[warm] / 2**20, 1),
        "rss_mib_end": round(rss[-1] / 2**20, 1),
        "rss_mib_peak_after_warmup": round(max(rss[warm:]) / 2**20, 1),
        "rss_growth_mib": round(grown / 2**20, 1),
        "growth_bytes_per_logged_row": round(grown / logged, 1) if logged else None,
        "rss_mib_peak_first_half": round(first / 2**20, 1),
        "rss_mib_peak_second_half": round(second / 2**20, 1),
        "spooled": spooled,
        # flat: the second half of the run needs no more than the first (a run's memory
        # does not grow with its length; spooling bounds what the logs hold in memory)
        "flat": second - first <= 0.05 * rss[warm],
    }


def bench_memory(quick: bool = False) -> list[dict[str, Any]]:
    """Peak-RSS lines of long network-only runs, with the delivery log on and off, each in
    a fresh process (so one case's memory does not carry into the next)."""
    import concurrent.futures as cf
    import multiprocessing as mp

    lines = []
    for make, steps in MEMORY_CASES.values():
        for record in (True, False):
            data = make(steps // 20 if quick else steps)
            data["network"]["record_deliveries"] = record
            with cf.ProcessPoolExecutor(1, mp_context=mp.get_context("spawn")) as ex:
                lines.append(ex.submit(memory_profile, data).result())
    return lines


def _grid_shape(n: int) -> tuple[int, int]:
    """The squarest rows x cols grid of ``n`` agents (1 x 2 for two)."""
    rows = max(r for r in range(1, math.isqrt(n) + 1) if n % r == 0)
    return rows, n // rows


def step_scenario(
    n_agents: int, learner: dict[str, Any], steps: int, slots_per_step: int = 1
) -> dict[str, Any]:
    """A learning run of ``n_agents`` on a grid with flooding at lambda = e^-1: the spread
    task with as many landmarks, observing the landmarks and the others; ``slots_per_step``
    channel slots per environment step (the multi-hop study gives D = 8 eight)."""
    rows, cols = _grid_shape(n_agents)
    return {
        "name": f"step-grid{rows}x{cols}",
        "seed": 0,
        "steps": steps,
        "network": {
            "topology": {"kind": "grid", "n_agents": n_agents, "rows": rows, "cols": cols},
            "channel": {"kind": "bernoulli", "p": math.exp(-1), "bits_per_slot": 15000},
            "routing": {"kind": "flooding"},
            "slots_per_step": slots_per_step,
        },
        "task": {
            "kind": "spread",
            "n_agents": n_agents,
            "n_landmarks": n_agents,
            "coordination": False,
            "observation": ["landmarks", "others"],
        },
        "learner": learner,
        "train": {"eval_every": 0, "eval_episodes": 1},
    }


@functools.cache
def _train_figures(
    n_agents: int, obs_dim: int, steps: int, threads: int | None, activation: str
) -> dict[str, Any]:
    """The training step's figures at one size, measured once per process (the slots per
    step do not change it)."""
    from learners.bench import train_bench

    return train_bench(
        steps=steps,
        warmup=10,
        n_agents=n_agents,
        obs_dim=obs_dim,
        baseline=False,
        threads=threads,
        critic_activation=activation,
    )


def bench_step(
    n_agents: int,
    steps: int = 500,
    train_steps: int = 60,
    threads: int | None = 1,
    activation: str = "gelu",
    slots_per_step: int = 1,
) -> dict[str, Any]:
    """What a learning step costs besides training, against the training itself.

    Runs of :func:`step_scenario`: with 3DPG that never reaches its ``learning_starts``
    the whole step is the non-training work (its actors acting, the task, the SimPy network
    with flooding, the lockstep; ``random_ms_per_step``: the same with the ``random``
    learner). The training step is :func:`learners.bench.train_bench` at the same sizes
    (the paper's networks) with ``threads`` torch threads (1: what a run in a sweep has;
    None: as set). ``nontrain_share``: non-training ms over non-training plus training ms."""
    from cosim.lockstep import Lockstep
    from learners.bench import bf16_hardware, cpu_model

    def ms_per_step(learner: dict[str, Any]) -> tuple[float, Any]:
        sc = scenario_from_dict(step_scenario(n_agents, learner, steps, slots_per_step))
        ls = Lockstep(sc)
        t0 = time.perf_counter()
        ls.run(progress=False)
        wall = time.perf_counter() - t0
        ready = getattr(ls.learners, "ready", None)  # actor-critic kinds: replay warm
        if ready is not None and any(ready()):
            raise RuntimeError("the non-training run reached learning_starts and trained")
        return wall / steps * 1e3, ls.learners

    never = max(20000, steps + 1)  # a replay that never fills up to learning_starts
    idle = {"kind": "3dpg", "replay_capacity": never, "learning_starts": never}
    nontrain, learners = ms_per_step(idle)
    rand, _ = ms_per_step({"kind": "random"})
    replay = learners.replay
    obs_dim = 2 * n_agents + 2 * (n_agents - 1)
    train = _train_figures(n_agents, obs_dim, train_steps, threads, activation)
    train_ms = float(train["ms_per_step"])
    rows, cols = _grid_shape(n_agents)
    return {
        "case": (
            f"grid {rows}x{cols}, flooding, bernoulli e^-1, {slots_per_step} slot(s) per step, "
            f"spread obs={obs_dim}"
        ),
        "agents": n_agents,
        "slots_per_step": slots_per_step,
        "steps": steps,
        "nontrain_ms_per_step": nontrain,
        "random_ms_per_step": rand,
        "train_ms_per_step": train_ms,
        "nontrain_share": nontrain / (nontrain + train_ms),
        # the idle run's replays: rows the agents' rings hold, and the distinct ones the
        # shared pool stores (a global tuple reaches most agents: D rows, one stored)
        "replay_rows_held": int(sum(replay.size)),
        "replay_rows_pooled": int(replay.pooled),
        "threads": train["threads"],
        "heap": train["heap"],
        "cpu": cpu_model(),
        "bf16_hardware": bf16_hardware(),
    }
