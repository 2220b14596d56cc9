"""Reading runs against a swept numeric key: the axis chosen, series, references, stats."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from cosim.analytics import against_axis, shared_prefix, swept_axis

KEYS = ["network.schedule.kind", "network.channel.p", "network.schedule.policy_share"]


def _runs() -> pd.DataFrame:
    rows = []
    for p, lam in ((0.0498, "e^-3"), (0.0183, "e^-4")):
        for share in (0.1, 0.5, 0.9):
            for seed in (0, 1):
                rows.append(
                    {
                        "run": f"share,p={lam},policy_share={share}/seed_{seed}",
                        "label": f"share,p={lam},policy_share={share}",
                        "seed": seed,
                        "network.schedule.kind": "share",
                        "network.channel.p": p,
                        "network.schedule.policy_share": share,
                        "reward": 10 * p + share + seed,  # seeds 0 and 1: std 1/sqrt(2)
                    }
                )
        for seed in (0, 1):
            rows.append(
                {
                    "run": f"alternate,lambda={lam}/seed_{seed}",
                    "label": f"alternate,lambda={lam}",
                    "seed": seed,
                    "network.schedule.kind": "alternate",
                    "network.channel.p": p,
                    "network.schedule.policy_share": None,
                    "reward": 5.0 + seed,
                }
            )
    return pd.DataFrame(rows)


def _sets(runs: pd.DataFrame) -> pd.DataFrame:
    """What the configs set: the grid's two keys on the share runs, p on the references."""
    share = runs["network.schedule.kind"] == "share"
    return pd.DataFrame(
        {
            "network.channel.p": True,
            "network.schedule.kind": ~share,
            "network.schedule.policy_share": share,
        },
        index=runs.index,
    )


def test_the_axis_is_the_numeric_key_with_the_most_values() -> None:
    runs = _runs()
    sets = _sets(runs)
    assert swept_axis(runs, sets) == "network.schedule.policy_share"
    # two values of p are not an axis; strings and booleans never are
    assert swept_axis(runs, sets[["network.channel.p", "network.schedule.kind"]]) is None
    flags = pd.DataFrame({"k": [True, False, True]})
    assert swept_axis(flags, pd.DataFrame({"k": [True] * 3}), least=2) is None
    assert swept_axis(runs, sets[["network.channel.p"]], least=2) == "network.channel.p"


def test_a_key_counts_only_on_the_runs_that_set_it() -> None:
    """A config outside the grid that leaves a key at another value adds no axis value."""
    runs = _runs()
    runs.loc[runs["label"].str.startswith("alternate"), "network.schedule.policy_share"] = 0.3
    sets = _sets(runs)
    assert swept_axis(runs, sets) == "network.schedule.policy_share"
    assert swept_axis(runs, sets, least=4) is None  # 0.1, 0.5, 0.9: the 0.3 is not set
    t = against_axis(
        runs,
        "network.schedule.policy_share",
        KEYS,
        ["reward"],
        sets["network.schedule.policy_share"],
    )
    assert sorted(t["value"].dropna().unique()) == [0.1, 0.5, 0.9]
    assert t["value"].isna().sum() == 2  # the alternate configs stay references


def test_series_values_and_references() -> None:
    t = against_axis(_runs(), "network.schedule.policy_share", KEYS, ["reward", "missing"])
    assert set(t["metric"]) == {"reward"}  # a metric the runs lack is left out
    grid = t[t["value"].notna()]
    assert list(dict.fromkeys(grid["series"])) == ["share,p=e^-3", "share,p=e^-4"]
    row = grid[(grid["series"] == "share,p=e^-4") & (grid["value"] == 0.5)].iloc[0]
    assert row["mean"] == pytest.approx(10 * 0.0183 + 0.5 + 0.5)
    assert row["std"] == pytest.approx(1 / math.sqrt(2)) and row["n"] == 2
    assert row["labels"] == "share,p=e^-4,policy_share=0.5"
    refs = t[t["value"].isna()].set_index("series")
    assert list(refs.index) == ["alternate,lambda=e^-3", "alternate,lambda=e^-4"]
    # each reference is matched to the series of its own lambda
    assert refs.loc["alternate,lambda=e^-4", "of"] == "share,p=e^-4"
    assert refs.loc["alternate,lambda=e^-3", "mean"] == pytest.approx(5.5)


def test_one_config_per_series_is_named_without_the_axis_and_nan_is_skipped() -> None:
    runs = _runs()
    runs = runs[runs["seed"] == 0].copy()
    runs.loc[runs.index[0], "reward"] = np.nan  # a run without the figure
    t = against_axis(runs, "network.schedule.policy_share", KEYS, ["reward"])
    first = t[(t["series"] == "share,p=e^-3") & (t["value"] == 0.1)].iloc[0]
    assert first["n"] == 0 and np.isnan(first["mean"])
    assert np.isnan(t["std"]).all()  # one seed: no spread
    solo = runs[runs["label"].str.startswith("share,p=e^-4")].assign(label="x")
    named = against_axis(solo, "network.schedule.policy_share", KEYS, ["reward"])
    assert set(named["series"]) == {"x"}


def test_shared_prefix() -> None:
    assert shared_prefix(["d4,line,e^-1", "d4,grid"]) == "d4"
    assert shared_prefix(["a", "b"]) == "" and shared_prefix(["a,b"]) == "a,b"


def test_series_that_share_a_prefix_keep_apart() -> None:
    """Configs, not the grid, set the axis: every series' labels start alike."""
    rows = []
    for config, lr in (("lr,a", 0.1), ("lr,b", 0.2), ("lr,c", 0.3)):
        for p in (0.1, 0.5):
            rows.append(
                {"label": f"{config},p={p}", "learner.lr": lr, "network.channel.p": p, "r": p}
            )
    runs = pd.DataFrame(rows)
    t = against_axis(runs, "learner.lr", ["learner.lr", "network.channel.p"], ["r"])
    assert t.groupby("series")["value"].nunique().eq(3).all()  # no zigzag of two series
    assert len(set(t["series"])) == 2 and len(t) == 6
