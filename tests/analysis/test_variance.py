"""Training-variance measures against a hand-computed example."""

from __future__ import annotations

import math

import pandas as pd
import pytest

from cosim.variance import variance_metrics, variance_table


def _epochs() -> pd.DataFrame:
    rows = []
    for run, rewards in (("a", [1, 2, 3, 4]), ("b", [2, 2, 2, 6])):
        rows += [{"run": run, "label": "x", "epoch": e, "reward": r} for e, r in enumerate(rewards)]
    return pd.DataFrame(rows)


def test_hand_computed_example() -> None:
    """Window 3, plateau = epochs 2 and 3.

    across: std(3, 2) = 0.7071 and std(4, 6) = 1.4142 -> 1.0607.
    within: centred means a = 1.5 2 3 3.5, b = 2 2 3.333 4; plateau residuals a = 0, 0.5
    (std 0.3536), b = -1.333, 2 (std 2.3570) -> 1.3553.
    band: trailing means at epoch 2: a 2, b 2 (std 0); epoch 3: a 3, b 3.333 (std 0.2357)
    -> 0.1179. final: plateau means 3.5 and 4 -> std 0.3536.
    """
    m = variance_metrics(_epochs(), window=3, start=2)
    assert m["across_seed_std"] == pytest.approx((math.sqrt(0.5) + math.sqrt(2)) / 2)
    within_b = (2 + 4 / 3) / math.sqrt(2)
    assert m["within_seed_std"] == pytest.approx((0.5 / math.sqrt(2) + within_b) / 2)
    assert m["band_std"] == pytest.approx((1 / 3) / math.sqrt(2) / 2)
    assert m["final_std"] == pytest.approx(0.5 / math.sqrt(2))


def test_one_seed_has_no_across_seed_measures_and_a_table_row_per_label() -> None:
    ep = _epochs()
    one = variance_metrics(ep[ep["run"] == "a"], window=3, start=2)
    assert math.isnan(one["across_seed_std"]) and math.isnan(one["final_std"])
    assert one["within_seed_std"] == pytest.approx(0.5 / math.sqrt(2))
    ep2 = pd.concat([ep, ep.assign(label="y", run=ep["run"] + "2", reward=ep["reward"] * 2)])
    t = variance_table(ep2, window=3, start=2)
    assert list(t["label"]) == ["x", "y"]
    assert t.loc[1, "across_seed_std"] == pytest.approx(2 * t.loc[0, "across_seed_std"])


def test_bad_window() -> None:
    with pytest.raises(ValueError, match=r"^window: "):
        variance_metrics(_epochs(), window=0, start=0)


def test_epochs_to_reach_hand_computed() -> None:
    """Window 2: trailing means a = 1 1.5 2.5 3.5, b = 2 2 2 4; seed mean 1.5 1.75 2.25 3.75."""
    from cosim.variance import epochs_to_reach, speed_table

    ep = _epochs()
    assert epochs_to_reach(ep, 2, 1.5) == 0
    assert epochs_to_reach(ep, 2, 1.76) == 2
    assert epochs_to_reach(ep, 2, 3.75) == 3
    assert math.isnan(epochs_to_reach(ep, 2, 3.8))
    t = speed_table(ep, 2, {"low": 1.6, "high": 9.0}, ["x"])
    assert list(t.columns) == ["label", "low (1.600)", "high (9.000)"]
    assert t.iloc[0, 1] == 1 and math.isnan(t.iloc[0, 2])
