"""The compiled slot engine: network-only runs of the common channels, on arrays.

The SimPy engine (``channels.network.Network``) pays a few microseconds of Python per
reception; on large multi-hop graphs that is most of a run. This engine runs the same
protocol (``channels.node``) as numba kernels (``channels._kernels``) over arrays, slot
by slot, and gives the same logs bit for bit: the same access gaps from the same random
stream (drawn here, in the order the SimPy engine draws them), the same packets, the
same deliveries and AoI records in the same order.

It runs ``bernoulli`` and ``ideal`` (every neighbour hears every packet at the end of its
slot), ``aloha`` (those that heard no other transmission) and ``erasure`` without acks
(each packet and neighbour drawn from the network's generator, which numba advances with
the same stream as NumPy); without outages or propagation delay, with no learners
attached (no policy payloads, no hooks).
``unsupported`` says why a scenario is outside that; ``network.engine: auto`` then uses
the SimPy engine.

State layout (see the field constants in ``channels._kernels``): ``S[node, field]`` and
``P[node, origin, field]`` hold what a ``Node`` holds in attributes and dicts; ``DH``
(steps arrived), ``PB`` (tuples waiting to be relayed) are ``[node, origin, R]`` and
``PC`` (peers' tuples arrived per step) ``[node, R, 2]``, rings over steps; ``OQ``
(own tuple queue) and ``RW`` (replay window) are rings of runs per node.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from channels.aoi import AoiLog
from channels.config import AlternateScheduleConfig, NetworkConfig, ShareScheduleConfig
from channels.encoding import ItemSizes
from channels.models import NEVER, KernelForm, build_channel, kernel_form_of
from channels.network import (
    DeliveryLog,
    check_agent_sizes,
    hearers,
    horizon_steps,
    relay_sources,
)

MAX_FRAGMENTS = 62  # fragments of one policy version tracked in an int64 bit mask
MAX_STEPS = (1 << 31) - 1  # steps are kept as int32 in the rings
MAX_COUNT = 1 << 62  # counts the kernels add to (int64)
MAX_STATE_BYTES = 1 << 30  # beyond this the SimPy engine's sparse state is the better fit
_ORDERS = ("freshest", "fifo", "newest_version", "round_robin")
_LOG_ROWS = 1 << 14


def _pow2(x: int) -> int:
    """Ring lengths are powers of two, so that a position is ``step & (length - 1)``."""
    return 1 << max(0, int(x) - 1).bit_length()


def numba_missing() -> str | None:
    try:
        import numba  # noqa: F401
    except ImportError:
        return "numba is not installed"
    return None


def _state_bytes(n: int, ring: int, queue: int, replay: int) -> int:
    return 8 * ring * n * n + 8 * ring * n + 16 * n * queue + 40 * n * replay + 112 * n * n


def unsupported(
    cfg: NetworkConfig, sizes: list[ItemSizes], end_slot: int, replay_capacity: int = 0
) -> str | None:
    """Why the compiled engine cannot run this network-only scenario (None: it can)."""
    form = kernel_form_of(cfg.channel)
    if isinstance(form, str):
        return form
    if cfg.outages:
        return "outages"
    if cfg.delay_slots:
        return "delay_slots > 0"
    if type(cfg.schedule) not in (AlternateScheduleConfig, ShareScheduleConfig):
        return f"schedule kind {cfg.schedule.KIND!r}"
    if cfg.routing.relay_order not in _ORDERS:
        return f"relay order {cfg.routing.relay_order!r}"
    most = max((len(s.fragment_bits()) for s in sizes), default=0)
    if most > MAX_FRAGMENTS:
        return f"policies of {most} fragments (at most {MAX_FRAGMENTS})"
    sched = cfg.schedule
    counts = {
        "schedule.tuple_queue": sched.tuple_queue,
        "schedule.tuples_per_batch": getattr(sched, "tuples_per_batch", 0),
        "routing.relay_max_age": cfg.routing.relay_max_age,
        "aoi.replay_window": replay_capacity,
    }
    for name, value in counts.items():
        if value >= MAX_COUNT:
            return f"{name} of 2**62 or more"
    if end_slot != NEVER and end_slot // cfg.slots_per_step >= MAX_STEPS:
        return f"runs of {MAX_STEPS} steps or more"
    n = cfg.topology.n_agents
    horizon = horizon_steps(cfg, end_slot)
    need = _state_bytes(
        n, _pow2(horizon + 2), _pow2(_queue_runs(cfg, end_slot)), _pow2(2 * horizon + 68)
    )
    if need > MAX_STATE_BYTES:
        return f"its dense state would take {need / 2**30:.1f} GiB"
    return numba_missing()


def _queue_runs(cfg: NetworkConfig, end_slot: int) -> int:
    """Runs the own tuple queue can hold: it spans at most ``tuple_queue`` steps."""
    steps = end_slot // cfg.slots_per_step + 1 if end_slot != NEVER else cfg.schedule.tuple_queue
    return min(cfg.schedule.tuple_queue, steps) + 2


def _select_bound(
    n: int, frags: list[list[int]], sizes: list[ItemSizes], budget: float, ring: int, queue: int
) -> int:
    """The most packets one node can send in one access: what fits in the budget, or with
    no budget, everything it can hold (one own and n - 1 relayed policy versions, and at
    most a packet per waiting tuple)."""
    every = (n + 1) * max((len(f) for f in frags), default=0) + min(queue, ring) + n * ring + 4
    if budget == float("inf"):
        return every
    smallest = min([b for f in frags for b in f] + [s.header + s.tuple_bits for s in sizes])
    return min(every, int(budget // max(1, smallest)) + 1)


class CompiledNetwork:
    """A network-only run on the compiled engine, with the interface the drivers use of
    ``Network``: ``run_slots``, ``compact_logs``, ``aoi``, ``deliveries``,
    ``sent_packets``, ``sent_bits``, ``availability`` and a checkpoint state."""

    engine = "compiled"

    def __init__(
        self,
        cfg: NetworkConfig,
        sizes: list[ItemSizes],
        *,
        rng: np.random.Generator,
        sources: list[bool] | None = None,
        replay_capacity: int = 20000,
        end_slot: int = NEVER,
    ) -> None:
        from channels import _kernels as K

        n = cfg.topology.n_agents
        check_agent_sizes(n, sizes)
        reason = unsupported(cfg, sizes, end_slot, replay_capacity)
        if reason is not None:
            raise ValueError(f"engine: the compiled engine cannot run {reason}")
        self.K = K
        self.cfg = cfg
        self.n = n
        self.rng = rng
        self.k = cfg.slots_per_step
        self.end_slot = end_slot
        self.aoi = AoiLog()
        self.deliveries = DeliveryLog()
        channel = build_channel(cfg.channel, n, rng)
        nbrs = hearers(cfg, channel)
        horizon = horizon_steps(cfg, end_slot)
        self.horizon = horizon
        routing, schedule = cfg.routing, cfg.schedule
        src = list(sources) if sources is not None else [True] * n

        C = np.zeros(K.C_FIELDS, np.int64)
        C[K.C_N] = n
        C[K.C_K] = self.k
        alternate = isinstance(schedule, AlternateScheduleConfig)
        C[K.C_ALT] = alternate
        C[K.C_BATCH] = schedule.tuples_per_batch if alternate else 0  # type: ignore[attr-defined]
        C[K.C_NEWEST] = schedule.tuple_order == "newest"
        C[K.C_QCAP] = schedule.tuple_queue
        C[K.C_FLOOD] = routing.kind == "flooding"
        C[K.C_ORDER] = _ORDERS.index(routing.relay_order)
        C[K.C_RNEWEST] = routing.relay_order != "fifo"
        C[K.C_RMAXAGE] = routing.relay_max_age
        C[K.C_HORIZON] = horizon
        C[K.C_RECORD] = cfg.record_deliveries
        C[K.C_REPCAP] = replay_capacity
        form = kernel_form_of(cfg.channel)
        assert isinstance(form, KernelForm), form  # unsupported() said why not
        if form.hearing == "aloha":
            C[K.C_ALOHA] = 2 if form.full_duplex else 1
        CF = np.zeros(K.CF_FIELDS, np.float64)
        CF[K.CF_BUDGET] = channel.budget
        CF[K.CF_RSHARE] = routing.relay_share
        CF[K.CF_SHARE] = 0.0 if alternate else schedule.policy_share  # type: ignore[attr-defined]
        if form.hearing == "erasure":
            C[K.C_ERASURE] = 1
            CF[K.CF_Q] = form.q

        ring = _pow2(horizon + 2)
        frags = [s.fragment_bits() for s in sizes]
        FB = np.zeros((n, max(1, max(len(f) for f in frags))), np.int64)
        for i, f in enumerate(frags):
            FB[i, : len(f)] = f
        deg = max(1, max(len(a) for a in nbrs))
        NB = np.zeros((n, deg), np.int64)
        for i, a in enumerate(nbrs):
            NB[i, : len(a)] = a
        RF = np.zeros((n, n), np.uint8)
        if routing.kind == "flooding":
            for i, senders in enumerate(relay_sources(nbrs, routing.prune)):
                RF[i, list(senders)] = 1
        C[K.C_TXBOUND] = _select_bound(n, frags, sizes, channel.budget, ring, schedule.tuple_queue)
        self.const = {
            "C": C,
            "CF": CF,
            "NB": NB,
            "DEG": np.array([len(a) for a in nbrs], np.int64),
            "RF": RF,
            "TB": np.array([s.tuple_bits for s in sizes], np.int64),
            "NF": np.array([len(f) for f in frags], np.int64),
            "FB": FB,
            "HDR": np.array([s.header for s in sizes], np.int64),
            "SRC": np.array(src, np.uint8),
            "HAS_T": np.array([src[i] and sizes[i].tuple_values > 0 for i in range(n)], np.uint8),
        }

        S = np.zeros((n, K.NODE_FIELDS), np.int64)
        for f in (K.TXV, K.LSV, K.GMAX, K.RW_OLDEST):
            S[:, f] = -1
        S[:, K.PHASE] = K.POLICY
        S[:, K.BLEFT] = C[K.C_BATCH]
        S[:, K.UNIT] = K.NO_UNIT
        S[:, K.LAST_REL] = np.arange(n)
        S[:, K.LAST_REL_D] = np.arange(n)
        S[:, K.RFLOOR] = -1
        S[:, K.EID] = np.arange(n)  # the first accesses are scheduled in node order
        P = np.zeros((n, n, K.PAIR_FIELDS), np.int64)
        for f in (K.POL_HAVE, K.PART_V, K.DMAX):
            P[:, :, f] = -1
        P[:, :, K.RHOPS] = 1
        G = np.zeros(K.G_FIELDS, np.int64)
        G[K.G_EID] = n
        self.gap_p = 0.0
        if form.access == "bernoulli":  # the model draws its gaps with GapSamplers
            p = form.p
            C[K.C_GAPMODE] = 1 if 0.0 < p < 1.0 else (0 if p >= 1.0 else 2)
            self.gap_p = p
            self.samplers = channel.samplers  # type: ignore[attr-defined]
        GB = np.zeros((n, 512), np.int64)
        for i in range(n):
            S[i, K.NEXT] = min(channel.first_access(i), NEVER)
            if C[K.C_GAPMODE] == 1:
                buf = channel.samplers[i].buf  # type: ignore[attr-defined]
                GB[i, : len(buf)] = buf
                S[i, K.GB_LEN] = len(buf)
        replay_runs = _pow2(2 * horizon + 68)
        self.state = {
            "G": G,
            "S": S,
            "F": np.zeros(n, np.float64),
            "P": P,
            "DH": np.full((n, n, ring), -1, np.int32),
            "PB": np.full((n, n, ring), -1, np.int32),
            "PC": np.full((n, ring, 2), -1, np.int32),
            "OQ": np.zeros((n, _pow2(_queue_runs(cfg, end_slot)), 2), np.int64),
            "RW": np.zeros((n, replay_runs, 3), np.int64),
            "MD": np.zeros((n, replay_runs, 2), np.int64),
            "GB": GB,
        }
        self._dlog = np.empty((_LOG_ROWS, len(DeliveryLog.COLUMNS)), np.int64)
        self._alog = np.empty((_LOG_ROWS, len(AoiLog.COLUMNS)), np.int64)
        self._need = np.empty(n, np.int64)
        self._tx = np.empty((64, K.TX_FIELDS), np.int64)  # a slot's packets; grows in run

    # ------------------------------------------------------------------ driving
    @property
    def sent_packets(self) -> int:
        return int(self.state["G"][self.K.G_PACKETS])

    @property
    def sent_bits(self) -> int:
        return int(self.state["G"][self.K.G_BITS])

    def run_slots(self, end_slot: int) -> None:
        """Run up to the end of slot ``end_slot - 1``."""
        if end_slot > self.end_slot:  # the horizon (and the ring lengths) assume the end
            raise ValueError(
                f"run_slots: slot {end_slot} is past the end this network was built for "
                f"({self.end_slot})"
            )
        K, st, c = self.K, self.state, self.const
        dlog, alog = self._dlog, self._alog
        while True:
            status, _, dlog, dlen, alog, alen, nneed, self._tx = K.run(
                end_slot, c["C"], c["CF"], st["G"], st["S"], st["F"], st["P"], st["DH"],
                st["PB"], st["PC"], st["OQ"], st["RW"], st["MD"], st["GB"], c["NB"],
                c["DEG"], c["RF"], c["TB"], c["NF"], c["FB"], c["HDR"], c["SRC"],
                c["HAS_T"], dlog, 0, alog, 0, self._need, self._tx, self.rng,
            )  # fmt: skip
            self.deliveries.extend(dlog[:dlen])
            self.aoi.extend(alog[:alen])
            if status == K.DONE:
                break
            if status == K.NEED_GAPS:
                for i in self._need[:nneed]:  # drawn in the order the SimPy engine draws
                    block = self.samplers[i].block()
                    st["GB"][i, : len(block)] = block
                    st["S"][i, K.GB_LEN] = len(block)
            elif status == K.GROW_REPLAY:
                self._grow_replay()
        self._dlog, self._alog = dlog, alog

    def _grow_replay(self) -> None:
        """Double the replay rings, each node's runs moved to the front in order."""
        K, st = self.K, self.state
        for key, head, length in (("RW", K.RW_HEAD, K.RW_LEN), ("MD", K.MD_HEAD, K.MD_LEN)):
            old = st[key]
            w = old.shape[1]
            new = np.zeros((old.shape[0], 2 * w, old.shape[2]), np.int64)
            for i in range(self.n):
                h, ln = int(st["S"][i, head]), int(st["S"][i, length])
                new[i, :ln] = old[i, (h + np.arange(ln)) % w]
                st["S"][i, head] = 0
            st[key] = new

    def compact_logs(self) -> None:
        """Nothing to do: the kernels write the logs as arrays."""

    def availability(self, steps: int) -> list[float]:
        """Fraction of steps whose global tuple is complete at each agent."""
        if self.n == 1:
            return [1.0]
        done = self.state["S"][:, self.K.NCOMP]
        return [int(c) / steps if steps else 0.0 for c in done]

    # ------------------------------------------------------------------ checkpoints
    def state_dict(
        self, log_from: tuple[int, int] = (0, 0)
    ) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        """The whole state between two calls of ``run_slots`` (see ``NetworkEngine``)."""
        st = {
            "engine": self.engine,
            "rng": self.rng.bit_generator.state,
            "log_rows": [len(self.aoi), len(self.deliveries)],
        }
        arrays = {f"cn_{k}": v.copy() for k, v in self.state.items()}
        arrays["aoi_rows"] = self.aoi.array(log_from[0])
        arrays["delivery_rows"] = self.deliveries.array(log_from[1])
        return st, arrays

    def load_state_dict(self, st: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
        """Restore :meth:`state_dict` into a freshly built network of the same config."""
        if st.get("engine") != self.engine:
            raise ValueError("engine: the checkpoint was written by another engine")
        for key, cur in self.state.items():
            saved = arrays[f"cn_{key}"]
            if saved.dtype != cur.dtype or saved.shape[0] != cur.shape[0]:
                raise ValueError(f"engine: checkpoint array {key} does not fit this network")
            self.state[key] = np.array(saved)
        self.rng.bit_generator.state = st["rng"]
        self.aoi.load(arrays["aoi_rows"])
        self.deliveries.load(arrays["delivery_rows"])


def kernels_cached() -> bool:
    """Whether compiled kernels for the current sources are in numba's on-disk cache (a
    guess from numba's cache index; False when it cannot tell)."""
    from channels import _kernels

    try:
        return bool(_kernels.run._cache._cache_file._load_index())
    except Exception:  # numba internals: no cache, or another layout
        return False


def warm_up(notify: Callable[[str], None] | None = None) -> None:
    """Load (or, the first time on a machine, compile and cache) the kernels, by running
    a tiny network: timings and parallel workers then start from loaded code. ``notify``
    hears a line before a compilation (which takes about half a minute)."""
    global _warm
    if _warm:
        return
    if notify is not None and not kernels_cached():
        notify("compiling the network kernels (once for these sources, about 30 s) ...")
    from channels.config import (
        BernoulliChannelConfig,
        EncodingConfig,
        RoutingConfig,
        topology,
    )

    cfg = NetworkConfig(
        topology=topology("line", n_agents=3),
        channel=BernoulliChannelConfig(p=0.5, bits_per_slot=2000),
        routing=RoutingConfig(kind="flooding"),
    )
    sizes = [ItemSizes(40, 5, EncodingConfig(), 2000.0) for _ in range(3)]
    CompiledNetwork(cfg, sizes, rng=np.random.default_rng(0), end_slot=20).run_slots(20)
    _warm = True


_warm = False
