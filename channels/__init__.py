"""The simulated network: channel access, bit budgets, fragmentation, flooding, AoI.

Python + numpy + SimPy, and numba for the compiled engine of network-only runs
(``channels.compiled``, imported only when used); never imports torch or the learners.
The names below load their module on first use (PEP 562), so ``import channels.fields``
(the config kit that ``learners`` and the tasks share) pulls in neither SimPy nor numpy.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from channels.aoi import AOI_KINDS, AoiLog, ReplayWindow
    from channels.config import (
        AlohaChannelConfig,
        AlternateScheduleConfig,
        BernoulliChannelConfig,
        ChannelConfig,
        EncodingConfig,
        ErasureChannelConfig,
        GilbertElliottChannelConfig,
        IdealChannelConfig,
        NetworkConfig,
        OutageConfig,
        RoutingConfig,
        ScheduleConfig,
        ShareScheduleConfig,
        TopologyConfig,
    )
    from channels.encoding import ItemSizes
    from channels.intervals import IntervalSet
    from channels.network import ACT, DELIVER, PHASES, SEND, TRAIN, DeliveryLog, Network
    from channels.packets import DATA, KIND_NAMES, POLICY, Packet

_HOME = {
    "ACT": "channels.network",
    "AOI_KINDS": "channels.aoi",
    "AlohaChannelConfig": "channels.config",
    "AlternateScheduleConfig": "channels.config",
    "AoiLog": "channels.aoi",
    "BernoulliChannelConfig": "channels.config",
    "ChannelConfig": "channels.config",
    "DATA": "channels.packets",
    "DELIVER": "channels.network",
    "DeliveryLog": "channels.network",
    "EncodingConfig": "channels.config",
    "ErasureChannelConfig": "channels.config",
    "GilbertElliottChannelConfig": "channels.config",
    "IdealChannelConfig": "channels.config",
    "IntervalSet": "channels.intervals",
    "ItemSizes": "channels.encoding",
    "KIND_NAMES": "channels.packets",
    "Network": "channels.network",
    "NetworkConfig": "channels.config",
    "OutageConfig": "channels.config",
    "PHASES": "channels.network",
    "POLICY": "channels.packets",
    "Packet": "channels.packets",
    "ReplayWindow": "channels.aoi",
    "RoutingConfig": "channels.config",
    "SEND": "channels.network",
    "ScheduleConfig": "channels.config",
    "ShareScheduleConfig": "channels.config",
    "TRAIN": "channels.network",
    "TopologyConfig": "channels.config",
}
"""Where each public name lives."""

__all__ = [
    "ACT",
    "AOI_KINDS",
    "DATA",
    "DELIVER",
    "KIND_NAMES",
    "PHASES",
    "POLICY",
    "SEND",
    "TRAIN",
    "AlohaChannelConfig",
    "AlternateScheduleConfig",
    "AoiLog",
    "BernoulliChannelConfig",
    "ChannelConfig",
    "DeliveryLog",
    "EncodingConfig",
    "ErasureChannelConfig",
    "GilbertElliottChannelConfig",
    "IdealChannelConfig",
    "IntervalSet",
    "ItemSizes",
    "Network",
    "NetworkConfig",
    "OutageConfig",
    "Packet",
    "ReplayWindow",
    "RoutingConfig",
    "ScheduleConfig",
    "ShareScheduleConfig",
    "TopologyConfig",
]


def __getattr__(name: str) -> Any:
    home = _HOME.get(name)
    if home is None:
        raise AttributeError(f"module 'channels' has no attribute {name!r}")
    value = getattr(importlib.import_module(home), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_HOME))
