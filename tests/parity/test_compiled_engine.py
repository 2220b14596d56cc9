"""The compiled (numba) slot engine against the SimPy one: bit-identical logs.

``network.engine`` picks the engine of a network-only run: ``simpy`` the event kernel of
``channels.network.Network``, ``compiled`` ``channels.compiled.CompiledNetwork`` (a
``ConfigError`` naming ``network.engine`` for a scenario it cannot run), ``auto`` the
compiled one where it can run the scenario. The compiled engine covers Bernoulli (any p)
and ideal channels without outages or propagation delay, both schedules, flooding and
single-hop routing with every relay option, any topology, several slots per step, traffic
from some sources only, both encodings, with or without delivery records.

* ~40 seeded random scenarios (plain ``random.Random``: the same cases on every run, and
  a failing id can be rebuilt with ``random_scenario(seed)``) plus hand-picked edge cases:
  the AoI and delivery logs, the counters and the availability equal the SimPy engine's;
* the benchmark's 8x8 grid and the paper's 2-agent case;
* a compiled run checkpointed, cut short and resumed equals an uninterrupted one;
* ``auto`` / ``compiled`` / ``simpy`` build what they should, and the refusals are user
  errors (one line, exit 2 from the command line);
* two compiled runs of a scenario agree, another seed does not.
"""

from __future__ import annotations

import copy
import json
import math
import random
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import pandas as pd
import pytest
import yaml

from channels.config import BernoulliChannelConfig
from channels.config import topology as make_topology
from channels.models import BernoulliChannel, KernelForm, kernel_form_of
from channels.network import Network
from channels.topology import neighbours
from cosim.bench import CASES as BENCH_CASES
from cosim.configload import ConfigError
from cosim.netrun import NET_CHECKPOINT, build_traffic_network, run_traffic, traffic_sizes
from cosim.runner import run_to_dir
from cosim.scenario import Scenario, scenario_from_dict

TIMING = {"wall_s", "agent_slots_per_s", "resumed_from_step"}


def compiled_class() -> type:
    """Imported where needed, so that the rest of the file runs without the engine."""
    from channels.compiled import CompiledNetwork

    return CompiledNetwork


# ---------------------------------------------------------------------- scenarios
def _topology(r: random.Random, n: int) -> dict[str, Any]:
    kinds = ["full", "line", "ring", "star", "grid", "geometric", "edges"]
    kind = r.choice(kinds)
    if kind == "grid":
        rows = r.choice([d for d in range(1, n + 1) if n % d == 0])
        return {"kind": "grid", "n_agents": n, "rows": rows, "cols": n // rows}
    if kind == "geometric":
        radius = round(r.uniform(0.3, 0.8), 3)
        if r.random() < 0.2:  # disconnected graphs are allowed when asked for
            return {
                "kind": "geometric",
                "n_agents": n,
                "radius": 0.3,
                "placement_seed": r.randrange(1000),
                "allow_disconnected": True,
            }
        for _ in range(1000):
            topo = {
                "kind": "geometric",
                "n_agents": n,
                "radius": radius,
                "placement_seed": r.randrange(10**6),
            }
            try:
                neighbours(make_topology(**topo))
            except ValueError:
                continue
            return topo
        raise AssertionError("no connected placement found")  # pragma: no cover
    if kind == "edges":  # a random spanning tree plus a few chords
        edges = {(r.randrange(v), v) for v in range(1, n)}
        for _ in range(r.randint(0, n)):
            u, v = r.sample(range(n), 2)
            edges.add((min(u, v), max(u, v)))
        return {"kind": "edges", "n_agents": n, "edges": [list(e) for e in sorted(edges)]}
    return {"kind": kind, "n_agents": n}


def random_scenario(seed: int) -> dict[str, Any]:
    """A small network-only scenario the compiled engine supports, from ``seed`` alone.

    Budgets are chosen so that a policy takes 2-10 packets (sometimes 1) and a tuple run
    splits over several; small tuple queues and relay ages make the arrival-count ring
    wrap many times in a run. Odd seeds draw from the whole range; even seeds stay where
    the channel keeps up with the traffic (every agent a source, queues and relay ages of
    8 steps or more, several tuples a packet, p >= 0.3, flooding), so that global tuples
    complete and the availability counts are compared on more than zeros.
    """
    r = random.Random(seed)
    rich = seed % 2 == 0
    n = r.randint(2, 9)
    k = r.choice([1, 1, 2, 3])
    steps = r.randint(150, 600)
    value = r.choice(["float32", "float16"])
    vb = 32 if value == "float32" else 16
    header = r.choice([0, 16, 64, 64, 100])
    state_dim = r.choice([0, 1, 1, 1, 2, 2, 3, 4])
    action_dim = r.choice([0, 0, 1, 1, 2])
    if state_dim == action_dim == 0 and r.random() < 0.7:
        state_dim = 1  # policy-only traffic now and then, not too often
    tuple_values = 2 * state_dim + action_dim
    policy_params = r.randint(20, 300)
    if r.random() < 0.15:
        channel: dict[str, Any] = {"kind": "ideal"}
    else:
        frags = r.randint(2, 10)
        per = max(
            math.ceil(policy_params / frags),
            tuple_values * r.choice([3, 4, 6] if rich else [1, 2, 3, 4]),
            1,
        )
        bits = header + per * vb + r.randrange(vb)  # slack below one value: same fragments
        u = r.random()
        if rich:
            p = 1.0 if u < 0.1 else round(r.uniform(0.3, 0.95), 4)
        elif u < 0.12:
            p = 1.0
        elif u < 0.27:
            p = round(r.uniform(0.01, 0.05), 4)
        else:
            p = round(r.uniform(0.05, 0.95) if r.random() < 0.4 else r.uniform(0.3, 0.95), 4)
        channel = {"kind": "bernoulli", "p": p, "bits_per_slot": bits}
        side = random.Random(10_000 + seed)  # its own stream: the draws above stay as they were
        if side.random() < 0.25:
            channel = {**channel, "kind": "aloha", "full_duplex": side.random() < 0.5}
        elif side.random() < 0.2:
            channel = {
                "kind": "erasure",
                "q": round(side.uniform(0.2, 1.0), 3),
                "bits_per_slot": bits,
            }
    routing = {
        "kind": "flooding" if rich or r.random() < 0.6 else "none",
        "relay_order": r.choice(["freshest", "fifo", "newest_version", "round_robin"]),
        "relay_share": r.choice([0.0, 1.0, round(r.random(), 3), round(r.random(), 3)]),
        "prune": r.random() < 0.6,
        "relay_max_age": r.choice([1, r.randint(2, 12), *(r.randint(10, 40) for _ in "abc"), 1000]),
    }
    schedule: dict[str, Any] = {
        "tuple_order": r.choice(["newest", "fifo"]),
        "tuple_queue": r.choice([1, r.randint(2, 12), *(r.randint(10, 40) for _ in "abc")]),
    }
    if r.random() < 0.55:
        schedule.update(kind="alternate", tuples_per_batch=r.randint(1, 40))
    else:
        share = r.choice([0.0, 1.0, 0.5, *(round(r.random(), 3) for _ in "abcd")])
        schedule.update(kind="share", policy_share=share)
    traffic: dict[str, Any] = {
        "policy_params": policy_params,
        "state_dim": state_dim,
        "action_dim": action_dim,
    }
    if rich:
        routing["relay_max_age"] = r.choice([r.randint(8, 40), 1000])
        schedule["tuple_queue"] = r.randint(8, 40)
    elif r.random() < 0.35:
        size = r.choice([n - 1, r.randint(1, n - 1)])
        traffic["sources"] = sorted(r.sample(range(n), size))
    topology = _topology(r, n)
    if routing["kind"] == "none" and r.random() < 0.5:
        topology = {"kind": "full", "n_agents": n}  # single hop reaches everyone
    data: dict[str, Any] = {
        "name": f"gen{seed}",
        "seed": r.randrange(2**31),
        "steps": steps,
        "network": {
            "topology": topology,
            "channel": channel,
            "routing": routing,
            "schedule": schedule,
            "encoding": {"value": value, "header_bits": header},
            "slots_per_step": k,
            "record_deliveries": r.random() >= 0.2,
        },
        "traffic": traffic,
    }
    if r.random() < 0.3:
        data["aoi"] = {"replay_window": r.randint(1, 60)}
    return data


N_RANDOM = 40
RANDOM = {f"r{seed:02d}": random_scenario(seed) for seed in range(N_RANDOM)}


def _edge(
    network: dict[str, Any], *, steps: int = 300, seed: int = 5, **traffic: Any
) -> dict[str, Any]:
    return {
        "name": "edge",
        "seed": seed,
        "steps": steps,
        "network": {
            "topology": {"kind": "ring", "n_agents": 4},
            "channel": {"kind": "bernoulli", "p": 0.4, "bits_per_slot": 1000},
            "routing": {"kind": "flooding", "relay_max_age": 5},
            "schedule": {"kind": "alternate", "tuples_per_batch": 4, "tuple_queue": 4},
            **network,
        },
        "traffic": {"policy_params": 100, "state_dim": 3, "action_dim": 1, **traffic},
    }


# 64 + 2 * 32 bits: two float32 values a packet, so 124 parameters are 62 fragments
_MAXFRAG = {"channel": {"kind": "bernoulli", "p": 0.9, "bits_per_slot": 128}}
EDGES: dict[str, dict[str, Any]] = {
    "p0-silent": _edge({"channel": {"kind": "bernoulli", "p": 0.0, "bits_per_slot": 1000}}),
    "p1-full": _edge(
        {
            "topology": {"kind": "full", "n_agents": 5},
            "channel": {"kind": "bernoulli", "p": 1.0, "bits_per_slot": 1000},
        }
    ),
    "policy-only": _edge({}, state_dim=0, action_dim=0),
    "tuples-only": _edge({}, policy_params=0),
    "one-agent": _edge({"topology": {"kind": "full", "n_agents": 1}}),
    "no-sources": _edge({}, sources=[]),
    "one-source-line": _edge({"topology": {"kind": "line", "n_agents": 6}}, sources=[5]),
    "disconnected-edges": _edge(
        {
            "topology": {
                "kind": "edges",
                "n_agents": 6,
                "edges": [[0, 1], [1, 2], [3, 4]],
                "allow_disconnected": True,
            }
        }
    ),
    "ideal-3slots-sources": _edge(
        {
            "topology": {"kind": "star", "n_agents": 5},
            "channel": {"kind": "ideal"},
            "slots_per_step": 3,
        },
        sources=[0, 3],
    ),
    "62-fragments": _edge(
        {"topology": {"kind": "full", "n_agents": 3}, **_MAXFRAG},
        policy_params=124,
        state_dim=1,
        action_dim=0,
    ),
    "paper-sizes-grid": _edge(
        {
            "topology": {"kind": "grid", "n_agents": 9},
            "channel": {"kind": "bernoulli", "p": math.exp(-1), "bits_per_slot": 15000},
            "routing": {"kind": "flooding"},
            "schedule": {"kind": "alternate", "tuples_per_batch": 33},
        },
        policy_params=986,
        state_dim=6,
        action_dim=2,
    ),
}


def with_engine(data: dict[str, Any], engine: str, **top: Any) -> Scenario:
    data = copy.deepcopy(data)
    data["network"]["engine"] = engine
    data.update(top)
    return scenario_from_dict(data)


def fragments(sc: Scenario) -> int:
    return len(traffic_sizes(sc, sc.traffic)[0].fragment_values()) if sc.traffic else 0


# ---------------------------------------------------------------------- comparing
def assert_rows_equal(got: np.ndarray, want: np.ndarray, what: str) -> None:
    """Equal [n, w] int64 arrays; on a mismatch, name the first differing row."""
    assert got.dtype == np.int64, f"{what}: dtype {got.dtype}"
    if got.shape == want.shape and np.array_equal(got, want):
        return
    n = min(len(got), len(want))
    diff = np.flatnonzero((got[:n] != want[:n]).any(axis=1)) if n else np.zeros(0, int)
    first = int(diff[0]) if len(diff) else n
    lo = max(0, first - 2)
    raise AssertionError(
        f"{what}: shapes {got.shape} (compiled) vs {want.shape} (simpy), first difference "
        f"at row {first}\ncompiled rows {lo}..:\n{got[lo : first + 3]}\n"
        f"simpy rows {lo}..:\n{want[lo : first + 3]}"
    )


def assert_same_run(got: Any, want: Any, steps: int) -> None:
    assert_rows_equal(got.aoi.array(), want.aoi.array(), "aoi")
    assert_rows_equal(got.deliveries.array(), want.deliveries.array(), "deliveries")
    assert (got.sent_packets, got.sent_bits) == (want.sent_packets, want.sent_bits)
    assert got.availability(steps) == want.availability(steps)


def simpy_run(data: dict[str, Any], **top: Any) -> Network:
    sc = with_engine(data, "simpy", **top)
    net = build_traffic_network(sc)
    assert type(net) is Network
    net.run_slots(sc.slots)
    return net


def compiled_run(data: dict[str, Any], chunked: bool = False, **top: Any) -> Any:
    """``chunked``: through ``run_traffic`` (a hundred stops, compacting the logs in
    between), else one ``run_slots`` to the end."""
    sc = with_engine(data, "compiled", **top)
    if chunked:
        net = run_traffic(sc, progress=False).network
    else:
        net = build_traffic_network(sc)
        net.run_slots(sc.slots)
    assert isinstance(net, compiled_class())
    return net


def check_equal(data: dict[str, Any], chunked: bool, **top: Any) -> tuple[Any, Any]:
    steps = top.get("steps", data["steps"])
    want = simpy_run(data, **top)
    got = compiled_run(data, chunked, **top)
    assert_same_run(got, want, steps)
    return got, want


# ---------------------------------------------------------------------- equivalence
def test_the_generator_covers_every_knob() -> None:
    """The random cases (no engine needed) reach everything the compiled engine claims."""
    scs = [scenario_from_dict(d) for d in RANDOM.values()]  # all valid
    nets = [sc.network for sc in scs]
    assert {n.topology.kind for n in nets} == {
        "full", "line", "ring", "star", "grid", "geometric", "edges"
    }  # fmt: skip
    kinds = {n.channel.KIND for n in nets}  # type: ignore[attr-defined]
    assert kinds == {"bernoulli", "aloha", "erasure", "ideal"}
    aloha = [n.channel for n in nets if n.channel.KIND == "aloha"]  # type: ignore[attr-defined]
    assert {c.full_duplex for c in aloha} == {True, False}  # type: ignore[attr-defined]
    ps = [n.channel.p for n in nets if hasattr(n.channel, "p")]
    assert 1.0 in ps and min(ps) < 0.05
    assert {n.routing.kind for n in nets} == {"flooding", "none"}
    flood = [n.routing for n in nets if n.routing.kind == "flooding"]
    assert {r.relay_order for r in flood} == {"freshest", "fifo", "newest_version", "round_robin"}
    assert {r.prune for r in flood} == {True, False}
    assert {0.0, 1.0} <= {r.relay_share for r in flood}
    assert min(r.relay_max_age for r in flood) <= 2
    assert {n.schedule.KIND for n in nets} == {"alternate", "share"}  # type: ignore[attr-defined]
    assert {n.schedule.tuple_order for n in nets} == {"newest", "fifo"}
    assert min(n.schedule.tuple_queue for n in nets) <= 2
    assert {n.slots_per_step for n in nets} == {1, 2, 3}
    assert {n.encoding.value for n in nets} == {"float32", "float16"}
    assert {n.record_deliveries for n in nets} == {True, False}
    assert {n.topology.n_agents for n in nets} >= {2, 9}
    bern = [sc for sc in scs if sc.network.channel.KIND != "ideal"]
    frags = {fragments(sc) for sc in bern}
    assert {2, 10} <= frags and max(frags) <= 10
    assert any(sc.traffic.sources is not None for sc in scs)  # type: ignore[union-attr]
    assert any(sc.aoi.replay_window < 60 for sc in scs)
    assert all(150 <= sc.steps <= 600 for sc in scs)
    # and the edge cases are valid too, the 62-fragment one at the limit
    assert fragments(scenario_from_dict(EDGES["62-fragments"])) == 62


@pytest.mark.parametrize("name", sorted(RANDOM))
def test_random_scenarios_match_simpy(name: str) -> None:
    # every other case through run_traffic: many stops, logs compacted in between
    check_equal(RANDOM[name], chunked=int(name[1:]) % 2 == 1)


@pytest.mark.parametrize("name", sorted(EDGES))
def test_edge_cases_match_simpy(name: str) -> None:
    check_equal(EDGES[name], chunked=name.startswith("p"))


@pytest.mark.parametrize("name", ["r06", "r21"])  # 3 slots a step
def test_uneven_stops_match_one_run(name: str) -> None:
    """run_slots at irregular step boundaries, with compactions between some of them."""
    data = RANDOM[name]
    sc = with_engine(data, "compiled")
    k = sc.network.slots_per_step
    net = build_traffic_network(sc)
    r = random.Random(1)
    step = 0
    while step < sc.steps:
        step = min(sc.steps, step + r.choice([1, 1, 2, 7, 50]))
        net.run_slots(step * k)
        if r.random() < 0.3:
            net.compact_logs()
    assert_same_run(net, simpy_run(data), sc.steps)


def test_the_benchmark_grid_matches_simpy() -> None:
    make = BENCH_CASES["grid8x8-flooding-e1"][0]
    _, want = check_equal(make(300), chunked=False)
    assert len(want.deliveries) > 10_000


def test_the_paper_two_agent_case_matches_simpy() -> None:
    make = BENCH_CASES["paper-2agent-e4"][0]
    _, want = check_equal(make(20_000), chunked=True)
    assert want.sent_packets > 500


@pytest.mark.slow
def test_the_benchmark_cases_at_length_match_simpy() -> None:
    for name, steps in (("grid8x8-flooding-e1", 2000), ("full32-ideal", 400)):
        check_equal(BENCH_CASES[name][0](steps), chunked=True)
    check_equal(BENCH_CASES["paper-2agent-e4"][0](200_000), chunked=True)


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(N_RANDOM, N_RANDOM + 200))
def test_more_random_scenarios_match_simpy(seed: int) -> None:
    check_equal(random_scenario(seed), chunked=seed % 2 == 1)


# ---------------------------------------------------------------------- resume
RESUME = {
    "grid-flooding": {
        "topology": {"kind": "grid", "n_agents": 9},
        "channel": {"kind": "bernoulli", "p": 0.4, "bits_per_slot": 8000},
        "routing": {"kind": "flooding", "relay_order": "round_robin", "relay_max_age": 9},
        "schedule": {"kind": "alternate", "tuples_per_batch": 10, "tuple_queue": 7},
    },
    "share-2slots-ideal": {
        "topology": {"kind": "line", "n_agents": 4},
        "channel": {"kind": "ideal"},
        "schedule": {"kind": "share", "policy_share": 0.3},
        "slots_per_step": 2,
    },
    "erasure-line": {  # losses drawn from the network's generator inside the kernels
        "topology": {"kind": "line", "n_agents": 5},
        "channel": {"kind": "erasure", "q": 0.7, "bits_per_slot": 8000},
        "routing": {"kind": "flooding", "relay_order": "fifo"},
    },
    "aloha-grid": {  # collisions decide who hears what
        "topology": {"kind": "grid", "n_agents": 9},
        "channel": {"kind": "aloha", "p": 0.3, "bits_per_slot": 8000},
        "routing": {"kind": "flooding"},
    },
    "ring-fifo-small-p": {
        "topology": {"kind": "ring", "n_agents": 5},
        "channel": {"kind": "bernoulli", "p": 0.05, "bits_per_slot": 3000},
        "routing": {"kind": "flooding", "relay_order": "fifo", "prune": False},
        "slots_per_step": 3,
    },
}


def resume_scenario(name: str, engine: str = "compiled", every: int = 40) -> Scenario:
    return scenario_from_dict(
        {
            "name": "resume",
            "seed": 3,
            "steps": 300,
            "network": {**RESUME[name], "engine": engine},
            "traffic": {
                "policy_params": 500,
                "state_dim": 6,
                "action_dim": 2,
                "checkpoint_every": every,
            },
            "aoi": {"replay_window": 50},
        }
    )


class Crash(RuntimeError):
    pass


def crashed_run(sc: Scenario, out: Path, slot: int) -> None:
    """Run ``sc`` into ``out`` and let it die once asked to go past ``slot``."""
    cls = compiled_class()
    original = cls.run_slots

    def run_slots(self: Any, end_slot: int) -> None:
        if end_slot > slot:
            raise Crash
        original(self, end_slot)

    with pytest.MonkeyPatch.context() as m:
        m.setattr(cls, "run_slots", run_slots)
        with pytest.raises(Crash):
            run_to_dir(sc, out, progress=False)


@pytest.mark.parametrize("name", sorted(RESUME))
def test_a_resumed_compiled_run_equals_an_uninterrupted_one(name: str, tmp_path: Path) -> None:
    sc = resume_scenario(name)
    full = run_to_dir(sc, tmp_path / "full", progress=False)
    cut = tmp_path / "cut"
    crashed_run(sc, cut, 130 * sc.network.slots_per_step)
    assert (cut / NET_CHECKPOINT).is_file() and not (cut / "summary.json").exists()
    assert len(list(cut.glob("checkpoint.log-*.npz"))) == 3  # steps 40, 80, 120
    resumed = run_to_dir(sc, cut, resume=True, progress=False)
    assert resumed["resumed_from_step"] == 120
    plain = run_to_dir(resume_scenario(name, "simpy"), tmp_path / "simpy", progress=False)
    for f in ("deliveries.parquet", "aoi.parquet"):
        want = pd.read_parquet(tmp_path / "full" / f)
        pd.testing.assert_frame_equal(want, pd.read_parquet(cut / f))
        pd.testing.assert_frame_equal(want, pd.read_parquet(tmp_path / "simpy" / f))
    strip = lambda s: {k: v for k, v in s.items() if k not in TIMING}  # noqa: E731
    assert strip(json.loads((cut / "summary.json").read_text())) == strip(full)
    assert (full["engine"], plain["engine"]) == ("compiled", "simpy")
    assert strip(full) == {**strip(plain), "engine": "compiled"}
    assert not (cut / NET_CHECKPOINT).exists() and not list(cut.glob("checkpoint.log-*"))


@pytest.mark.parametrize("every", [37, 150, 299])
def test_run_traffic_resumes_from_a_left_checkpoint(every: int, tmp_path: Path) -> None:
    """run_traffic leaves its last checkpoint (only writing the outputs removes it), at the
    last multiple of ``every`` before the end; resumed from there, the arrays are those
    of the uninterrupted run."""
    sc = resume_scenario("grid-flooding", every=every)
    cut = max(range(every, sc.steps, every))
    path = tmp_path / NET_CHECKPOINT
    whole = run_traffic(sc, progress=False, checkpoint=path).network
    assert path.is_file()
    res = run_traffic(sc, progress=False, checkpoint=path, resume=True)
    assert res.extra == {"resumed_from_step": cut}
    assert isinstance(res.network, compiled_class())
    assert_same_run(res.network, whole, sc.steps)
    plain = run_traffic(resume_scenario("grid-flooding", "simpy"), progress=False).network
    assert_same_run(res.network, plain, sc.steps)


# ---------------------------------------------------------------------- selection
UNSUPPORTED: dict[str, dict[str, Any]] = {
    "erasure-ack": {"channel": {"kind": "erasure", "q": 0.6, "ack": True, "bits_per_slot": 1000}},
    "gilbert-elliott": {"channel": {"kind": "gilbert_elliott", "bits_per_slot": 1000}},
    "node-outage": {"outages": [{"node": 1, "start": 10, "end": 50}]},
    "link-outage": {"outages": [{"link": [0, 1], "start": 10, "end": 50}]},
    "ideal-outage": {"channel": {"kind": "ideal"}, "outages": [{"node": 2, "start": 0, "end": 5}]},
    "delay": {"delay_slots": 2},
    "63-fragments": _MAXFRAG,
    "huge-queue": {"schedule": {"kind": "alternate", "tuple_queue": 2**63 - 1}},
    "huge-batch": {"schedule": {"kind": "alternate", "tuples_per_batch": 2**63 - 1}},
    "huge-relay-age": {"routing": {"kind": "flooding", "relay_max_age": 2**62}},
}


def unsupported(name: str, engine: str) -> dict[str, Any]:
    extra = (
        {"policy_params": 126, "state_dim": 1, "action_dim": 0} if name == "63-fragments" else {}
    )
    data = _edge(UNSUPPORTED[name], steps=60, **extra)
    data["network"]["engine"] = engine
    return data


def test_auto_picks_the_compiled_engine_where_it_can() -> None:
    cls = compiled_class()
    for name in ("r00", "r01", "r02"):
        assert isinstance(build_traffic_network(with_engine(RANDOM[name], "auto")), cls)
    for name, data in EDGES.items():
        assert isinstance(build_traffic_network(with_engine(data, "auto")), cls), name
    # auto is the default
    assert scenario_from_dict(EDGES["p1-full"]).network.engine == "auto"
    assert isinstance(build_traffic_network(scenario_from_dict(EDGES["p1-full"])), cls)
    net = build_traffic_network(with_engine(RANDOM["r00"], "simpy"))
    assert type(net) is Network


@pytest.mark.parametrize("name", sorted(UNSUPPORTED))
def test_auto_falls_back_to_simpy(name: str) -> None:
    sc = scenario_from_dict(unsupported(name, "auto"))
    net = build_traffic_network(sc)
    assert type(net) is Network and not isinstance(net, compiled_class())
    net.run_slots(sc.slots)
    assert_same_run(net, simpy_run(unsupported(name, "simpy")), sc.steps)
    # and run_traffic (what cosim run calls) too
    assert type(run_traffic(sc, progress=False).network) is Network


@pytest.mark.parametrize("name", sorted(UNSUPPORTED))
def test_engine_compiled_refuses_what_it_cannot_run(name: str) -> None:
    # a user error, whether the scenario check or the network build finds it
    with pytest.raises(ConfigError) as err:
        build_traffic_network(scenario_from_dict(unsupported(name, "compiled")))
    assert err.value.path == "network.engine"
    assert str(err.value).startswith("network.engine: ")
    assert err.value.problem.strip()


def test_an_unknown_engine_is_a_config_error() -> None:
    with pytest.raises(ConfigError, match=r"^network\.engine: "):
        scenario_from_dict(unsupported("gilbert-elliott", "numba"))


def test_cli_run_with_an_unsupported_compiled_scenario_is_one_line_exit_2(
    tmp_path: Path,
) -> None:
    f = tmp_path / "gilbert-elliott.yaml"
    f.write_text(yaml.safe_dump(unsupported("gilbert-elliott", "auto")))
    proc = subprocess.run(
        [sys.executable, "-m", "cosim", "run", str(f), "--out", str(tmp_path / "out"),
         "--quiet", "--set", "network.engine=compiled"],
        cwd=tmp_path, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("error: network.engine: "), lines[0]
    assert "Traceback" not in proc.stderr
    assert not (tmp_path / "out" / "summary.json").exists()


# ---------------------------------------------------------------------- determinism
@pytest.mark.parametrize("name", ["r08", "paper-sizes-grid", "ideal-3slots-sources"])
def test_compiled_runs_are_deterministic(name: str) -> None:
    data = RANDOM.get(name) or EDGES[name]
    a, b = compiled_run(data), compiled_run(data)
    assert_same_run(a, b, data["steps"])


def test_another_seed_gives_other_results() -> None:
    data = EDGES["paper-sizes-grid"]  # Bernoulli at e^-1: the seed matters
    a = compiled_run(data)
    other = compiled_run(data, seed=data["seed"] + 1)
    assert a.deliveries.array().shape != other.deliveries.array().shape or not np.array_equal(
        a.deliveries.array(), other.deliveries.array()
    )


def test_a_compiled_run_is_unaffected_by_another_in_between() -> None:
    """No state shared across networks (global RNG, caches of the compiled code)."""
    first = compiled_run(RANDOM["r07"])
    compiled_run(RANDOM["r08"])
    interleaved = build_traffic_network(with_engine(RANDOM["r07"], "compiled"))
    other = build_traffic_network(with_engine(RANDOM["r09"], "compiled"))
    sc = with_engine(RANDOM["r07"], "compiled")
    half = (sc.steps // 2) * sc.network.slots_per_step
    interleaved.run_slots(half)
    other.run_slots(with_engine(RANDOM["r09"], "compiled").slots)
    interleaved.run_slots(sc.slots)
    assert_same_run(interleaved, first, sc.steps)


def test_running_past_the_end_it_was_built_for_is_refused() -> None:
    """The rings are sized for the run's length: going on past it would be unchecked."""
    sc = scenario_from_dict(RANDOM["r00"])
    net = build_traffic_network(sc)
    assert isinstance(net, compiled_class())
    net.run_slots(sc.slots)
    with pytest.raises(ValueError, match="past the end"):
        net.run_slots(sc.slots + 1)


def test_resume_on_the_other_engine_is_a_user_error(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A checkpoint of the compiled engine, resumed where auto now picks SimPy (numba gone),
    is refused with a one-line reason instead of failing on the state."""
    import channels.compiled

    sc = resume_scenario("grid-flooding", engine="auto")
    crashed_run(sc, tmp_path / "cut", 130)
    monkeypatch.setattr(channels.compiled, "numba_missing", lambda: "numba is not installed")
    with pytest.raises(ConfigError) as err:
        run_to_dir(sc, tmp_path / "cut", resume=True, progress=False)
    assert err.value.path == "--resume" and "compiled engine" in err.value.problem


def test_a_run_on_a_terminal_says_when_it_compiles_the_kernels(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """The first run on a machine pauses to compile: with a progress bar it says so first;
    without one (pipes, CI) it stays quiet."""
    import channels.compiled

    sc = scenario_from_dict(RANDOM["r00"])
    monkeypatch.setattr(channels.compiled, "kernels_cached", lambda: False)
    monkeypatch.setattr(channels.compiled, "_warm", False)
    run_traffic(sc, progress=False)
    assert "compiling" not in capsys.readouterr().err
    monkeypatch.setattr(channels.compiled, "_warm", False)
    run_traffic(sc, progress=True)
    assert "compiling the network kernels" in capsys.readouterr().err


def test_both_engines_satisfy_the_one_engine_interface() -> None:
    from channels.engine import NetworkEngine, build_network, choose_engine
    from cosim.scenario import scenario_from_dict, traffic_sizes

    data = {"steps": 50, "network": {"channel": {"kind": "bernoulli", "p": 0.3}}, "traffic": {}}
    sc = scenario_from_dict(data)
    sizes = traffic_sizes(sc, sc.traffic)
    assert choose_engine(sc.network, sizes, sc.slots, 100) == ("compiled", None)
    nets = [
        build_network(sc.network, sizes, rng=np.random.default_rng(0), engine=e, end_slot=50)
        for e in ("simpy", "compiled")
    ]
    for net, engine in zip(nets, ("simpy", "compiled"), strict=True):
        assert isinstance(net, NetworkEngine) and net.engine == engine
        net.run_slots(50)
    assert len(nets[0].deliveries) == len(nets[1].deliveries) > 0
    outage = scenario_from_dict({**data, "network": {**data["network"], "delay_slots": 2}})
    engine, reason = choose_engine(outage.network, sizes, outage.slots, 100)
    assert engine == "simpy" and reason == "delay_slots > 0"


# --------------------------------------------------------------- kernel forms


@pytest.fixture
def plugin_channels() -> Any:
    """Two Bernoulli-like plugin kinds, registered for one test only: one declares its
    kernel form again, one changes the gaps and declares none."""
    from channels.config import ChannelConfig
    from channels.models import ChannelModel

    @dataclass(frozen=True)
    class _SlowAccessConfig(BernoulliChannelConfig):
        KIND: ClassVar[str] = "test_slow_access"

    class _SlowAccess(BernoulliChannel):
        CONFIG = _SlowAccessConfig

        @classmethod
        def kernel_form(cls, cfg: Any) -> KernelForm | str:
            return KernelForm(access="bernoulli", hearing="all", p=cfg.p)

    @dataclass(frozen=True)
    class _EveryOtherConfig(BernoulliChannelConfig):
        KIND: ClassVar[str] = "test_every_other"

    class _EveryOther(BernoulliChannel):
        CONFIG = _EveryOtherConfig

        def gap(self, node: int) -> int:
            return 2

    yield
    for cfg in (_SlowAccessConfig, _EveryOtherConfig):
        del ChannelConfig.registry[cfg.KIND]
        del ChannelModel._by_config[cfg]


@pytest.mark.usefixtures("plugin_channels")
def test_a_channel_model_declares_its_kernel_form_and_is_run_by_the_compiled_engine() -> None:
    data = _edge({"channel": {"kind": "test_slow_access", "p": 0.4, "bits_per_slot": 1000}})
    assert isinstance(kernel_form_of(scenario_from_dict(data).network.channel), KernelForm)
    net = compiled_run(data)
    assert isinstance(net, compiled_class())
    plain = _edge({"channel": {"kind": "bernoulli", "p": 0.4, "bits_per_slot": 1000}})
    assert_same_run(net, simpy_run(data), scenario_from_dict(data).steps)
    assert_same_run(net, compiled_run(plain), scenario_from_dict(data).steps)


@pytest.mark.usefixtures("plugin_channels")
def test_a_model_that_declares_no_form_does_not_inherit_one() -> None:
    data = _edge({"channel": {"kind": "test_every_other", "bits_per_slot": 1000}})
    why = kernel_form_of(scenario_from_dict(data).network.channel)
    assert why == "channel kind 'test_every_other' has no compiled form (the SimPy engine runs it)"
    data["network"]["engine"] = "auto"
    assert type(build_traffic_network(scenario_from_dict(data))) is Network
    data["network"]["engine"] = "compiled"
    with pytest.raises(ConfigError, match=r"^network\.engine: .*test_every_other"):
        build_traffic_network(scenario_from_dict(data))
