"""A scenario: one YAML file validated into typed configs.

A scenario has a ``network`` and either a ``traffic`` section (network-only what-if
studies: a stand-in that produces a fresh policy vector and one tuple per agent every
step) or a ``task`` plus a ``learner`` (the co-simulation trains). The learner and task
configs are imported only when a scenario has them, so the network-only path never
imports torch.
"""

from __future__ import annotations

import copy
import dataclasses
import importlib
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from channels.config import NetworkConfig
from cosim.configload import (
    ConfigError,
    apply_override,
    build,
    load_yaml,
    parse_override,
    section_errors,
    to_dict,
)


@dataclass(frozen=True)
class TrafficConfig:
    """Network-only stand-in for learners: what each agent produces every step."""

    policy_params: int = field(
        default=986,
        metadata={"doc": "values per policy vector (0: no policies, tuples only)", "ge": 0},
    )
    state_dim: int = field(
        default=6,
        metadata={
            "doc": "local state size (tuple = 2*state + action; state and action 0: no "
            "tuples, policies only; all three 0 is an error)",
            "ge": 0,
        },
    )
    action_dim: int = field(default=2, metadata={"doc": "local action size", "ge": 0})
    sources: tuple[int, ...] | None = field(
        default=None, metadata={"doc": "agents that produce traffic (default: all)"}
    )
    checkpoint_every: int = field(
        default=0,
        metadata={"doc": "write a resumable checkpoint every K steps (0: never)", "ge": 0},
    )


@dataclass(frozen=True)
class AoiConfig:
    """Age-of-Information bookkeeping."""

    replay_window: int = field(
        default=20000,
        metadata={"doc": "replay capacity behind Delta^i(n) (oldest sample age)", "ge": 1},
    )


@dataclass(frozen=True)
class TrainConfig:
    """How a learning run is driven and evaluated (learner scenarios only)."""

    eval_every: int = field(
        default=50, metadata={"doc": "evaluate every K epochs (0: never)", "ge": 0}
    )
    eval_episodes: int = field(
        default=5, metadata={"doc": "noise-free episodes per evaluation", "ge": 1}
    )
    threads: int = field(
        default=1,
        metadata={
            "doc": "torch intra-op threads; the results depend on it in the last bits, so the "
            "default 1 gives a single run the same numbers as a sweep's (one process per core)",
            "ge": 1,
        },
    )
    checkpoint_every: int = field(
        default=0,
        metadata={"doc": "write a resumable checkpoint every K epochs (0: never)", "ge": 0},
    )


@dataclass(frozen=True)
class Scenario:
    """The whole run: one file, one seed."""

    name: str = field(default="scenario", metadata={"doc": "label used in reports"})
    seed: int = field(default=0, metadata={"doc": "root seed: same seed, same results", "ge": 0})
    steps: int = field(default=37500, metadata={"doc": "environment steps", "ge": 1})
    network: NetworkConfig = field(default_factory=NetworkConfig, metadata={"doc": "the network"})
    traffic: TrafficConfig | None = field(default=None, metadata={"doc": "network-only stand-in"})
    task: Any = field(default=None, metadata={"doc": "the Markov game (with learner)"})
    learner: Any = field(default=None, metadata={"doc": "the learners (with task)"})
    train: TrainConfig = field(
        default_factory=TrainConfig, metadata={"doc": "learning-run options"}
    )
    aoi: AoiConfig = field(default_factory=AoiConfig, metadata={"doc": "AoI bookkeeping"})
    sweep: Any = field(
        default=None, metadata={"doc": "grid over dotted keys and seeds (cosim sweep)"}
    )
    plugins: tuple[str, ...] = field(
        default=(),
        metadata={
            "doc": "Python modules imported before the rest is validated: they register "
            "extra task, learner or channel kinds (searched in the working directory first)"
        },
    )

    @property
    def learning(self) -> bool:
        return self.learner is not None

    @property
    def n_agents(self) -> int:
        return self.network.topology.n_agents

    @property
    def slots(self) -> int:
        return self.steps * self.network.slots_per_step


SECTIONS = {f.name for f in dataclasses.fields(Scenario)}


def _build_task(data: Any) -> Any:
    from cosim.tasks import TaskConfig

    return build(TaskConfig, data, "task")


def _build_learner(data: Any) -> Any:
    from learners.config import LearnerConfig  # holds every built-in kind (no torch)

    return build(LearnerConfig, data, "learner")


def _build_sweep(data: Any) -> Any:
    from cosim.sweepconfig import SweepConfig

    return build(SweepConfig, data, "sweep")


def import_plugins(names: Any, field: str = "plugins") -> None:
    """Import each plugin module (by name, the working directory searched first);
    ``field`` names them in errors."""
    if names is None:
        return
    if not isinstance(names, list | tuple) or not all(isinstance(n, str) for n in names):
        raise ConfigError(field, f"expected a list of module names, got {names!r}")
    here = os.getcwd()
    if here not in sys.path:  # kept there: a plugin may import its helpers later on
        sys.path.insert(0, here)
    for k, name in enumerate(names):
        try:
            importlib.import_module(name)
        except Exception as exc:  # the plugin's own error, reported as the user's
            raise ConfigError(
                f"{field}[{k}]", f"cannot import {name!r}: {type(exc).__name__}: {exc}"
            ) from None


def scenario_from_dict(data: Any) -> Scenario:
    """Validate raw scenario data; raise ``ConfigError`` naming the dotted field."""
    if not isinstance(data, dict):
        raise ConfigError("<root>", f"a scenario must be a mapping, got {type(data).__name__}")
    unknown = sorted(set(data) - SECTIONS, key=str)  # YAML keys need not be strings
    if unknown:
        raise ConfigError(str(unknown[0]), f"unknown key (known: {', '.join(sorted(SECTIONS))})")
    import_plugins(data.get("plugins"))
    plain = {k: v for k, v in data.items() if k not in ("task", "learner", "sweep")}
    base = build(Scenario, plain)
    task = _build_task(data["task"]) if data.get("task") is not None else None
    learner = _build_learner(data["learner"]) if data.get("learner") is not None else None
    sweep = _build_sweep(data["sweep"]) if data.get("sweep") is not None else None
    if (task is None) != (learner is None):
        missing = "learner" if learner is None else "task"
        raise ConfigError(
            missing,
            "is required when the scenario has a "
            + ("task" if missing == "learner" else "learner"),
        )
    traffic = base.traffic
    if learner is not None and traffic is not None:
        raise ConfigError(
            "traffic", "give either traffic (network only) or task + learner, not both"
        )
    if learner is None and traffic is None:
        traffic = TrafficConfig()
    if (
        traffic is not None
        and traffic.policy_params == traffic.state_dim == traffic.action_dim == 0
    ):
        raise ConfigError(
            "traffic.policy_params",
            "0 with state_dim and action_dim 0 leaves nothing to send "
            "(a silent network is sources: [])",
        )
    n = base.network.topology.n_agents
    if traffic is not None and traffic.sources is not None:
        for k, s in enumerate(traffic.sources):
            if not 0 <= s < n:
                raise ConfigError(
                    f"traffic.sources[{k}]", f"agent {s} does not exist (agents are 0..{n - 1})"
                )
    _check_network(base.network, traffic)
    _check_implemented(base.network, task, learner)
    _check_scripted(task, learner)
    _check_entity_actor(task, learner)
    _check_engine(base, traffic)
    if task is not None:
        task_n = getattr(task, "n_agents", None)
        if task_n is not None and task_n != n:
            raise ConfigError(
                "network.topology.n_agents",
                f"is {n} but task.n_agents is {task_n}; they must agree",
            )
    return dataclasses.replace(base, traffic=traffic, task=task, learner=learner, sweep=sweep)


def _check_network(net: NetworkConfig, traffic: TrafficConfig | None) -> None:
    """Checks that need the whole network: connectivity, grid shape, packet sizes."""
    from channels.config import GeometricTopology
    from channels.encoding import ItemSizes, check_sizes
    from channels.topology import MAX_PAIRS, check, pairs_to_test

    topo = net.topology
    if isinstance(topo, GeometricTopology) and pairs_to_test(topo) > MAX_PAIRS:
        raise ConfigError(
            "network.topology.n_agents",
            f"a geometric topology of {topo.n_agents} agents within radius {topo.radius} "
            f"tests about {pairs_to_test(topo):.2g} point pairs (at most {MAX_PAIRS:.0e}); "
            "lower n_agents or radius",
        )
    with section_errors("network.topology", all_values=True):
        check(topo)
    if traffic is not None:
        values = 2 * traffic.state_dim + traffic.action_dim
        with section_errors("network", all_values=True):
            check_sizes(
                ItemSizes(traffic.policy_params, values, net.encoding, net.channel.budget_bits)
            )


def _check_engine(base: Scenario, traffic: TrafficConfig | None) -> None:
    """``network.engine: compiled`` only where the compiled engine can run the scenario."""
    if base.network.engine != "compiled":
        return
    if traffic is None:
        raise ConfigError(
            "network.engine",
            "the compiled engine runs network-only scenarios (a traffic section); "
            "learning runs use the simpy engine",
        )
    from channels.engine import choose_engine

    _, reason = choose_engine(
        base.network, traffic_sizes(base, traffic), base.slots, base.aoi.replay_window
    )
    if reason is not None:
        raise ConfigError("network.engine", f"the compiled engine cannot run {reason}")


def _check_entity_actor(task: Any, learner: Any) -> None:
    """An entity actor's sets of points lie inside the spread task's local state (other
    tasks: the learner checks the sizes when it is built)."""
    from cosim.tasks.spread import SpreadConfig

    actor = getattr(learner, "actor", None)
    if getattr(actor, "kind", "mlp") != "entity" or not isinstance(task, SpreadConfig):
        return
    end = max(o + 2 * c for o, c in actor.set_pairs)
    if end > task.obs_dim():
        raise ConfigError(
            "learner.actor.sets",
            f"the last set ends at column {end}, beyond task.observation's "
            f"{task.obs_dim()} numbers",
        )


def _check_scripted(task: Any, learner: Any) -> None:
    """A scripted landmark policy must read the landmarks (and a matching policy the other
    agents) where the task puts them."""
    if learner is None:  # a network-only scenario: no learner module to load
        return
    from cosim.tasks.spread import SpreadConfig
    from learners.config import LANDMARK_POLICIES, MATCHING_POLICIES, ScriptedConfig

    if not (isinstance(learner, ScriptedConfig) and learner.policy in LANDMARK_POLICIES):
        return
    if not isinstance(task, SpreadConfig):
        return  # another task: the learner's own size check is all we can do
    col = task.column_of("landmarks")
    if col is None:
        raise ConfigError(
            "learner.policy",
            f"{learner.policy} reads the landmarks from the local state, but "
            f"task.observation {list(task.observation)} has no 'landmarks'",
        )
    if learner.landmark_offset != col:
        raise ConfigError(
            "learner.landmark_offset",
            f"task.observation puts the landmarks at column {col}, got {learner.landmark_offset}",
        )
    if learner.n_landmarks != task.n_landmarks:
        raise ConfigError(
            "learner.n_landmarks",
            f"the task has {task.n_landmarks} landmarks, got {learner.n_landmarks}",
        )
    if learner.policy not in MATCHING_POLICIES:
        return
    if task.n_agents < 2:
        raise ConfigError("learner.policy", f"{learner.policy} needs task.n_agents >= 2")
    others = task.column_of("others")
    if others is None:
        raise ConfigError(
            "learner.policy",
            f"{learner.policy} reads the other agents from the local state, but "
            f"task.observation {list(task.observation)} has no 'others'",
        )
    if learner.others_offset != others:
        raise ConfigError(
            "learner.others_offset",
            f"task.observation puts the other agents at column {others}, got "
            f"{learner.others_offset}",
        )


def _check_implemented(net: NetworkConfig, task: Any, learner: Any) -> None:
    """Every kind named has something that builds it (a plugin may define only a config)."""
    from channels.models import model_for

    with section_errors("network", all_values=True):  # "channel.kind: ..."
        model_for(net.channel)
    from channels.config import AlternateScheduleConfig, ShareScheduleConfig

    if not isinstance(net.schedule, AlternateScheduleConfig | ShareScheduleConfig):
        raise ConfigError(
            "network.schedule.kind",
            f"{net.schedule.KIND!r} has no implementation in the nodes (they run the "
            "alternate and share schedules; a plugin schedule must subclass one of them)",
        )
    if task is not None:
        from cosim.tasks import TaskConfig

        if type(task).build is TaskConfig.build:
            raise ConfigError("task.kind", f"{type(task).__name__} does not define build()")
    if learner is not None:
        from learners.config import has_implementation

        if not has_implementation(learner):
            raise ConfigError(
                "learner.kind",
                f"no learner is registered for {type(learner).__name__} "
                "(define a Learners subclass with CONFIG set to it)",
            )


def read_yaml(path: str | Path) -> dict[str, Any]:
    p = Path(path)
    if not p.exists():
        raise ConfigError(str(p), "file not found")
    if p.is_dir():
        raise ConfigError(str(p), "is a directory, expected a scenario YAML file")
    try:
        text = p.read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(
            str(p), f"is not UTF-8 text (byte {exc.start} is 0x{exc.object[exc.start]:02x})"
        ) from None
    except OSError as exc:
        raise ConfigError(str(p), f"cannot be read: {exc.strerror or exc}") from None
    try:
        data = load_yaml(text)
    except RecursionError:
        raise ConfigError(str(p), "not valid YAML: nested too deeply") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" (line {mark.line + 1})" if mark is not None else ""
        problem = " ".join(str(getattr(exc, "problem", None) or exc).split())
        raise ConfigError(str(p), f"not valid YAML{where}: {problem}") from None
    if data is None:
        raise ConfigError(str(p), "the file is empty")
    if not isinstance(data, dict):
        raise ConfigError(str(p), "a scenario must be a mapping of sections")
    return data


def with_overrides(data: dict[str, Any], overrides: list[str]) -> dict[str, Any]:
    out = copy.deepcopy(data)
    for text in overrides:
        parts, value = parse_override(text)
        apply_override(out, parts, value)
    return out


def load_scenario(path: str | Path, overrides: list[str] | None = None) -> Scenario:
    """Read, override (``a.b=v``) and validate a scenario file."""
    return scenario_from_dict(with_overrides(read_yaml(path), overrides or []))


def scenario_to_dict(sc: Scenario) -> dict[str, Any]:
    out = to_dict(sc)
    for key in ("traffic", "task", "learner", "sweep"):
        if out.get(key) is None:
            out.pop(key, None)
    if not out.get("plugins"):  # absent rather than empty: older configs compare equal
        out.pop("plugins", None)
    return out


def dump_scenario(sc: Scenario) -> str:
    return yaml.safe_dump(scenario_to_dict(sc), sort_keys=False, default_flow_style=None)


def upgrade_stored(data: dict[str, Any]) -> dict[str, Any]:
    """A resolved scenario as an older version stored it (``config.yaml``, a checkpoint), in
    today's form, so that finished runs and checkpoints of before still match.

    Topologies used to carry every kind's fields (``rows``, ``radius``, ``edges`` ... on a
    ring too); now each kind has only its own, and the others are dropped.
    """
    from channels.config import TopologyConfig

    out = copy.deepcopy(data)
    topo = (out.get("network") or {}).get("topology")
    if isinstance(topo, dict):
        cls = TopologyConfig.registry.get(topo.get("kind", TopologyConfig.DEFAULT_KIND))
        if cls is not None:
            own = {f.name for f in dataclasses.fields(cls)} | {"kind"}
            for key in [k for k in topo if k not in own]:
                del topo[key]
    return out


NOT_OF_THE_RUN = ("sweep",)
"""Top-level sections that say which runs a sweep makes, not what one run computes: a run
made with ``cosim run`` from a sweep file keeps them in its ``config.yaml``."""


def same_scenario(stored: str | dict[str, Any], sc: Scenario) -> bool:
    """Whether a stored resolved scenario (YAML text or data, any version) is ``sc``, both
    read in today's form (fields added since a run was written take their defaults).

    The sections of ``NOT_OF_THE_RUN`` are not compared, so a run made with ``cosim run``
    from a sweep file is the same run as the sweep's own run of that config and seed (a
    sweep adopts it instead of rerunning)."""
    data = yaml.safe_load(stored) if isinstance(stored, str) else stored
    if not isinstance(data, dict):
        return False
    try:  # in today's form: a field added since, with its default, is no difference
        then = yaml.safe_load(dump_scenario(scenario_from_dict(upgrade_stored(data))))
    except ConfigError:
        return False
    now = yaml.safe_load(dump_scenario(sc))
    for key in NOT_OF_THE_RUN:
        then.pop(key, None)
        now.pop(key, None)
    return bool(then == now)


def traffic_sizes(sc: Scenario, traffic: TrafficConfig) -> list[Any]:
    """The message sizes (``channels.ItemSizes``) of every agent of a network-only run."""
    from channels.encoding import ItemSizes

    enc = sc.network.encoding
    budget = sc.network.channel.budget_bits
    values = 2 * traffic.state_dim + traffic.action_dim
    return [ItemSizes(traffic.policy_params, values, enc, budget) for _ in range(sc.n_agents)]
