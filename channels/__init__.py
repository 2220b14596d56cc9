"""The simulated network: channel access, bit budgets, fragmentation, flooding, AoI.

Python + numpy + SimPy, and numba for the compiled engine of network-only runs
(``channels.compiled``, imported only when used); never imports torch or the learners.
"""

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
    topology,
)
from channels.encoding import ItemSizes
from channels.intervals import IntervalSet
from channels.network import ACT, DELIVER, PHASES, SEND, TRAIN, DeliveryLog, Network
from channels.packets import DATA, KIND_NAMES, POLICY, Packet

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
    "topology",
]
