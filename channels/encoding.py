"""Bits per item, and how a policy vector is cut into packets.

The project's encoding (the paper gives none):

* every packet carries ``header_bits`` (default 64: origin 16, kind 4, version or first
  step 32, fragment index 6, fragment count 6);
* values are float32 (float16 optional), whole values per packet;
* a policy fragment holds at most ``floor((budget - header) / value_bits)`` values;
* a tuple (s^i_n, a^i_n, s^i_{n+1}) is ``2 * state_dim + action_dim`` values; tuples of
  one origin with consecutive steps share a packet (its header names the first step).

For the paper's 2-agent task (actor 6-64-8-2 = 986 parameters, state 6, action 2) and
15000 bits per slot: 986 * 32 = 31552 payload bits; a fragment holds
floor(14936 / 32) = 466 values, so the vector needs ceil(986 / 466) = 3 packets, i.e. "at
least 3 successive successful communication events"; a tuple is 14 * 32 = 448 bits and one
slot carries floor(14936 / 448) = 33 of them, the paper's "33 local tuples". With float16
the vector fits in 2 packets and a slot carries 66 tuples.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from channels.config import EncodingConfig


@dataclass(frozen=True)
class ItemSizes:
    """What one agent's items cost on the air."""

    policy_params: int
    tuple_values: int
    encoding: EncodingConfig
    budget_bits: float

    @property
    def header(self) -> int:
        return self.encoding.header_bits

    @property
    def tuple_bits(self) -> int:
        return self.tuple_values * self.encoding.value_bits

    def fragment_values(self) -> list[int]:
        """Values per fragment of one policy vector (all full except maybe the last)."""
        if self.policy_params == 0:
            return []
        if math.isinf(self.budget_bits):
            return [self.policy_params]
        per = int((self.budget_bits - self.header) // self.encoding.value_bits)
        n = math.ceil(self.policy_params / per)
        return [per] * (n - 1) + [self.policy_params - per * (n - 1)]

    def fragment_bits(self) -> list[int]:
        return [self.header + v * self.encoding.value_bits for v in self.fragment_values()]

    def tuples_fitting(self, bits: float) -> int:
        """How many tuples of one run fit in a packet of at most ``bits`` bits."""
        if math.isinf(bits):
            return 1 << 62
        room = bits - self.header
        return max(0, int(room // self.tuple_bits)) if self.tuple_bits else 1 << 62

    def run_bits(self, count: int) -> int:
        return self.header + count * self.tuple_bits


def check_sizes(sizes: ItemSizes) -> None:
    """Reject budgets that can never carry a tuple or a policy value."""
    room = sizes.budget_bits - sizes.header
    if sizes.policy_params and room < sizes.encoding.value_bits:
        raise ValueError(
            f"channel.bits_per_slot: {int(sizes.budget_bits)} bits leave no room for one policy "
            f"value after the {sizes.header}-bit header"
        )
    if sizes.tuple_values and room < sizes.tuple_bits:
        raise ValueError(
            f"channel.bits_per_slot: {int(sizes.budget_bits)} bits cannot carry one "
            f"{sizes.tuple_bits}-bit tuple after the {sizes.header}-bit header"
        )
