"""One interface to both network engines, and the one place that picks between them.

``Network`` (``channels.network``, SimPy events, every channel kind, learning runs) and
``CompiledNetwork`` (``channels.compiled``, a slot loop of compiled kernels for network-only
runs) produce the same deliveries and AoI records in the same order; code above the
network uses them through :class:`NetworkEngine` and builds them with :func:`build_network`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np

from channels.config import NetworkConfig
from channels.encoding import ItemSizes
from channels.models import NEVER

if TYPE_CHECKING:
    from channels.aoi import AoiLog
    from channels.network import DeliveryLog

__all__ = ["NetworkEngine", "build_network", "choose_engine"]


@runtime_checkable
class NetworkEngine(Protocol):
    """What runs, checkpoints and reports use of a network, whichever engine runs it."""

    engine: str
    """``"simpy"`` or ``"compiled"`` (recorded in checkpoints and summaries)."""
    aoi: AoiLog
    deliveries: DeliveryLog
    sent_packets: int
    sent_bits: int

    def run_slots(self, end_slot: int) -> None:
        """Advance to the end of slot ``end_slot - 1`` (what is in flight then resolved)."""
        ...

    def compact_logs(self) -> None:
        """Move recent log records into compact blocks (between stretches of a run)."""
        ...

    def availability(self, steps: int) -> list[float]:
        """Fraction of steps whose global tuple is complete at each agent."""
        ...

    def state_dict(
        self, log_from: tuple[int, int] = (0, 0)
    ) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        """The whole state between two steps: JSON-ready data and a table of arrays, with
        the log rows from ``log_from`` (AoI, deliveries) on; ``log_rows`` the full lengths."""
        ...

    def load_state_dict(self, st: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
        """Restore :meth:`state_dict` into a freshly built network of the same config."""
        ...


def choose_engine(
    cfg: NetworkConfig, sizes: list[ItemSizes], end_slot: int, replay_capacity: int
) -> tuple[str, str | None]:
    """The engine ``cfg.engine`` resolves to for a network-only run, and why the compiled
    one cannot run it (None when it can): ``auto`` takes the compiled engine where it can."""
    if cfg.engine == "simpy":
        return "simpy", None
    from channels.compiled import unsupported

    reason = unsupported(cfg, sizes, end_slot, replay_capacity)
    return ("compiled" if reason is None else "simpy"), reason


def build_network(
    cfg: NetworkConfig,
    sizes: list[ItemSizes],
    *,
    rng: np.random.Generator,
    engine: str = "simpy",
    start_slot: int = 0,
    sources: Sequence[bool] | None = None,
    replay_capacity: int = 20000,
    end_slot: int = NEVER,
    **hooks: Any,
) -> NetworkEngine:
    """A network on ``engine`` (see :func:`choose_engine`); ``hooks`` (``on_policy``,
    ``on_tuples``, ``policy_payload``, ``env``) are the SimPy engine's, for learning runs."""
    if engine == "compiled":
        if hooks:
            raise ValueError(f"engine: the compiled engine takes no hooks ({', '.join(hooks)})")
        from channels.compiled import CompiledNetwork

        return CompiledNetwork(
            cfg,
            sizes,
            rng=rng,
            sources=list(sources) if sources is not None else None,
            replay_capacity=replay_capacity,
            end_slot=end_slot,
        )
    import simpy

    from channels.network import PHASES, Network

    env = hooks.pop("env", None) or simpy.Environment(initial_time=PHASES * start_slot)
    return Network(
        cfg,
        sizes,
        rng=rng,
        env=env,
        sources=sources,
        replay_capacity=replay_capacity,
        end_slot=end_slot,
        **hooks,
    )
