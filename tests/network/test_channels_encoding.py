"""The project's encoding: the paper's counts (3 packets, 33 tuples) and fragmentation laws."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from channels.config import EncodingConfig
from channels.encoding import ItemSizes, check_sizes


def paper_sizes(value: str = "float32") -> ItemSizes:
    # actor 6-64-8-2: 6*64+64 + 64*8+8 + 8*2+2 = 986 parameters; tuple (s, a, s') = 2*6+2 values
    assert 6 * 64 + 64 + 64 * 8 + 8 + 8 * 2 + 2 == 986
    return ItemSizes(986, 2 * 6 + 2, EncodingConfig(value=value, header_bits=64), 15000.0)


def test_paper_encoding_three_packets_and_33_tuples() -> None:
    sz = paper_sizes()
    assert sz.fragment_values() == [466, 466, 54]
    assert len(sz.fragment_bits()) == 3  # "at least 3 successive successful communication events"
    assert all(b <= 15000 for b in sz.fragment_bits())
    assert sz.fragment_bits()[0] == 64 + 466 * 32
    assert sz.tuple_bits == 14 * 32 == 448
    assert sz.tuples_fitting(15000) == 33  # "at least 33 local tuples"
    assert sz.run_bits(33) <= 15000 < sz.run_bits(34)


def test_paper_encoding_float16() -> None:
    sz = paper_sizes("float16")
    assert len(sz.fragment_values()) == 2
    assert sz.tuples_fitting(15000) == 66


def test_defaults_match_the_paper() -> None:
    enc = EncodingConfig()
    assert (enc.value, enc.header_bits, enc.value_bits) == ("float32", 64, 32)


def test_infinite_budget_is_one_fragment_and_unbounded_tuples() -> None:
    sz = ItemSizes(986, 14, EncodingConfig(), math.inf)
    assert sz.fragment_values() == [986]
    assert sz.tuples_fitting(math.inf) >= 1 << 40
    assert ItemSizes(0, 14, EncodingConfig(), 1000.0).fragment_values() == []


def test_check_sizes_rejects_budgets_that_carry_nothing() -> None:
    with pytest.raises(ValueError, match=r"^channel\.bits_per_slot: .*one policy value"):
        check_sizes(ItemSizes(10, 0, EncodingConfig(), 64 + 31.0))
    with pytest.raises(ValueError, match=r"^channel\.bits_per_slot: .*448-bit tuple"):
        check_sizes(ItemSizes(10, 14, EncodingConfig(), 64 + 447.0))
    check_sizes(ItemSizes(10, 14, EncodingConfig(), 64 + 448.0))  # exactly one tuple: fine


@settings(max_examples=300, deadline=None)
@given(
    params=st.integers(1, 5000),
    header=st.integers(0, 256),
    value=st.sampled_from(["float32", "float16"]),
    extra=st.integers(0, 20000),
)
def test_fragments_cover_the_vector_and_fit_the_budget(
    params: int, header: int, value: str, extra: int
) -> None:
    enc = EncodingConfig(value=value, header_bits=header)
    budget = header + enc.value_bits + extra  # room for at least one value
    sz = ItemSizes(params, 0, enc, float(budget))
    vals = sz.fragment_values()
    bits = sz.fragment_bits()
    assert sum(vals) == params
    assert all(v >= 1 for v in vals)
    assert all(b <= budget for b in bits)
    assert bits == [header + v * enc.value_bits for v in vals]
    per = (budget - header) // enc.value_bits
    assert all(v == per for v in vals[:-1])  # all full except maybe the last
    assert len(vals) == math.ceil(params / per)  # no more packets than needed
    # a fragment one value larger would not fit: the cut is as coarse as the budget allows
    assert header + (per + 1) * enc.value_bits > budget


@settings(max_examples=200, deadline=None)
@given(
    tuple_values=st.integers(1, 40),
    header=st.integers(0, 128),
    bits=st.integers(0, 30000),
)
def test_tuples_fitting_is_the_largest_run_that_fits(
    tuple_values: int, header: int, bits: int
) -> None:
    sz = ItemSizes(0, tuple_values, EncodingConfig(header_bits=header), 30000.0)
    k = sz.tuples_fitting(bits)
    if bits < header + sz.tuple_bits:
        assert k == 0
    else:
        assert sz.run_bits(k) <= bits < sz.run_bits(k + 1)
