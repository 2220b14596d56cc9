"""Training variance of learning curves, in the three senses the paper's words can take.

The paper says 3DPG has "higher training variance" without defining it. Over a plateau
(the epochs from ``start`` on) of the per-epoch train reward of several seeds of one config:

- ``across_seed_std``: at each epoch, the std over seeds of the *unsmoothed* reward;
  averaged over the plateau's epochs. How far apart the seeds are, epoch by epoch.
- ``within_seed_std``: per seed, the std of the reward around its centred rolling mean
  (``window`` epochs); averaged over seeds. How much one run jitters from epoch to epoch.
- ``band_std``: at each epoch, the std over seeds of each seed's trailing rolling mean
  (``window`` epochs, the reports' smoothed band); averaged over the plateau.
- ``final_std``: the std over seeds of each seed's mean reward over the plateau.

Stds use ddof = 1; a config with one seed has NaN for the across-seed measures.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

__all__ = ["epochs_to_reach", "speed_table", "variance_metrics", "variance_table"]


def _wide(epochs: pd.DataFrame, col: str) -> pd.DataFrame:
    """epoch x run table of ``col``."""
    return epochs.pivot_table(index="epoch", columns="run", values=col).sort_index()


def variance_metrics(
    epochs: pd.DataFrame, window: int, start: int, col: str = "reward"
) -> dict[str, float]:
    """The measures of the module docstring for one config's runs (columns run, epoch, col)."""
    if window < 1:
        raise ValueError(f"window: must be >= 1, got {window}")
    wide = _wide(epochs, col)
    if wide.empty:
        nan = float("nan")
        return {"across_seed_std": nan, "within_seed_std": nan, "band_std": nan, "final_std": nan}
    plateau = wide.index >= start
    many = wide.shape[1] > 1
    centred = wide.rolling(window, center=True, min_periods=1).mean()
    trailing = wide.rolling(window, min_periods=1).mean()
    resid = (wide - centred)[plateau]
    return {
        "across_seed_std": float(wide[plateau].std(axis=1, ddof=1).mean()) if many else np.nan,
        "within_seed_std": float(resid.std(axis=0, ddof=1).mean()),
        "band_std": float(trailing[plateau].std(axis=1, ddof=1).mean()) if many else np.nan,
        "final_std": float(wide[plateau].mean(axis=0).std(ddof=1)) if many else np.nan,
    }


def variance_table(
    epochs: pd.DataFrame, window: int, start: int, labels: list[str] | None = None
) -> pd.DataFrame:
    """One row per label (columns label, run, epoch, reward): its :func:`variance_metrics`."""
    labels = labels if labels is not None else list(dict.fromkeys(epochs["label"]))
    rows = []
    for label in labels:
        g = epochs[epochs["label"] == label]
        rows.append({"label": label, **variance_metrics(g, window, start)})
    return pd.DataFrame(rows)


def epochs_to_reach(epochs: pd.DataFrame, window: int, level: float, col: str = "reward") -> float:
    """The first epoch at which the seed mean of the ``window``-epoch trailing mean reward
    (the reports' smoothed curve) reaches ``level``; NaN if it never does. How fast a
    config learns, read on the curve the figures draw (the paper's "faster")."""
    wide = _wide(epochs, col)
    if wide.empty:
        return float("nan")
    curve = wide.rolling(window, min_periods=1).mean().mean(axis=1)
    hit = curve.index[curve.to_numpy() >= level]
    return float(hit[0]) if len(hit) else float("nan")


def speed_table(
    epochs: pd.DataFrame, window: int, levels: dict[str, float], labels: list[str]
) -> pd.DataFrame:
    """One row per label: the epoch its smoothed seed-mean curve first reaches each level."""
    rows = []
    for label in labels:
        g = epochs[epochs["label"] == label]
        row: dict[str, object] = {"label": label}
        for name, level in levels.items():
            row[f"{name} ({level:.3f})"] = epochs_to_reach(g, window, level)
        rows.append(row)
    return pd.DataFrame(rows)
