"""What a run will need, estimated from its scenario before anything is allocated.

A scenario can ask for more than the machine has (a million agents on a full topology, a
propagation delay of a billion slots, a delivery log of a long dense run). Rather than
fail minutes later with an allocation error, a run is refused up front, in one line that
names the key to change, when its estimated memory or disk exceeds a limit
(``--max-memory``, ``--max-disk``). ``cosim validate`` prints the estimates.

The figures are estimates of the big items only, each named after the scenario key that
sizes it, and err on the high side (the delivery log assumes two packets per channel
access, what an 8x8 flooding grid measures; a two-agent Bernoulli link sends about one).
Each formula counts what the code allocates: the engines' per-node state, the tuple store,
the replay memories, the learners' networks (with targets and Adam moments) and the logs
kept in memory until the run writes them.
"""

from __future__ import annotations

import itertools
import os
import shutil
from dataclasses import dataclass
from pathlib import Path

from cosim.configload import ConfigError, section_errors
from cosim.scenario import Scenario

__all__ = [
    "Need",
    "check_limits",
    "default_max_disk",
    "default_max_memory",
    "disk_needs",
    "format_bytes",
    "memory_needs",
    "parse_size",
]

DELIVERY_ROW_BYTES = 88
"""A delivery record in memory (11 int64 columns, once compacted)."""
AOI_ROW_BYTES = 40
"""An AoI log row in memory (5 int64 columns)."""
DISK_BYTES_PER_ROW = 16
"""A log row in a zstd parquet file (measured 4-40 bytes; long runs compress best)."""
PACKETS_PER_ACCESS = 2.0
"""Packets one channel access sends, on the high side (measured 1-2)."""
AOI_ROWS_PER_DELIVERY = 0.75
"""AoI rows per delivery record (measured 0.3-0.75)."""
PYTHON_NODE_BYTES_PER_PEER = 128
"""The SimPy engine's per-node lists and dicts indexed by peer (sizes, copies, marks)."""
MANY = 1000
"""Above this many agents the number of agents, not the run's length, is what to change."""
BASE_BYTES = 400 << 20
"""The interpreter, numpy, torch and the kernels, before the run allocates anything."""


@dataclass(frozen=True)
class Need:
    """One big item of a run: the scenario key that sizes it, what it is, its bytes."""

    key: str
    what: str
    nbytes: int


def _mean_degree(sc: Scenario) -> float:
    t = sc.network.topology
    n = t.n_agents
    if n < 2:
        return 0.0
    if sc.network.channel.KIND == "ideal":
        return float(n - 1)  # the ideal channel is a central bus
    return t.mean_degree()


def _access_rate(sc: Scenario) -> float:
    """Channel accesses per node per slot (1 for channels that let every node send)."""
    p = getattr(sc.network.channel, "p", None)
    return float(p) if isinstance(p, float | int) and 0 < p <= 1 else 1.0


def receptions_per_step(sc: Scenario) -> float:
    """Estimated packet receptions per step over the whole network."""
    n = sc.network.topology.n_agents
    k = sc.network.slots_per_step
    return n * k * _access_rate(sc) * PACKETS_PER_ACCESS * _mean_degree(sc)


def _log_rows(sc: Scenario) -> tuple[float, float]:
    """(delivery rows, AoI rows) the run will log."""
    rec = receptions_per_step(sc) * sc.steps
    deliveries = rec if sc.network.record_deliveries else 0.0
    return deliveries, rec * AOI_ROWS_PER_DELIVERY


def _engine_need(sc: Scenario) -> Need:
    from channels.compiled import _pow2, _queue_runs, _state_bytes
    from channels.network import horizon_steps

    net = sc.network
    n = net.topology.n_agents
    horizon = horizon_steps(net, sc.slots)
    dense = _state_bytes(
        n, _pow2(horizon + 2), _pow2(_queue_runs(net, sc.slots)), _pow2(2 * horizon + 68)
    )
    sparse = PYTHON_NODE_BYTES_PER_PEER * n * n + 4096 * n
    network_only = sc.learner is None
    if net.engine == "compiled" or (net.engine == "auto" and network_only and dense < 1 << 30):
        return Need("network.topology.n_agents", "the compiled engine's dense state", dense)
    return Need("network.topology.n_agents", "the network's per-node state", sparse)


def _learning_needs(sc: Scenario) -> list[Need]:
    """The tuple store, the replay memories and the learners' networks."""
    from channels.network import tuple_store_rows
    from cosim.tasks import build_task

    with section_errors("task"):
        spec = build_task(sc.task).spec
    n = spec.n_agents
    # with many agents the global state, hence the replay rows and the critics, grow with
    # the number of agents: that is the key to change, not the sizes of one agent's part
    many = "network.topology.n_agents" if n > 8 else None
    obs, act = sum(spec.obs_dims), sum(spec.act_dims)
    needs = [
        Need(
            "network.delay_slots",
            "the tuple store (the network's horizon of steps)",
            4 * tuple_store_rows(sc.network, sc.slots) * (2 * obs + act + n),
        )
    ]
    cap = getattr(sc.learner, "replay_capacity", 0)
    if cap:
        # one shared pool of distinct rows (learners/replay.py): a global tuple in every
        # agent's replay is stored once. The agents' windows are offset by their delays:
        # 1.0 capacity of distinct rows on the split study's D = 8 grid (20,004 for 8 x
        # 20,000 entries), 1.25 with the pool's growth; two allow for far-apart windows.
        # Each ring entry adds its slot and its own reward.
        pooled = min(n, 2) * cap * 4 * (2 * obs + act + n)
        needs.append(
            Need(
                many or "learner.replay_capacity",
                "the replay memories",
                pooled + 12 * n * cap,
            )
        )
    critic = getattr(sc.learner, "critic", None)
    actor = getattr(sc.learner, "actor", None)
    if critic is not None and actor is not None:
        c_params = _mlp_params(obs + act, tuple(critic.hidden), 1)
        entity = getattr(actor, "kind", "mlp") == "entity"
        a_params = sum(
            actor.entity_params(a) if entity else _mlp_params(o, tuple(actor.hidden), a)
            for o, a in zip(spec.obs_dims, spec.act_dims, strict=True)
        )
        # per agent: critic and target with two Adam moments; every agent's actor (its own
        # with moments, the others' copies), and the joint target actor
        per_agent = 4 * c_params + 4 * a_params + 2 * a_params
        batch = getattr(sc.learner, "batch_size", 128)
        activations = 12 * batch * (obs + act + sum(critic.hidden)) * n
        needs.append(
            Need(
                many or "learner.critic.hidden",
                "the learners' networks and their activations",
                4 * (n * per_agent + activations),
            )
        )
        if entity:
            # the actor towers a step evaluates (learners/actor_critic.py _plan_towers):
            # 3DPG its own, its copies and the target joint actor; MADDPG its own and the
            # target joint actor; DDPG its own and its target. Each holds its tokens in
            # about 14 buffers of the width at the forward pass's peak (measured at D = 8).
            towers = {"3dpg": 2 * n * n, "maddpg": n + n * n}.get(sc.learner.KIND, 2 * n)
            tokens = 1 + sum(c for _, c in actor.set_pairs)
            needs.append(
                Need(
                    many or "learner.actor.width",
                    "the entity actors' activations",
                    4 * towers * batch * tokens * 14 * actor.width,
                )
            )
    return needs


def _mlp_params(inputs: int, hidden: tuple[int, ...], outputs: int) -> int:
    sizes = (inputs, *hidden, outputs)
    return sum(a * b + b for a, b in itertools.pairwise(sizes))


def memory_needs(sc: Scenario) -> list[Need]:
    """The big items a run holds in memory at its peak, largest first."""
    from channels.logs import SPOOL_ROWS

    deliveries, aoi = _log_rows(sc)
    # past SPOOL_ROWS rows a log spools to the run directory; writing the outputs reads it
    # back a spool file's worth at a time (about twice that as frames)
    held = min(deliveries, SPOOL_ROWS) * DELIVERY_ROW_BYTES + min(aoi, SPOOL_ROWS) * AOI_ROW_BYTES
    needs = [
        _engine_need(sc),
        Need(
            "network.topology.n_agents" if sc.network.topology.n_agents > MANY else "steps",
            "the logs in memory (the rest spools to disk)",
            int(2 * held),
        ),
    ]
    if sc.learner is not None and sc.task is not None:
        needs += _learning_needs(sc)
    return sorted(needs, key=lambda need: -need.nbytes)


def disk_needs(sc: Scenario) -> list[Need]:
    """What a run's outputs will take on disk (the log files dominate)."""
    from channels.logs import SPOOL_ROWS

    deliveries, aoi = _log_rows(sc)
    key = "network.record_deliveries" if sc.network.record_deliveries else "steps"
    spool = max(0.0, deliveries - SPOOL_ROWS) * DELIVERY_ROW_BYTES
    spool += max(0.0, aoi - SPOOL_ROWS) * AOI_ROW_BYTES
    return [
        Need(key, "deliveries.parquet", int(deliveries * DISK_BYTES_PER_ROW)),
        Need("steps", "aoi.parquet", int(aoi * DISK_BYTES_PER_ROW)),
        Need(key, "the logs' spool files (until the outputs are written)", int(spool)),
    ]


def total(needs: list[Need]) -> int:
    return sum(need.nbytes for need in needs)


def default_max_memory() -> int:
    """80 % of the machine's physical memory."""
    try:
        phys = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        phys = 16 << 30
    return int(0.8 * phys)


def default_max_disk(out: Path) -> int:
    """90 % of the free space of the filesystem that will hold ``out``."""
    probe = out.resolve()
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    return int(0.9 * shutil.disk_usage(probe).free)


_UNITS = {"": 1, "b": 1, "k": 1 << 10, "m": 1 << 20, "g": 1 << 30, "t": 1 << 40}


def parse_size(text: str, flag: str) -> int:
    """``"8G"``, ``"500M"``, ``"1.5T"``, ``"123456"`` (bytes); a one-line error otherwise."""
    s = text.strip().lower().removesuffix("ib").removesuffix("b")
    unit = s[-1:] if s[-1:] in _UNITS and s[-1:] != "" and not s[-1:].isdigit() else ""
    number = s[: len(s) - len(unit)]
    try:
        value = float(number) * _UNITS[unit]
    except ValueError:
        raise ConfigError(flag, f"must be a size like 8G, 500M or 123456, got {text!r}") from None
    if not value > 0 or value == float("inf"):
        raise ConfigError(flag, f"must be a positive size, got {text!r}")
    return int(value)


def format_bytes(n: float) -> str:
    if n >= 1 << 60:
        return f"{n / (1 << 50):.2g} PiB"
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if abs(n) < 1024 or unit == "PiB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    raise AssertionError("unreachable")


def check_limits(sc: Scenario, max_memory: int, max_disk: int, runs: int = 1) -> None:
    """Refuse, naming the key of the biggest item, a run whose estimates exceed a limit.

    ``runs``: how many such runs share the limits (a sweep's parallel workers for memory)."""
    mem = memory_needs(sc)
    need = BASE_BYTES + total(mem)
    if need * runs > max_memory:
        top = mem[0]
        per = f" per run, {runs} at once" if runs > 1 else ""
        raise ConfigError(
            top.key,
            f"the run would need about {format_bytes(need)} of memory{per} ({top.what}: "
            f"{format_bytes(top.nbytes)}), above --max-memory {format_bytes(max_memory)}; "
            f"lower {top.key} or raise --max-memory",
        )
    disk = disk_needs(sc)
    if total(disk) > max_disk:
        top = max(disk, key=lambda d: d.nbytes)
        hint = "set network.record_deliveries: false, " if sc.network.record_deliveries else ""
        raise ConfigError(
            top.key,
            f"the outputs would take about {format_bytes(total(disk))} on disk ({top.what}: "
            f"{format_bytes(top.nbytes)}), above --max-disk {format_bytes(max_disk)}; "
            f"{hint}lower steps or raise --max-disk",
        )


def check_sweep_limits(
    runs: list[tuple[str, Scenario]], workers: int, max_memory: int, max_disk: int
) -> None:
    """Refuse a sweep whose biggest run does not fit its share of the memory (``workers``
    runs at once), or whose runs' outputs together exceed the disk limit."""
    if not runs:
        return
    at_once = min(workers, len(runs))
    run_id, sc = max(runs, key=lambda r: total(memory_needs(r[1])))
    try:
        check_limits(sc, max_memory, max_disk=1 << 62, runs=at_once)
    except ConfigError as exc:
        raise ConfigError(exc.path, f"{exc.problem} (sweep run {run_id})") from None
    disk = sum(total(disk_needs(sc)) for _, sc in runs)
    if disk > max_disk:
        raise ConfigError(
            "steps",
            f"the sweep's {len(runs)} runs would write about {format_bytes(disk)}, above "
            f"--max-disk {format_bytes(max_disk)}; lower steps, set "
            "network.record_deliveries: false, or raise --max-disk",
        )


def summary_lines(sc: Scenario, max_memory: int, max_disk: int) -> list[str]:
    """The estimates as YAML comment lines (what ``cosim validate`` appends)."""
    mem, disk = memory_needs(sc), disk_needs(sc)
    lines = [
        f"# estimated peak memory: {format_bytes(BASE_BYTES + total(mem))} "
        f"(limit {format_bytes(max_memory)}, --max-memory)"
    ]
    lines += [f"#   {format_bytes(m.nbytes):>10}  {m.what} ({m.key})" for m in mem]
    lines.append(
        f"# estimated outputs on disk: {format_bytes(total(disk))} "
        f"(limit {format_bytes(max_disk)}, --max-disk)"
    )
    lines += [f"#   {format_bytes(d.nbytes):>10}  {d.what} ({d.key})" for d in disk]
    return lines
