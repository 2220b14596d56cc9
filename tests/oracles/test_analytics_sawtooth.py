"""AoI analytics on hand-made sawtooth records: exact numbers, and agreement with expand."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from channels.aoi import AOI_KINDS, DATA_AGE, POLICY_AGE, AoiLog
from cosim.analytics import aoi_frame, aoi_summary, ccdf, expand, segments

STEPS = 10


def sawtooth() -> pd.DataFrame:
    log = AoiLog()
    # series A (receiver 0, origin 1, policy): nothing before step 2
    log.add(2, 0, 1, POLICY_AGE, 1)
    log.add(5, 0, 1, POLICY_AGE, 4)
    log.add(5, 0, 1, POLICY_AGE, 5)  # two deliveries in one step: the last one counts
    log.add(8, 0, 1, POLICY_AGE, 6)
    # series B (receiver 1, origin 0, data): one record at step 0, never refreshed
    log.add(0, 1, 0, DATA_AGE, 0)
    return aoi_frame(log)


# series A per-step ages from step 2 on: 1 2 3 | 0 1 2 | 2 3
A_AGES = np.array([1, 2, 3, 0, 1, 2, 2, 3], dtype=float)
B_AGES = np.arange(STEPS, dtype=float)


def test_frame_dedupes_and_types() -> None:
    df = sawtooth()
    assert list(df.columns) == ["step", "receiver", "origin", "kind", "ref"]
    assert list(df["kind"].cat.categories) == list(AOI_KINDS)
    a = df[(df["receiver"] == 0)]
    assert list(zip(a["step"], a["ref"], strict=True)) == [(2, 1), (5, 5), (8, 6)]
    assert len(df) == 4


def test_expand_exact() -> None:
    e = expand(sawtooth(), STEPS)
    assert e.index.name == "step" and len(e) == STEPS
    a = e[(0, 1, "policy")].to_numpy()
    assert np.isnan(a[:2]).all()
    np.testing.assert_array_equal(a[2:], A_AGES)
    np.testing.assert_array_equal(e[(1, 0, "data")].to_numpy(), B_AGES)


def test_segments_exact() -> None:
    seg = segments(sawtooth(), STEPS)
    a = seg[seg["receiver"] == 0]
    assert list(zip(a["step"], a["end"], a["lo"], a["hi"], a["updated"], strict=True)) == [
        (2, 5, 1, 3, True),
        (5, 8, 0, 2, True),
        (8, 10, 2, 3, False),
    ]


def test_summary_exact() -> None:
    s = aoi_summary(sawtooth(), STEPS).set_index(["receiver", "origin", "kind"])
    a = s.loc[(0, 1, "policy")]
    assert a["mean"] == pytest.approx(14 / 8)
    assert a["peak_mean"] == pytest.approx((3 + 2) / 2)  # ages just before each refresh
    assert a["max"] == 3 and a["steps"] == 8
    assert a["p99"] == 3
    assert a["m1"] == pytest.approx(14 / 8)
    assert a["m2"] == pytest.approx((1 + 4 + 9 + 0 + 1 + 4 + 4 + 9) / 8)
    assert a["m3"] == pytest.approx((1 + 8 + 27 + 0 + 1 + 8 + 8 + 27) / 8)
    b = s.loc[(1, 0, "data")]
    assert b["mean"] == pytest.approx(4.5) and b["max"] == 9 and b["steps"] == 10
    assert b["peak_mean"] == 9  # never refreshed: the peak is the running maximum
    assert b["m2"] == pytest.approx(sum(x * x for x in range(10)) / 10)


def test_ccdf_exact() -> None:
    c = ccdf(sawtooth(), STEPS)
    a = c[c["receiver"] == 0]
    assert list(a["x"]) == [0, 1, 2, 3]
    np.testing.assert_allclose(a["p"], [7 / 8, 5 / 8, 2 / 8, 0])
    b = c[(c["receiver"] == 1)]
    np.testing.assert_allclose(b["p"], [(9 - x) / 10 for x in range(10)])
    g = ccdf(sawtooth(), STEPS, xs=[0, 2, 50])
    np.testing.assert_allclose(g[g["receiver"] == 0]["p"], [7 / 8, 2 / 8, 0])


def test_p99_is_a_quantile_not_the_max() -> None:
    log = AoiLog()
    log.add(0, 0, 1, POLICY_AGE, 0)  # ages 0..199
    s = aoi_summary(aoi_frame(log), 200).iloc[0]
    # smallest x with P(age > x) <= 1 %: 2 of 200 steps have age > 197
    assert s["p99"] == 197 and s["max"] == 199


def test_empty_log() -> None:
    df = aoi_frame(AoiLog())
    assert aoi_summary(df, 10).empty and ccdf(df, 10).empty and expand(df, 10).shape == (10, 0)


def test_records_at_or_after_the_end_are_ignored() -> None:
    log = AoiLog()
    log.add(0, 0, 1, POLICY_AGE, 0)
    log.add(10, 0, 1, POLICY_AGE, 10)  # at step == steps: outside the run
    s = aoi_summary(aoi_frame(log), 10).iloc[0]
    assert s["steps"] == 10 and s["mean"] == pytest.approx(4.5) and s["peak_mean"] == 9


@st.composite
def random_series(draw: st.DrawFn) -> tuple[pd.DataFrame, int]:
    steps = draw(st.integers(5, 80))
    log = AoiLog()
    for receiver, origin in ((0, 1), (1, 0), (2, -1)):
        starts = sorted(draw(st.sets(st.integers(0, steps - 1), min_size=1, max_size=10)))
        ref = -1
        for t in starts:
            ref = draw(st.integers(max(ref, 0) if ref >= 0 else 0, t))  # fresh enough, monotone
            log.add(t, receiver, origin, POLICY_AGE if origin >= 0 else 2, ref)
    return aoi_frame(log), steps


@settings(max_examples=35, deadline=None)
@given(random_series())
def test_summary_and_ccdf_agree_with_expand(case: tuple[pd.DataFrame, int]) -> None:
    df, steps = case
    e = expand(df, steps)
    s = aoi_summary(df, steps).set_index(["receiver", "origin", "kind"])
    groups = {
        k: g for k, g in ccdf(df, steps).groupby(["receiver", "origin", "kind"], observed=True)
    }
    for key in e.columns:
        ages = e[key].to_numpy()
        ages = ages[~np.isnan(ages)]
        row = s.loc[key]
        assert row["steps"] == len(ages)
        assert row["mean"] == pytest.approx(ages.mean())
        for q in (1, 2, 3):
            assert row[f"m{q}"] == pytest.approx((ages**q).mean())
        assert row["max"] == ages.max()
        # p99: smallest integer x with P(age > x) <= 0.01
        xs = np.arange(ages.min() - 1, ages.max() + 1)
        want = min(x for x in xs if (ages > x).mean() <= 0.01 + 1e-12)
        assert row["p99"] == want
        sub = groups[key]
        want_p = [(ages > x).mean() for x in sub["x"]]
        np.testing.assert_allclose(sub["p"].to_numpy(), want_p)
        assert list(sub["x"]) == list(range(int(ages.max()) + 1))
