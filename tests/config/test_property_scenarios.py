"""Property: any network-only scenario either validates and runs, or is one ConfigError line.

Scenarios are drawn from the schema (``network`` + ``traffic`` + a few ``steps``, 2-5 agents),
then often damaged in one place: a value of the wrong type or out of bounds, an unknown key,
a key removed. Whatever comes out, ``scenario_from_dict`` either accepts it and the run that
``cosim run`` does (``run_to_dir``) finishes and writes ``summary.json``, or it raises a
``ConfigError`` whose message is one line ``<field>: <problem>``.
"""

from __future__ import annotations

import dataclasses
import math
import re
import tempfile
from pathlib import Path
from typing import Any

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cosim import resources
from cosim.configload import ConfigError
from cosim.runner import run_to_dir
from cosim.scenario import scenario_from_dict

_FIELD = re.compile(r"[A-Za-z_][\w.\[\]]*")
_UNKNOWN = "bogus_key"

prob = st.floats(0.0, 1.0, allow_nan=False)
small = st.integers(1, 40)


@st.composite
def topologies(draw: st.DrawFn) -> dict[str, Any]:
    n = draw(st.integers(2, 5))
    kind = draw(st.sampled_from(["full", "line", "ring", "star", "grid", "geometric", "edges"]))
    out: dict[str, Any] = {"kind": kind, "n_agents": n}
    if kind == "grid":
        out["n_agents"] = 4
        if draw(st.booleans()):
            out.update(rows=draw(st.sampled_from([1, 2, 4])))
            out["cols"] = 4 // out["rows"]
    elif kind == "geometric":
        out.update(
            radius=draw(st.floats(0.2, 1.5)),
            placement_seed=draw(st.integers(0, 1000)),
            allow_disconnected=True,
        )
    elif kind == "edges":
        pairs = st.tuples(st.integers(0, n - 1), st.integers(0, n - 1)).filter(
            lambda e: e[0] != e[1]
        )
        out.update(
            edges=[list(e) for e in draw(st.lists(pairs, max_size=6))], allow_disconnected=True
        )
    return out


bits = st.sampled_from([15000, 4000, 1000, 500, 200])
channels = st.one_of(
    st.just({"kind": "ideal"}),
    st.fixed_dictionaries({"kind": st.just("bernoulli"), "p": prob, "bits_per_slot": bits}),
    st.fixed_dictionaries(
        {"kind": st.just("erasure"), "q": prob, "bits_per_slot": bits},
        optional={"ack": st.booleans(), "max_retries": st.integers(0, 3)},
    ),
    st.fixed_dictionaries(
        {"kind": st.just("aloha"), "p": prob, "bits_per_slot": bits},
        optional={"full_duplex": st.booleans()},
    ),
    st.fixed_dictionaries(
        {"kind": st.just("gilbert_elliott"), "bits_per_slot": bits},
        optional={"p_good_to_bad": prob, "p_bad_to_good": prob, "loss_bad": prob},
    ),
)
routings = st.fixed_dictionaries(
    {},
    optional={
        "kind": st.sampled_from(["flooding", "none"]),
        "relay_order": st.sampled_from(["freshest", "fifo", "newest_version", "round_robin"]),
        "relay_share": prob,
        "prune": st.booleans(),
        "relay_max_age": small,
    },
)
schedules = st.one_of(
    st.fixed_dictionaries(
        {"kind": st.just("alternate")},
        optional={"tuples_per_batch": small, "tuple_queue": small},
    ),
    st.fixed_dictionaries(
        {"kind": st.just("share")},
        optional={"policy_share": prob, "tuple_order": st.sampled_from(["newest", "fifo"])},
    ),
)
outages = st.fixed_dictionaries(
    {"node": st.integers(0, 1), "start": st.integers(0, 20), "end": st.integers(21, 60)}
)
networks = st.fixed_dictionaries(
    {"topology": topologies(), "channel": channels},
    optional={
        "routing": routings,
        "schedule": schedules,
        "encoding": st.fixed_dictionaries(
            {},
            optional={
                "value": st.sampled_from(["float32", "float16"]),
                "header_bits": st.integers(0, 128),
            },
        ),
        "slots_per_step": st.integers(1, 3),
        "delay_slots": st.integers(0, 4),
        "outages": st.lists(outages, max_size=2),
        "record_deliveries": st.booleans(),
        "engine": st.sampled_from(["auto", "simpy", "compiled"]),
    },
)
traffics = st.fixed_dictionaries(
    {},
    optional={
        "policy_params": st.integers(0, 1200),
        "state_dim": st.integers(0, 8),
        "action_dim": st.integers(0, 3),
        "sources": st.lists(st.integers(0, 1), max_size=2, unique=True),
        "checkpoint_every": st.integers(0, 10),
    },
)
valid_scenarios = st.fixed_dictionaries(
    {"steps": st.integers(1, 30), "network": networks, "traffic": traffics},
    optional={
        "name": st.text("abcxyz-_", min_size=1, max_size=8),
        "seed": st.integers(0, 2**31),
        "aoi": st.fixed_dictionaries({"replay_window": st.integers(1, 50)}),
    },
)

junk = st.one_of(
    st.sampled_from(["x", "", "1e999", "e^x", [], [1, "a"], {}, {"a": 1}, None, True, 1.5]),
    st.sampled_from([-1, 0, 2**63, -(2**70), 10**30, math.nan, math.inf, -math.inf]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(-(2**70), 2**70),
    st.text(max_size=5),
)


def _nodes(data: Any, path: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    """Paths to every value below ``data`` (mapping keys and list indices)."""
    out = [path] if path else []
    if isinstance(data, dict):
        for k, v in data.items():
            out += _nodes(v, (*path, k))
    elif isinstance(data, list):
        for k, v in enumerate(data):
            out += _nodes(v, (*path, k))
    return out


@st.composite
def scenarios(draw: st.DrawFn) -> dict[str, Any]:
    """A schema-drawn scenario, left alone or damaged in one place."""
    data = draw(valid_scenarios)
    how = draw(st.sampled_from(["keep", "keep", "replace", "replace", "unknown", "remove"]))
    if how == "keep":
        return data
    path = draw(st.sampled_from(_nodes(data)))
    parent: Any = data
    for key in path[:-1]:
        parent = parent[key]
    if how == "replace":
        parent[path[-1]] = draw(junk)
    elif how == "unknown":
        target = parent[path[-1]]
        (target if isinstance(target, dict) else data)[_UNKNOWN] = draw(junk)
    elif isinstance(parent, dict):
        del parent[path[-1]]
    else:
        parent.pop(path[-1])
    return data


@settings(
    max_examples=50,
    deadline=None,
    derandomize=True,  # the same examples on every run: CI never meets a new one by chance
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
@given(scenarios())
def test_scenario_validates_and_runs_or_is_one_config_error_line(data: dict[str, Any]) -> None:
    try:
        sc = scenario_from_dict(data)
        # what cosim run checks next: a junk number may make a valid run of 10^12 steps
        # or agents, which the resource limits refuse in the same one line
        resources.check_limits(sc, max_memory=4 << 30, max_disk=1 << 30)
    except ConfigError as exc:
        text = str(exc)
        assert "\n" not in text and "\r" not in text, text
        field, sep, problem = text.partition(": ")
        assert sep and problem.strip(), text
        assert _FIELD.fullmatch(field), text
        return
    sc = dataclasses.replace(sc, steps=min(sc.steps, 60))  # a few steps of any valid run
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run"
        summary = run_to_dir(sc, out, progress=False)
        assert (out / "summary.json").is_file()
        assert summary["steps"] == sc.steps
