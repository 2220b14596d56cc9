"""AoI analytics on the compact sawtooth records (pandas at the edge, numpy inside).

An AoI table has one row per change: ``step, receiver, origin, kind, ref``; within a
series (receiver, origin, kind) the age at step n is ``n - ref`` of the last row with
``step <= n``. Before a series' first row nothing has arrived and the age is undefined
(NaN in expansions, left out of statistics). Ages are time averages over steps, never
averages over deliveries.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
import pandas as pd

from channels.aoi import AOI_KINDS, AoiLog

SERIES = ["receiver", "origin", "kind"]


def aoi_frame(log: AoiLog) -> pd.DataFrame:
    """The network's change records as a tidy DataFrame (``kind`` as a category)."""
    c = log.columns()
    df = pd.DataFrame(
        {
            "step": np.asarray(c["step"], dtype=np.int64),
            "receiver": np.asarray(c["receiver"], dtype=np.int32),
            "origin": np.asarray(c["origin"], dtype=np.int32),
            "kind": pd.Categorical.from_codes(
                np.asarray(c["kind"], dtype=np.int8), list(AOI_KINDS)
            ),
            "ref": np.asarray(c["ref"], dtype=np.int64),
        }
    )
    return _dedupe_steps(df)


def _dedupe_steps(df: pd.DataFrame) -> pd.DataFrame:
    """Keep the last record of a series within one step (several deliveries per step)."""
    if df.empty:
        return df
    df = df.sort_values(["receiver", "origin", "kind", "step"], kind="stable")
    last = ~df.duplicated(subset=["receiver", "origin", "kind", "step"], keep="last")
    return df[last].reset_index(drop=True)


def segments(df: pd.DataFrame, steps: int) -> pd.DataFrame:
    """Each record becomes a segment ``[start, end)`` of steps with ages ``lo..hi``."""
    df = _dedupe_steps(df)
    if df.empty:
        return df.assign(
            end=pd.Series(dtype=np.int64),
            lo=pd.Series(dtype=np.int64),
            hi=pd.Series(dtype=np.int64),
            updated=pd.Series(dtype=bool),
        )
    start = df["step"].to_numpy()
    nxt = np.empty_like(start)
    nxt[:-1] = start[1:]
    same = np.zeros(len(df), dtype=bool)
    keys = df[SERIES].to_numpy()
    same[:-1] = (keys[:-1] == keys[1:]).all(axis=1)
    end = np.where(same, nxt, steps)
    ref = df["ref"].to_numpy()
    out = df.assign(end=end, lo=start - ref, hi=end - 1 - ref, updated=same)
    return out[out["end"] > out["step"]].reset_index(drop=True)


def expand(df: pd.DataFrame, steps: int) -> pd.DataFrame:
    """Per-step ages, one column per series: index = step, columns = (receiver, origin, kind)."""
    out = {}
    for key, g in _dedupe_steps(df).groupby(SERIES, observed=True, sort=True):
        ages = np.full(steps, np.nan)
        st = g["step"].to_numpy()
        ref = g["ref"].to_numpy()
        n = np.arange(steps)
        idx = np.searchsorted(st, n, side="right") - 1
        ok = idx >= 0
        ages[ok] = n[ok] - ref[idx[ok]]
        out[key] = ages
    frame = pd.DataFrame(out, index=pd.RangeIndex(steps, name="step"))
    if len(frame.columns):
        frame.columns = pd.MultiIndex.from_tuples(frame.columns, names=SERIES)
    return frame


def _exceed(lo: np.ndarray, hi: np.ndarray, x: float) -> float:
    """Number of steps with age > x over segments with ages lo..hi (inclusive)."""
    first = np.maximum(lo, np.floor(x) + 1)
    return float(np.clip(hi - first + 1, 0, None).sum())


def _quantile(lo: np.ndarray, hi: np.ndarray, q: float) -> float:
    total = float((hi - lo + 1).sum())
    target = (1.0 - q) * total
    a, b = int(lo.min()) - 1, int(hi.max())
    while b - a > 1:  # smallest x with count(age > x) <= target
        mid = (a + b) // 2
        if _exceed(lo, hi, mid) <= target:
            b = mid
        else:
            a = mid
    return float(b)


def series_stats(seg: pd.DataFrame, moments: Iterable[int] = (1, 2, 3)) -> dict[str, float]:
    lo = seg["lo"].to_numpy(dtype=np.float64)
    hi = seg["hi"].to_numpy(dtype=np.float64)
    length = hi - lo + 1
    total = length.sum()
    mean = float(((lo + hi) * length / 2.0).sum() / total)
    peaks = hi[seg["updated"].to_numpy()]
    out = {
        "mean": mean,
        "peak_mean": float(peaks.mean()) if len(peaks) else float(hi.max()),
        "p99": _quantile(lo, hi, 0.99),
        "max": float(hi.max()),
        "steps": float(total),
    }
    for q in moments:
        # sum_{a=lo}^{hi} a^q via integer power sums, exact for q <= 3
        out[f"m{q}"] = float(_power_sum(lo, hi, q).sum() / total)
    return out


def _power_sum(lo: np.ndarray, hi: np.ndarray, q: int) -> np.ndarray:
    def s(n: np.ndarray) -> np.ndarray:  # sum_{a=0}^{n} a^q
        if q == 1:
            return n * (n + 1) / 2
        if q == 2:
            return n * (n + 1) * (2 * n + 1) / 6
        if q == 3:
            return (n * (n + 1) / 2) ** 2
        raise ValueError(f"moments: q = {q} not supported (1..3)")

    return s(hi) - s(lo - 1)


def aoi_summary(df: pd.DataFrame, steps: int) -> pd.DataFrame:
    """Time-average, mean peak, p99, max and moments E[tau^q] per series."""
    seg = segments(df, steps)
    rows = []
    for (r, o, k), g in seg.groupby(SERIES, observed=True, sort=True):
        rows.append({"receiver": int(r), "origin": int(o), "kind": str(k), **series_stats(g)})
    return pd.DataFrame(
        rows,
        columns=[
            "receiver",
            "origin",
            "kind",
            "mean",
            "peak_mean",
            "p99",
            "max",
            "steps",
            "m1",
            "m2",
            "m3",
        ],
    )


def ccdf(df: pd.DataFrame, steps: int, xs: Iterable[int] | None = None) -> pd.DataFrame:
    """P(age > x) per series (time fraction), on a grid of x (default 0..max age)."""
    seg = segments(df, steps)
    rows = []
    for (r, o, k), g in seg.groupby(SERIES, observed=True, sort=True):
        lo = g["lo"].to_numpy(dtype=np.float64)
        hi = g["hi"].to_numpy(dtype=np.float64)
        total = float((hi - lo + 1).sum())
        grid = np.arange(int(hi.max()) + 1) if xs is None else np.asarray(list(xs))
        for x in grid:
            rows.append(
                {
                    "receiver": int(r),
                    "origin": int(o),
                    "kind": str(k),
                    "x": int(x),
                    "p": _exceed(lo, hi, x) / total,
                }
            )
    return pd.DataFrame(rows, columns=["receiver", "origin", "kind", "x", "p"])


HOP_COLUMNS = ["label", "kind", "hops", "mean", "std", "pairs", "runs", "reference"]


def pair_hops(config: dict, n_agents: int) -> np.ndarray:
    """``[D, D]`` hops between agents as a run's network carries traffic: the topology's
    shortest paths, except that the ideal channel is a central bus (every pair one hop)."""
    from channels.config import topology
    from channels.topology import hop_distances
    from cosim.scenario import upgrade_stored

    net = config.get("network") or {}
    if (net.get("channel") or {}).get("kind") == "ideal":
        return np.ones((n_agents, n_agents), dtype=np.int64) - np.eye(n_agents, dtype=np.int64)
    topo = dict((upgrade_stored({"network": net})["network"]).get("topology") or {})
    if "edges" in topo:
        topo["edges"] = tuple(tuple(e) for e in topo["edges"])
    return hop_distances(topology(**topo))


def flooding_reference(hops: np.ndarray, config: dict) -> np.ndarray:
    """The mean policy age at ``hops`` hops from a lone flooding source on a line of
    Bernoulli(p) channels, one fragment per policy and one slot per step: hops / p - 1
    (derived and tested in ``tests/oracles/test_netrun_closed_forms.py``). A lower reference
    for real runs, where every agent floods and a policy takes several fragments; NaN
    where the run's channel is not Bernoulli or a step is not one slot. A propagation
    delay of D slots adds D per hop."""
    net = config.get("network") or {}
    channel = net.get("channel") or {}
    out = np.full(np.shape(hops), np.nan)
    if channel.get("kind") == "bernoulli" and int(net.get("slots_per_step", 1)) == 1:
        h = np.asarray(hops, dtype=np.float64)
        out = h / float(channel["p"]) - 1.0 + h * float(net.get("delay_slots", 0))
    return out


def aoi_by_hops(
    summary: pd.DataFrame, hops: dict[str, np.ndarray], references: dict
) -> pd.DataFrame:
    """Time-average AoI of the policy and data series against the hop distance between
    receiver and origin, per config label (``summary``: a sweep's tidy AoI summary with
    ``run`` and ``label``; ``hops``: per run id, its :func:`pair_hops`; ``references``: per
    run id, a function of hops giving the policy reference, or None).

    ``mean`` is the mean over the label's runs of each run's mean over its pairs at that
    distance, ``std`` the spread of those run means (NaN for one run); ``reference`` the
    policy reference (the mean over runs where it is defined)."""
    rows = summary[summary["kind"].astype(str).isin(["policy", "data"])]
    rows = rows[(rows["origin"] >= 0) & (rows["origin"] != rows["receiver"])]
    if rows.empty:
        return pd.DataFrame(columns=HOP_COLUMNS)
    parts = []
    for run, g in rows.groupby("run", sort=False):
        h = hops[run][g["receiver"].to_numpy(), g["origin"].to_numpy()]
        g = g.assign(hops=h)
        ref = references.get(run)
        g = g.assign(reference=ref(h) if ref is not None else np.nan)
        parts.append(g[g["hops"] > 0])
    tidy = pd.concat(parts, ignore_index=True)
    per_run = (
        tidy.groupby(["label", "kind", "hops", "run"], observed=True, sort=False)
        .agg(mean=("mean", "mean"), pairs=("mean", "size"), reference=("reference", "mean"))
        .reset_index()
    )
    out = (
        per_run.groupby(["label", "kind", "hops"], observed=True, sort=False)
        .agg(
            mean=("mean", "mean"),
            std=("mean", "std"),
            pairs=("pairs", "sum"),
            runs=("run", "nunique"),
            reference=("reference", "mean"),
        )
        .reset_index()
    )
    out.loc[out["kind"].astype(str) != "policy", "reference"] = np.nan
    out["kind"] = out["kind"].astype(str)
    return out.sort_values(["label", "kind", "hops"], kind="stable")[HOP_COLUMNS].reset_index(
        drop=True
    )


def swept_axis(runs: pd.DataFrame, sets: pd.DataFrame, least: int = 3) -> str | None:
    """The swept key to read results against: among the keys some runs' configs set
    (``sets``: one boolean column per key, one row per run, aligned with ``runs``), the one
    whose setting runs hold the most distinct numbers in ``runs`` (at least ``least``; the
    first such column on a tie), else None. A key only some configs set, or set to its
    default elsewhere, is read on the runs that set it."""
    best, count = None, least - 1
    for key in sets.columns:
        if key not in runs:
            continue
        values = [v for v in runs.loc[sets[key].to_numpy(bool), key] if _is_number(v)]
        n = len(set(values))
        if n > count:
            best, count = key, n
    return best


def _is_number(v: object) -> bool:
    return (
        isinstance(v, int | float | np.integer | np.floating)
        and not isinstance(v, bool | np.bool_)
        and not np.isnan(float(v))
    )


def against_axis(
    runs: pd.DataFrame,
    axis: str,
    keys: Iterable[str],
    metrics: Iterable[str],
    on: pd.Series | None = None,
) -> pd.DataFrame:
    """Per-run ``metrics`` (columns of ``runs``, one row per run) read against the swept
    ``axis``: one row per (series, axis value, metric) with the mean, std and count over
    seeds. A series is one combination of the other swept ``keys`` among the runs that set
    ``axis``; runs that do not set it (``on`` False; default: those without a number
    there), configs outside the grid, are references, one series per label with
    ``value`` NaN, matched to the series whose keys they share (``of``: that series, else
    empty)."""
    others = [k for k in keys if k != axis and k in runs]
    numeric = np.array([_is_number(v) for v in runs[axis]], dtype=bool)
    mask = numeric if on is None else numeric & np.asarray(on, dtype=bool)
    on = runs[mask]
    varying = [k for k in others if on[k].astype(str).nunique() > 1]

    def combo(row: pd.Series) -> tuple[str, ...]:
        return tuple(str(row[k]) for k in varying)

    combos = on.apply(combo, axis=1) if len(on) else pd.Series(dtype=object)
    axis_part = axis.rsplit(".", 1)[-1] + "="
    names = {}
    for c in dict.fromkeys(combos):
        g = on[combos == c]
        labels = [
            ",".join(t for t in str(lb).split(",") if not t.startswith(axis_part))
            for lb in dict.fromkeys(g["label"])
        ]
        first = g.iloc[0]
        fallback = ",".join(f"{k.rsplit('.', 1)[-1]}={_short(first[k])}" for k in varying)
        name = shared_prefix(labels) or fallback or "all"
        if name in names.values():  # configs, not the grid, set the axis: prefixes repeat
            name = f"{name} ({fallback})" if fallback and fallback != name else name
        while name in names.values():
            name += "'"
        names[c] = name
    rows = []
    for metric in metrics:
        if metric not in runs or runs[metric].isna().all():
            continue
        for c, g in on.groupby(combos, sort=False):
            for value, h in g.groupby(axis, sort=True):
                labels = list(h["label"])
                rows.append(_stats(h[metric], names[c], float(value), metric, "", labels))
        for label, h in runs.drop(on.index).groupby("label", sort=False):
            of = names.get(combo(h.iloc[0]), "")
            rows.append(_stats(h[metric], str(label), float("nan"), metric, of, [label]))
    return pd.DataFrame(
        rows, columns=["series", "value", "metric", "mean", "std", "n", "of", "labels"]
    )


def shared_prefix(labels: Iterable[str]) -> str:
    """The leading comma-separated parts a set of config labels share (``d4`` for
    ``d4,centralized`` and ``d4,line``), or an empty string."""
    parts = [label.split(",") for label in labels]
    common = []
    for tokens in zip(*parts, strict=False):
        if len(set(tokens)) != 1:
            break
        common.append(tokens[0])
    return ",".join(common)


def _short(v: object) -> str:
    return f"{v:.4g}" if _is_number(v) else str(v)


def _stats(
    x: pd.Series, series: str, value: float, metric: str, of: str, labels: list[str]
) -> dict[str, object]:
    x = x.dropna()
    return {
        "series": series,
        "value": value,
        "metric": metric,
        "mean": float(x.mean()) if len(x) else float("nan"),
        "std": float(x.std(ddof=1)) if len(x) > 1 else float("nan"),
        "n": len(x),
        "of": of,
        "labels": ";".join(dict.fromkeys(labels)),
    }
