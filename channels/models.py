"""Channel models: when a node may send, and which neighbours hear each packet.

Each model answers two questions for the network:

* ``gap(node)``: slots from one access opportunity of ``node`` to its next (>= 1), drawn
  directly (geometric for Bernoulli and ALOHA), so an idle slot costs nothing;
* ``hear(slot, transmissions, neighbours)``: for the packets sent in ``slot``, the
  (sender, receiver, packet) triples that arrive at the end of the slot.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from functools import partial
from typing import ClassVar

import numpy as np

from channels.config import (
    AlohaChannelConfig,
    BernoulliChannelConfig,
    ChannelConfig,
    ErasureChannelConfig,
    GilbertElliottChannelConfig,
    IdealChannelConfig,
)
from channels.fields import register
from channels.packets import Packet

Transmission = tuple[int, list[Packet]]
NEVER = 1 << 62
_BLOCK = 512


class GapSampler:
    """Geometric gaps drawn in blocks (one numpy call per 512 accesses, not per access)."""

    def __init__(self, p: float, rng: np.random.Generator) -> None:
        self.p = p
        self.rng = rng
        self.buf: list[int] = []

    def next(self) -> int:
        buf = self.buf
        if buf:
            return buf.pop()
        if self.p <= 0.0:
            return NEVER
        if self.p >= 1.0:
            return 1
        self.buf = self.block().tolist()
        return self.buf.pop()

    def block(self) -> np.ndarray:
        """The next block of gaps, last one first (``next`` pops from the end)."""
        return self.rng.geometric(self.p, _BLOCK)[::-1]

    def to_state(self) -> list[int]:
        return list(self.buf)

    def load_state(self, buf: list[int]) -> None:
        self.buf = list(buf)


@dataclass(frozen=True)
class KernelForm:
    """How the compiled engine runs a channel model (``channels.compiled``): which access
    rule and which hearing rule of its kernels, with their parameters."""

    access: str
    """``every_slot`` or ``bernoulli`` (independent access with probability ``p``)."""
    hearing: str
    """``all`` (every neighbour hears), ``aloha`` (exactly one sending neighbour, and the
    receiver silent unless ``full_duplex``) or ``erasure`` (each neighbour with prob. ``q``)."""
    p: float = 1.0
    q: float = 1.0
    full_duplex: bool = False


class ChannelModel:
    """Base: every slot is an access opportunity and every neighbour hears every packet.

    A model names the config class it is built from in ``CONFIG``; defining the subclass
    registers it, so a channel kind added by a plugin module needs only its config (with a
    ``KIND``) and its model. ``channels.conformance.check_channel`` tests one.
    """

    CONFIG: ClassVar[type[ChannelConfig] | None] = None
    _by_config: ClassVar[dict[type[ChannelConfig], type[ChannelModel]]] = {}

    def __init_subclass__(cls, **kwargs: object) -> None:
        super().__init_subclass__(**kwargs)
        cfg_cls = cls.__dict__.get("CONFIG")
        if cfg_cls is None:
            return
        register(ChannelModel._by_config, cfg_cls, cls, "CONFIG")

    #: True when hearing depends on who else sent in the slot (collisions).
    joint = False
    #: True when the sender learns which neighbours missed a packet (for retransmission).
    acks = False
    max_retries = 0

    def __init__(self, cfg: ChannelConfig, n_agents: int, rng: np.random.Generator) -> None:
        self.cfg = cfg
        self.n = n_agents
        self.rng = rng

    @property
    def budget(self) -> float:
        return self.cfg.budget_bits

    def first_access(self, node: int) -> int:
        """Slot of ``node``'s first access (counting from slot 0)."""
        return self.gap(node) - 1

    def gap(self, node: int) -> int:
        return 1

    def gap_source(self, node: int) -> Callable[[], int]:
        """``gap(node)`` as a function of no arguments, for the access loop of ``node``."""
        return partial(self.gap, node)

    def hear(
        self, slot: int, txs: Sequence[Transmission], nbrs: Sequence[Sequence[int]]
    ) -> Iterable[tuple[int, int, Packet]]:
        return [(sender, r, pkt) for sender, pkts in txs for r in nbrs[sender] for pkt in pkts]

    def to_state(self) -> dict[str, object]:
        return {}

    def load_state(self, state: dict[str, object]) -> None:
        return None

    @classmethod
    def kernel_form(cls, cfg: ChannelConfig) -> KernelForm | str:
        """The compiled engine's form of this model for ``cfg``, or why it has none.

        Read from the model's own class only (:func:`kernel_form_of`): a subclass that
        changes how gaps are drawn or who hears must declare its form again.
        """
        return _no_form(cfg)


def _no_form(cfg: ChannelConfig) -> str:
    return f"channel kind {cfg.KIND!r} has no compiled form (the SimPy engine runs it)"


def kernel_form_of(cfg: ChannelConfig) -> KernelForm | str:
    """The compiled form of the channel ``cfg`` (its model's own declaration, not an
    inherited one), or why there is none."""
    model = model_for(cfg)
    if "kernel_form" not in model.__dict__:
        return _no_form(cfg)
    return model.kernel_form(cfg)


class IdealChannel(ChannelModel):
    """Every slot, every packet reaches every other agent (a central bus)."""

    CONFIG = IdealChannelConfig

    @classmethod
    def kernel_form(cls, cfg: ChannelConfig) -> KernelForm | str:
        return KernelForm(access="every_slot", hearing="all")

    def hear(
        self, slot: int, txs: Sequence[Transmission], nbrs: Sequence[Sequence[int]]
    ) -> Iterator[tuple[int, int, Packet]]:
        for sender, pkts in txs:
            for r in range(self.n):
                if r != sender:
                    for pkt in pkts:
                        yield sender, r, pkt


class BernoulliChannel(ChannelModel):
    """Independent access with probability p per slot; with access, all neighbours hear."""

    CONFIG = BernoulliChannelConfig

    def __init__(
        self, cfg: BernoulliChannelConfig, n_agents: int, rng: np.random.Generator
    ) -> None:
        super().__init__(cfg, n_agents, rng)
        self.samplers = [GapSampler(cfg.p, rng) for _ in range(n_agents)]

    def gap(self, node: int) -> int:
        return self.samplers[node].next()

    def gap_source(self, node: int) -> Callable[[], int]:
        if type(self).gap is not BernoulliChannel.gap:  # a subclass draws its own gaps
            return super().gap_source(node)
        return self.samplers[node].next  # one call per access instead of two

    def to_state(self) -> dict[str, object]:
        return {"buffers": [s.to_state() for s in self.samplers]}

    def load_state(self, state: dict[str, object]) -> None:
        for s, buf in zip(self.samplers, state["buffers"], strict=True):  # type: ignore[arg-type]
            s.load_state(buf)

    @classmethod
    def kernel_form(cls, cfg: ChannelConfig) -> KernelForm | str:
        return KernelForm(access="bernoulli", hearing="all", p=cfg.p)  # type: ignore[attr-defined]


class AlohaChannel(BernoulliChannel):
    """Slotted ALOHA on one shared medium per neighbourhood: collisions destroy packets."""

    CONFIG = AlohaChannelConfig

    joint = True

    def __init__(self, cfg: AlohaChannelConfig, n_agents: int, rng: np.random.Generator) -> None:
        super().__init__(cfg, n_agents, rng)  # type: ignore[arg-type]
        self.full_duplex = cfg.full_duplex

    @classmethod
    def kernel_form(cls, cfg: ChannelConfig) -> KernelForm | str:
        return KernelForm(
            access="bernoulli",
            hearing="aloha",
            p=cfg.p,  # type: ignore[attr-defined]
            full_duplex=cfg.full_duplex,  # type: ignore[attr-defined]
        )

    def hear(
        self, slot: int, txs: Sequence[Transmission], nbrs: Sequence[Sequence[int]]
    ) -> Iterator[tuple[int, int, Packet]]:
        senders = {s for s, _ in txs}
        heard: dict[int, int] = {}
        for s in senders:
            for r in nbrs[s]:
                heard[r] = heard.get(r, 0) + 1
        for sender, pkts in txs:
            for r in nbrs[sender]:
                if heard[r] == 1 and (self.full_duplex or r not in senders):
                    for pkt in pkts:
                        yield sender, r, pkt


class ErasureChannel(ChannelModel):
    """Send every slot; each packet reaches each neighbour with probability q."""

    CONFIG = ErasureChannelConfig

    def __init__(self, cfg: ErasureChannelConfig, n_agents: int, rng: np.random.Generator) -> None:
        super().__init__(cfg, n_agents, rng)
        self.q = cfg.q
        self.acks = cfg.ack
        self.max_retries = cfg.max_retries

    @classmethod
    def kernel_form(cls, cfg: ChannelConfig) -> KernelForm | str:
        if cfg.ack:  # type: ignore[attr-defined]
            return "erasure with ack (retransmissions)"
        return KernelForm(access="every_slot", hearing="erasure", q=cfg.q)  # type: ignore[attr-defined]

    def hear(
        self, slot: int, txs: Sequence[Transmission], nbrs: Sequence[Sequence[int]]
    ) -> Iterator[tuple[int, int, Packet]]:
        for sender, pkts in txs:
            rs = nbrs[sender]
            if not rs or not pkts:
                continue
            ok = self.rng.random((len(pkts), len(rs))) < self.q
            for k, pkt in enumerate(pkts):
                row = ok[k]
                for c, r in enumerate(rs):
                    if row[c]:
                        yield sender, r, pkt


class GilbertElliottChannel(ChannelModel):
    """Send every slot; each directed link has its own good/bad Markov state.

    The state of a link is advanced lazily from the last slot it was looked at, with the
    closed-form t-step transition of the two-state chain, so links cost per use.
    """

    CONFIG = GilbertElliottChannelConfig

    def __init__(
        self, cfg: GilbertElliottChannelConfig, n_agents: int, rng: np.random.Generator
    ) -> None:
        super().__init__(cfg, n_agents, rng)
        a, b = cfg.p_good_to_bad, cfg.p_bad_to_good
        self.a, self.b = a, b
        self.pi_bad = a / (a + b)
        self.lam = 1.0 - a - b
        self.loss = (cfg.loss_good, cfg.loss_bad)
        self.state: dict[tuple[int, int], list[int]] = {}  # link -> [bad, slot]

    def _link_bad(self, link: tuple[int, int], slot: int) -> int:
        st = self.state.get(link)
        if st is None:
            bad = int(self.rng.random() < self.pi_bad)  # start in the stationary law
        else:
            dt = slot - st[1]
            if dt == 0:
                return st[0]
            p_bad = self.pi_bad + ((1.0 if st[0] else 0.0) - self.pi_bad) * self.lam**dt
            bad = int(self.rng.random() < p_bad)
        self.state[link] = [bad, slot]
        return bad

    def hear(
        self, slot: int, txs: Sequence[Transmission], nbrs: Sequence[Sequence[int]]
    ) -> Iterator[tuple[int, int, Packet]]:
        for sender, pkts in txs:
            for r in nbrs[sender]:
                loss = self.loss[self._link_bad((sender, r), slot)]
                for pkt in pkts:
                    if loss <= 0.0 or self.rng.random() >= loss:
                        yield sender, r, pkt

    def to_state(self) -> dict[str, object]:
        return {"links": [[u, v, s[0], s[1]] for (u, v), s in sorted(self.state.items())]}

    def load_state(self, state: dict[str, object]) -> None:
        self.state = {(u, v): [bad, t] for u, v, bad, t in state["links"]}  # type: ignore[union-attr, misc]


def build_channel(cfg: ChannelConfig, n_agents: int, rng: np.random.Generator) -> ChannelModel:
    """The model registered for a channel config, built."""
    return model_for(cfg)(cfg, n_agents, rng)


def model_for(cfg: ChannelConfig) -> type[ChannelModel]:
    """The model class registered for a channel config (looked up along the config's MRO)."""
    for c in type(cfg).__mro__:
        model = ChannelModel._by_config.get(c)
        if model is not None:
            return model
    raise ValueError(
        f"channel.kind: no channel model is registered for {type(cfg).__name__} "
        "(define a ChannelModel subclass with CONFIG set to it)"
    )
