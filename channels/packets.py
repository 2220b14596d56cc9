"""The unit that travels: one packet, a policy fragment or a run of tuples."""

from __future__ import annotations

from collections.abc import Callable
from functools import partial
from typing import Any, NamedTuple

POLICY = 0
DATA = 1
KIND_NAMES = ("policy", "data")


class Packet(NamedTuple):
    """One packet on the air.

    For a policy fragment ``seq`` is the version (the step at which the origin snapshotted
    its policy), ``frag`` the fragment index and ``count`` the number of fragments of that
    version. For tuples ``seq`` is the first step of a run of ``count`` consecutive steps of
    the origin's local tuples and ``frag`` is 0. ``hops`` counts transmissions including
    this one. ``payload`` is the policy snapshot shared by all fragments of a version (the
    simulation carries content by reference; the bits are accounted in ``bits``).
    """

    kind: int
    origin: int
    seq: int
    frag: int
    count: int
    bits: int
    hops: int
    payload: Any = None


#: ``new_packet((kind, origin, seq, frag, count, bits, hops, payload))``: the same Packet as
#: ``Packet(...)`` without the Python-level ``__new__`` of a NamedTuple (one C call on the
#: per-packet hot path). All eight fields must be given.
new_packet: Callable[[tuple[Any, ...]], Packet] = partial(tuple.__new__, Packet)
