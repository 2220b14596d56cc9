"""Typed network configuration: topology, channel model, routing, schedule, encoding.

Frozen dataclasses of the project's config kit (:mod:`channels.fields`): each field's
metadata holds a one-line ``doc`` and its bounds or choices, checked on construction and
again, with dotted paths, by the scenario loader in ``cosim``; cross-field rules live in
``_check`` and raise :class:`~channels.fields.FieldError` naming the field.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import ClassVar

from channels.fields import ConfigBase, FieldError, meta, register


@dataclass(frozen=True)
class TopologyConfig(ConfigBase):
    """Who hears whom: an undirected graph over agents 0..n_agents-1; ``kind`` picks the
    subclass, which holds the graph rule and its own fields.

    A new graph family is one subclass with a ``KIND`` and :meth:`edge_pairs`.
    """

    KIND: ClassVar[str] = ""
    DEFAULT_KIND: ClassVar[str] = "full"
    CONNECTED_BY_RULE: ClassVar[bool] = False
    """Connected by construction: validating it needs no graph (cheap for any n)."""
    registry: ClassVar[dict[str, type[TopologyConfig]]] = {}

    n_agents: int = field(default=2, metadata=meta("number of agents D", ge=1))
    allow_disconnected: bool = field(
        default=False, metadata=meta("accept a graph in which some agents cannot reach others")
    )

    def __init_subclass__(cls, **kwargs: object) -> None:
        super().__init_subclass__(**kwargs)
        kind = cls.__dict__.get("KIND")  # a subclass without its own KIND is not a kind
        if kind:
            register(TopologyConfig.registry, kind, cls)

    @property
    def kind(self) -> str:
        return self.KIND

    def edge_pairs(self) -> set[tuple[int, int]]:
        """Undirected edges ``(u, v)`` with u < v."""
        raise NotImplementedError(f"{type(self).__name__} has no graph rule")

    def pairs_to_test(self) -> int:
        """About how many node pairs building the graph touches (its links, by default)."""
        return 2 * self.n_agents

    def mean_degree(self) -> float:
        """Links per agent, for the resource estimate (rule kinds answer without a graph)."""
        n = self.n_agents
        return 2.0 * len(self.edge_pairs()) / n if n > 1 else 0.0


def _tree_degree(n: int) -> float:
    """Mean degree of a tree on n nodes (a line, a star): n - 1 links, each counted twice."""
    return 2.0 * (n - 1) / n if n > 1 else 0.0


def topology(kind: str = TopologyConfig.DEFAULT_KIND, **fields: object) -> TopologyConfig:
    """The topology config of ``kind`` (e.g. ``topology("ring", n_agents=6)``)."""
    cls = TopologyConfig.registry.get(kind)
    if cls is None:
        raise FieldError("kind", f"unknown topology {kind!r}")
    return cls(**fields)  # type: ignore[arg-type]


@dataclass(frozen=True)
class FullTopology(TopologyConfig):
    """Everyone hears everyone (the paper's two agents)."""

    KIND: ClassVar[str] = "full"
    CONNECTED_BY_RULE: ClassVar[bool] = True

    def edge_pairs(self) -> set[tuple[int, int]]:
        n = self.n_agents
        return {(u, v) for u in range(n) for v in range(u + 1, n)}

    def pairs_to_test(self) -> int:
        return self.n_agents * (self.n_agents - 1) // 2

    def mean_degree(self) -> float:
        return float(self.n_agents - 1)


@dataclass(frozen=True)
class LineTopology(TopologyConfig):
    """A path 0 - 1 - ... - (D-1)."""

    KIND: ClassVar[str] = "line"
    CONNECTED_BY_RULE: ClassVar[bool] = True

    def edge_pairs(self) -> set[tuple[int, int]]:
        return {(u, u + 1) for u in range(self.n_agents - 1)}

    def mean_degree(self) -> float:
        return _tree_degree(self.n_agents)


@dataclass(frozen=True)
class RingTopology(TopologyConfig):
    """A line closed into a cycle."""

    KIND: ClassVar[str] = "ring"
    CONNECTED_BY_RULE: ClassVar[bool] = True

    def edge_pairs(self) -> set[tuple[int, int]]:
        n = self.n_agents
        edges = {(u, u + 1) for u in range(n - 1)}
        if n > 2:
            edges.add((0, n - 1))
        return edges

    def mean_degree(self) -> float:
        n = self.n_agents
        return 0.0 if n < 2 else 2.0 if n > 2 else 1.0


@dataclass(frozen=True)
class StarTopology(TopologyConfig):
    """Agent 0 at the centre, linked to every other agent."""

    KIND: ClassVar[str] = "star"
    CONNECTED_BY_RULE: ClassVar[bool] = True

    def edge_pairs(self) -> set[tuple[int, int]]:
        return {(0, v) for v in range(1, self.n_agents)}

    def mean_degree(self) -> float:
        return _tree_degree(self.n_agents)


@dataclass(frozen=True)
class GridTopology(TopologyConfig):
    """A rows x cols lattice, agent r * cols + c at row r, column c (4-neighbourhood)."""

    KIND: ClassVar[str] = "grid"
    CONNECTED_BY_RULE: ClassVar[bool] = True
    rows: int | None = field(default=None, metadata=meta("grid rows (default: square)"))
    cols: int | None = field(default=None, metadata=meta("grid columns"))

    def _check(self) -> None:
        rows, cols = self.rows, self.cols
        if rows is not None and rows < 1:
            raise FieldError("rows", "must be >= 1")
        if cols is not None and cols < 1:
            raise FieldError("cols", "must be >= 1")
        if rows is not None and cols is not None and rows * cols != self.n_agents:
            raise FieldError("rows", f"rows*cols = {rows * cols} != n_agents = {self.n_agents}")
        self.shape()  # the agents must fill the grid

    def shape(self) -> tuple[int, int]:
        """(rows, cols): as given, or completed from n_agents, or the square."""
        n, rows, cols = self.n_agents, self.rows, self.cols
        if rows is not None and cols is not None:
            return rows, cols
        if rows is not None:
            if n % rows:
                raise FieldError("rows", f"{n} agents do not fill {rows} rows")
            return rows, n // rows
        if cols is not None:
            if n % cols:
                raise FieldError("cols", f"{n} agents do not fill {cols} columns")
            return n // cols, cols
        side = math.isqrt(n)
        if side * side != n:
            raise FieldError("rows", f"{n} agents are not a square grid; give rows and cols")
        return side, side

    def edge_pairs(self) -> set[tuple[int, int]]:
        rows, cols = self.shape()
        edges: set[tuple[int, int]] = set()
        for r in range(rows):
            for c in range(cols):
                u = r * cols + c
                if c + 1 < cols:
                    edges.add((u, u + 1))
                if r + 1 < rows:
                    edges.add((u, u + cols))
        return edges

    def mean_degree(self) -> float:
        rows, cols = self.shape()
        return 2.0 * (rows * (cols - 1) + cols * (rows - 1)) / self.n_agents


@dataclass(frozen=True)
class GeometricTopology(TopologyConfig):
    """Agents placed uniformly at random in the unit square, linked within ``radius``."""

    KIND: ClassVar[str] = "geometric"
    radius: float = field(default=0.35, metadata=meta("link radius in the unit square", gt=0.0))
    placement_seed: int = field(default=0, metadata=meta("seed of the random node placement", ge=0))

    def edge_pairs(self) -> set[tuple[int, int]]:
        import numpy as np

        from channels.geometry import pairs_within

        rng = np.random.default_rng(self.placement_seed)
        return pairs_within(rng.random((self.n_agents, 2)), self.radius)

    def pairs_to_test(self) -> int:  # pairs in the same or adjacent cells of side radius
        n = self.n_agents
        return int(n * n * min(1.0, 4.5 * self.radius * self.radius)) // 2

    def mean_degree(self) -> float:  # expected neighbours within radius (edge effects aside)
        n = self.n_agents
        return min(float(n - 1), (n - 1) * 3.1416 * self.radius * self.radius) if n > 1 else 0.0


@dataclass(frozen=True)
class EdgesTopology(TopologyConfig):
    """An explicit list of undirected edges."""

    KIND: ClassVar[str] = "edges"
    edges: tuple[tuple[int, int], ...] = field(
        default=(), metadata=meta("undirected edges [[u, v], ...]")
    )

    def _check(self) -> None:
        for k, (u, v) in enumerate(self.edges):
            for end in (u, v):
                if not 0 <= end < self.n_agents:
                    raise FieldError(
                        f"edges[{k}]",
                        f"node {end} does not exist (agents are 0..{self.n_agents - 1})",
                    )
            if u == v:
                raise FieldError(f"edges[{k}]", f"self-loop on node {u}")

    def edge_pairs(self) -> set[tuple[int, int]]:
        return {(min(u, v), max(u, v)) for u, v in self.edges}

    def pairs_to_test(self) -> int:
        return len(self.edges)

    def mean_degree(self) -> float:
        return 2.0 * len(self.edges) / self.n_agents if self.n_agents > 1 else 0.0


@dataclass(frozen=True)
class ChannelConfig(ConfigBase):
    """Base of the channel models; ``kind`` picks the subclass."""

    KIND: ClassVar[str] = ""
    DEFAULT_KIND: ClassVar[str] = "bernoulli"
    registry: ClassVar[dict[str, type[ChannelConfig]]] = {}

    def __init_subclass__(cls, **kwargs: object) -> None:
        super().__init_subclass__(**kwargs)
        kind = cls.__dict__.get("KIND")  # a subclass without its own KIND is not a kind
        if kind:
            register(ChannelConfig.registry, kind, cls)

    @property
    def budget_bits(self) -> float:
        """Bits one agent may send per slot (infinite for the ideal channel)."""
        return float(getattr(self, "bits_per_slot", float("inf")))


@dataclass(frozen=True)
class IdealChannelConfig(ChannelConfig):
    """Everything sent reaches every agent at the end of the same slot, no budget.

    The paper's "centralized training": a central bus, so the topology is ignored.
    """

    KIND: ClassVar[str] = "ideal"


@dataclass(frozen=True)
class BernoulliChannelConfig(ChannelConfig):
    """The paper's model: independent per-agent channel access with probability p per slot."""

    KIND: ClassVar[str] = "bernoulli"
    p: float = field(
        default=0.3679, metadata=meta("channel access probability per slot", ge=0.0, le=1.0)
    )
    bits_per_slot: int = field(
        default=15000, metadata=meta("bits an agent may send per access", gt=0)
    )


@dataclass(frozen=True)
class ErasureChannelConfig(ChannelConfig):
    """Send every slot; each packet reaches each neighbour independently with probability q."""

    KIND: ClassVar[str] = "erasure"
    q: float = field(
        default=0.5, metadata=meta("per-packet, per-receiver success probability", ge=0.0, le=1.0)
    )
    bits_per_slot: int = field(
        default=15000, metadata=meta("bits an agent may send per slot", gt=0)
    )
    ack: bool = field(default=False, metadata=meta("retransmit packets some neighbour missed"))
    max_retries: int = field(default=3, metadata=meta("retransmissions per packet with ack", ge=0))


@dataclass(frozen=True)
class AlohaChannelConfig(ChannelConfig):
    """Shared medium: a receiver gets a packet only if exactly one neighbour transmitted."""

    KIND: ClassVar[str] = "aloha"
    p: float = field(default=0.1, metadata=meta("transmit probability per slot", ge=0.0, le=1.0))
    bits_per_slot: int = field(default=15000, metadata=meta("bits per transmission", gt=0))
    full_duplex: bool = field(
        default=False, metadata=meta("a transmitting agent can still receive in the same slot")
    )


@dataclass(frozen=True)
class GilbertElliottChannelConfig(ChannelConfig):
    """Bursty loss: each directed link follows a two-state (good/bad) Markov chain per slot."""

    KIND: ClassVar[str] = "gilbert_elliott"
    p_good_to_bad: float = field(
        default=0.05, metadata=meta("P(good -> bad) per slot", ge=0.0, le=1.0)
    )
    p_bad_to_good: float = field(
        default=0.3, metadata=meta("P(bad -> good) per slot", ge=0.0, le=1.0)
    )
    loss_good: float = field(
        default=0.0, metadata=meta("packet loss probability in good", ge=0.0, le=1.0)
    )
    loss_bad: float = field(
        default=1.0, metadata=meta("packet loss probability in bad", ge=0.0, le=1.0)
    )
    bits_per_slot: int = field(
        default=15000, metadata=meta("bits an agent may send per slot", gt=0)
    )

    def _check(self) -> None:
        if self.p_good_to_bad + self.p_bad_to_good == 0.0:
            raise FieldError(
                "p_bad_to_good", "the chain never moves (both transition probabilities 0)"
            )


@dataclass(frozen=True)
class RoutingConfig(ConfigBase):
    """How received items travel on: flooding (relay to neighbours) or single hop only."""

    kind: str = field(
        default="flooding", metadata=meta("forwarding protocol", choices=("flooding", "none"))
    )
    relay_order: str = field(
        default="freshest",
        metadata=meta(
            "which origin's relayed item goes first (see Node._pick)",
            choices=("freshest", "fifo", "newest_version", "round_robin"),
        ),
    )
    relay_share: float = field(
        default=0.5,
        metadata=meta(
            "share of a node's sends given to relayed items when both are waiting", ge=0.0, le=1.0
        ),
    )
    prune: bool = field(
        default=True,
        metadata=meta("skip relaying when every neighbour already heard the same transmission"),
    )
    relay_max_age: int = field(
        default=1000, metadata=meta("relayed tuples older than this many steps are dropped", ge=1)
    )


@dataclass(frozen=True)
class ScheduleConfig(ConfigBase):
    """Base of the transmit schedules (what a node puts in its budget)."""

    KIND: ClassVar[str] = ""
    DEFAULT_KIND: ClassVar[str] = "alternate"
    registry: ClassVar[dict[str, type[ScheduleConfig]]] = {}

    tuple_order: str = field(
        default="newest", metadata=meta("order of queued own tuples", choices=("newest", "fifo"))
    )
    tuple_queue: int = field(
        default=1000, metadata=meta("own tuples kept waiting; older ones are dropped", ge=1)
    )

    def __init_subclass__(cls, **kwargs: object) -> None:
        super().__init_subclass__(**kwargs)
        kind = cls.__dict__.get("KIND")
        if kind:
            register(ScheduleConfig.registry, kind, cls)


@dataclass(frozen=True)
class AlternateScheduleConfig(ScheduleConfig):
    """The paper's: one complete policy version, then a batch of tuples, and again."""

    KIND: ClassVar[str] = "alternate"
    tuples_per_batch: int = field(
        default=33, metadata=meta("tuples sent between two policy versions", ge=1)
    )


@dataclass(frozen=True)
class ShareScheduleConfig(ScheduleConfig):
    """A fixed share of a node's access slots carries policies, the rest tuples."""

    KIND: ClassVar[str] = "share"
    policy_share: float = field(
        default=0.5,
        metadata=meta("fraction of access slots for policies (1 = only policies)", ge=0.0, le=1.0),
    )


@dataclass(frozen=True)
class EncodingConfig(ConfigBase):
    """How items become bits (see docs: 986 float32 values -> 3 packets of 15000 bits)."""

    value: str = field(
        default="float32", metadata=meta("number encoding", choices=("float32", "float16"))
    )
    header_bits: int = field(default=64, metadata=meta("bits of header per packet", ge=0))

    @property
    def value_bits(self) -> int:
        return 32 if self.value == "float32" else 16


@dataclass(frozen=True)
class OutageConfig(ConfigBase):
    """A window of slots [start, end) in which a node, or a link, carries nothing."""

    start: int = field(metadata=meta("first slot of the outage", ge=0))
    end: int = field(metadata=meta("first slot after the outage", ge=0))
    node: int | None = field(default=None, metadata=meta("the agent that is down"))
    link: tuple[int, int] | None = field(
        default=None, metadata=meta("the undirected link that is down")
    )

    def _check(self) -> None:
        if self.end <= self.start:
            raise FieldError("end", f"must be > start ({self.start}), got {self.end}")
        if (self.node is None) == (self.link is None):
            raise FieldError("node", "give exactly one of node or link")


@dataclass(frozen=True)
class NetworkConfig(ConfigBase):
    """Everything about the network between the agents."""

    topology: TopologyConfig = field(default_factory=FullTopology, metadata=meta("the graph"))
    channel: ChannelConfig = field(
        default_factory=BernoulliChannelConfig, metadata=meta("the channel model")
    )
    routing: RoutingConfig = field(default_factory=RoutingConfig, metadata=meta("forwarding"))
    schedule: ScheduleConfig = field(
        default_factory=AlternateScheduleConfig, metadata=meta("what each node sends")
    )
    encoding: EncodingConfig = field(default_factory=EncodingConfig, metadata=meta("bits per item"))
    slots_per_step: int = field(
        default=1, metadata=meta("channel slots per environment step", ge=1)
    )
    delay_slots: int = field(
        default=0, metadata=meta("propagation delay added to every delivery", ge=0)
    )
    outages: tuple[OutageConfig, ...] = field(
        default=(), metadata=meta("scheduled node/link outages")
    )
    record_deliveries: bool = field(
        default=True, metadata=meta("keep one record per received packet")
    )
    engine: str = field(
        default="auto",
        metadata=meta(
            "slot engine of network-only runs: compiled (numba), simpy, or auto (compiled "
            "where it can run the scenario)",
            choices=("auto", "compiled", "simpy"),
        ),
    )

    def _check(self) -> None:
        n = self.topology.n_agents
        budget = self.channel.budget_bits
        if budget <= self.encoding.header_bits:
            raise FieldError(
                "channel.bits_per_slot",
                f"{int(budget)} bits cannot hold one packet header "
                f"of {self.encoding.header_bits} bits",
            )
        for k, o in enumerate(self.outages):
            ends = [o.node] if o.node is not None else list(o.link or ())
            for end in ends:
                if not 0 <= end < n:
                    raise FieldError(
                        f"outages[{k}]", f"node {end} does not exist (agents are 0..{n - 1})"
                    )
