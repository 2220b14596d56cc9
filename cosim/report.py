"""``cosim report DIR``: the paper's figures and a summary table for a run or a sweep.

Writes into DIR/report (or ``out``): ``report.md`` (the table, then each figure or the
reason it was skipped), ``summary.csv`` (one row per config), ``runs.csv`` (one row per
run) and PNG figures: reward per epoch (the paper's "comparison with centralized
training" and "3DPG with communication"), eval reward, a snapshot of the policy AoI at
agent 1 (the paper's AoI figure), the policy AoI CCDF, data availability and speed.
A figure whose data the runs lack (network-only runs have no epochs) is skipped with a
line saying so, never an error. A "config" is a sweep label: one line per config, the
band across its seeds.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from cosim.analytics import expand
from cosim.configload import ConfigError
from cosim.outputs import write_text
from cosim.results import Sweep, age_counts, age_stats, ccdf_from_counts, load

AGENT = 0
"""The paper's agent 1 (agents are 0-indexed in the data)."""
OVER = 500
"""The AoI threshold of the table's P(AoI > 500) (the paper: "frequently over 500")."""
SNAPSHOT_STEPS = 3000
"""Steps shown in the AoI snapshot (the last ones of the run)."""
MAX_WINDOW = 25


class Skip(Exception):
    """A figure cannot be drawn from these runs; the message says why."""


@dataclass
class Data:
    """Everything the figures and the table read, gathered once."""

    sweep: Sweep
    epochs: pd.DataFrame
    runs: pd.DataFrame
    ages: dict[str, np.ndarray] = field(default_factory=dict)
    """Per label: policy-age counts pooled over receivers, origins and seeds."""

    @property
    def labels(self) -> list[str]:
        present = set(self.runs["label"]) if len(self.runs) else set()
        return [lb for lb in self.sweep.labels if lb in present]

    @property
    def window(self) -> int:
        """Rolling-mean window in epochs: about a tenth of the run, at most 25."""
        if self.epochs.empty:
            return 1
        n = int(self.epochs.groupby("run")["epoch"].count().max())
        return max(1, min(MAX_WINDOW, n // 10))


def gather(sw: Sweep) -> Data:
    data = Data(sw, sw.epochs(), sw.summaries())
    for e, run in sw.runs():
        aoi = run.aoi()
        c = age_counts(aoi[aoi["kind"].astype(str) == "policy"], run.steps)
        prev = data.ages.get(e.label, np.zeros(0, dtype=np.int64))
        n = max(len(prev), len(c))
        data.ages[e.label] = np.pad(prev, (0, n - len(prev))) + np.pad(c, (0, n - len(c)))
    return data


# ---------------------------------------------------------------------------- the table
def _final_train(ep: pd.DataFrame, window: int) -> pd.Series:
    """Per run: mean train reward over its last ``window`` epochs."""
    return ep.sort_values("epoch").groupby("run")["reward"].apply(lambda s: s.tail(window).mean())


def _final_eval(d: Data) -> pd.Series:
    """Per run: the summary's final evaluation, else the last evaluation in epochs."""
    out = {}
    for e, run in d.sweep.runs():
        v = run.summary.get("final_eval_reward")
        if v is None and "eval_reward" in d.epochs:
            evals = d.epochs.loc[d.epochs["run"] == e.id, "eval_reward"].dropna()
            v = evals.iloc[-1] if len(evals) else None
        out[e.id] = float("nan") if v is None else float(v)
    return pd.Series(out, dtype=float)


def summary_table(d: Data) -> pd.DataFrame:
    """One row per config: seeds, final rewards (mean, std over seeds), AoI, availability, speed."""
    runs = d.runs.set_index("run")
    train = _final_train(d.epochs, d.window) if not d.epochs.empty else pd.Series(dtype=float)
    evals = _final_eval(d)
    rows = []
    for label in d.labels:
        ids = runs.index[runs["label"] == label]
        tr = train.reindex(ids).dropna()
        ev = evals.reindex(ids).dropna()
        ages = age_stats(d.ages.get(label, np.zeros(0, dtype=np.int64)), OVER)
        row: dict[str, Any] = {"label": label, "n_seeds": len(ids)}
        for key in d.sweep.keys:
            row[key] = runs.loc[ids[0], key]
        row.update(
            {
                "final_train_reward": tr.mean() if len(tr) else np.nan,
                "final_train_reward_std": tr.std(ddof=1) if len(tr) > 1 else np.nan,
                "final_eval_reward": ev.mean() if len(ev) else np.nan,
                "final_eval_reward_std": ev.std(ddof=1) if len(ev) > 1 else np.nan,
                "policy_aoi_mean": ages["mean"],
                f"p_policy_aoi_gt_{OVER}": ages["p_over"],
                "availability": runs.loc[ids, "availability"].mean(),
                "wall_s": runs.loc[ids, "wall_s"].mean(),
                "steps_per_s": runs.loc[ids, "steps_per_s"].mean(),
            }
        )
        rows.append(row)
    return pd.DataFrame(rows)


def _num(v: Any, fmt: str) -> str:
    return "–" if v is None or (isinstance(v, float) and np.isnan(v)) else format(v, fmt)


def _pm(mean: float, std: float, fmt: str) -> str:
    if np.isnan(mean):
        return "–"
    return _num(mean, fmt) + ("" if np.isnan(std) else f" ± {_num(std, fmt)}")


def markdown_table(t: pd.DataFrame) -> list[str]:
    head = [
        "config",
        "seeds",
        "final train reward",
        "final eval reward",
        "mean policy AoI",
        f"P(AoI > {OVER})",
        "availability",
        "wall_s",
        "steps/s",
    ]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in t.to_dict("records"):
        cells = [
            r["label"].replace("|", "\\|"),
            str(r["n_seeds"]),
            _pm(r["final_train_reward"], r["final_train_reward_std"], ".4f"),
            _pm(r["final_eval_reward"], r["final_eval_reward_std"], ".4f"),
            _num(r["policy_aoi_mean"], ".1f"),
            _num(r[f"p_policy_aoi_gt_{OVER}"], ".4f"),
            _num(r["availability"], ".3f"),
            _num(r["wall_s"], ".2f"),
            _num(r["steps_per_s"], ".1f"),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return lines


# ---------------------------------------------------------------------------- figures
def _figure(rows: int = 1, cols: int = 1, size: tuple[float, float] = (7.0, 4.0)) -> Any:
    from matplotlib.figure import Figure  # lazily: the Agg canvas, no pyplot global state

    fig = Figure(figsize=size, layout="constrained")
    return fig, fig.subplots(rows, cols, squeeze=False)


def _save(fig: Any, path: Path) -> None:
    fig.savefig(path, dpi=110, format="png")


def _band(d: Data, col: str, smooth: int) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Per label: epoch, mean and std over seeds of ``col`` (each seed smoothed first)."""
    out = {}
    for label in d.labels:
        g = d.epochs[(d.epochs["label"] == label) & d.epochs[col].notna()]
        if g.empty:
            continue
        wide = g.pivot_table(index="epoch", columns="run", values=col).sort_index()
        if smooth > 1:
            wide = wide.rolling(smooth, min_periods=1).mean()
        std = wide.std(axis=1, ddof=1).fillna(0.0) if wide.shape[1] > 1 else wide.mean(axis=1) * 0
        out[label] = (wide.index.to_numpy(), wide.mean(axis=1).to_numpy(), std.to_numpy())
    return out


def _plot_band(d: Data, col: str, smooth: int, path: Path, ylabel: str) -> None:
    curves = _band(d, col, smooth)
    if not curves:
        raise Skip(f"no run has {col} values")
    fig, ax = _figure()
    for label, (x, m, s) in curves.items():
        (line,) = ax[0, 0].plot(x, m, label=label, lw=1.2)
        ax[0, 0].fill_between(x, m - s, m + s, color=line.get_color(), alpha=0.2, lw=0)
    ax[0, 0].set(xlabel="epoch", ylabel=ylabel)
    ax[0, 0].legend(fontsize="small")
    _save(fig, path)


def fig_reward(d: Data, path: Path) -> str:
    if d.epochs.empty:
        raise Skip("no run has epochs.parquet (network-only runs)")
    _plot_band(d, "reward", d.window, path, "average reward per step")
    return (
        f"Train reward per epoch: mean over seeds, band ± 1 std over seeds; each seed "
        f"smoothed by a rolling mean over {d.window} epochs."
    )


def fig_eval(d: Data, path: Path) -> str:
    if d.epochs.empty or "eval_reward" not in d.epochs or d.epochs["eval_reward"].isna().all():
        raise Skip("no run has evaluations in epochs.parquet (train.eval_every = 0 or no epochs)")
    _plot_band(d, "eval_reward", 1, path, "noise-free eval reward per step")
    return "Eval reward at each evaluation: mean over seeds, band ± 1 std, not smoothed."


def fig_aoi_snapshot(d: Data, path: Path) -> str:
    fig, ax = _figure()
    drawn = False
    first = {}
    for e, run in d.sweep.runs():
        first.setdefault(e.label, (e, run))
    for label in d.labels:
        e, run = first[label]
        aoi = run.aoi()
        aoi = aoi[(aoi["kind"].astype(str) == "policy") & (aoi["receiver"] == AGENT)]
        ages = expand(aoi, run.steps)
        lo = max(0, run.steps - SNAPSHOT_STEPS)
        for (_, origin, _), col in ages.items():
            name = label if ages.shape[1] == 1 else f"{label}, j={origin + 1}"
            ax[0, 0].plot(np.arange(lo, run.steps), col.to_numpy()[lo:], lw=0.9, label=name)
            drawn = True
    if not drawn:
        raise Skip(f"no policy arrived at agent {AGENT + 1} in any run")
    ax[0, 0].set(xlabel="step n", ylabel=r"policy AoI $\tau_{1j}(n)$")
    ax[0, 0].legend(fontsize="small")
    _save(fig, path)
    return (
        f"Policy AoI at agent {AGENT + 1} (index {AGENT}) over the last {SNAPSHOT_STEPS} "
        f"steps, first seed of each config; j is the origin."
    )


def fig_aoi_ccdf(d: Data, path: Path) -> str:
    fig, ax = _figure()
    drawn = False
    for label in d.labels:
        counts = d.ages.get(label)
        if counts is None or counts.sum() == 0:
            continue
        c = ccdf_from_counts(counts)
        c = c[c["p"] > 0]
        name = label if len(c) else f"{label} (AoI never above {len(counts) - 1})"
        ax[0, 0].step(c["x"], c["p"], where="post", label=name, lw=1.2)
        drawn = True
    if not drawn:
        raise Skip("no policy ages in any run")
    ax[0, 0].set(xlabel="age x (steps)", ylabel="P(AoI > x)", yscale="log")
    ax[0, 0].legend(fontsize="small")
    _save(fig, path)
    return "CCDF of the policy AoI, time fraction pooled over receivers, origins and seeds."


def fig_availability(d: Data, path: Path) -> str:
    cols = sorted(
        (c for c in d.runs.columns if str(c).startswith("availability_")),
        key=lambda c: int(c.rsplit("_", 1)[1]),
    )
    if not cols:
        raise Skip("no availability in the summaries")
    g = d.runs.groupby("label")[cols]
    mean, std = g.mean().reindex(d.labels), g.std(ddof=1).reindex(d.labels).fillna(0.0)
    fig, ax = _figure(size=(max(5.0, 1.2 * len(d.labels) + 2), 4.0))
    width = 0.8 / len(cols)
    x = np.arange(len(d.labels))
    for k, c in enumerate(cols):
        ax[0, 0].bar(x + k * width, mean[c], width, yerr=std[c], label=f"agent {k + 1}", capsize=2)
    ax[0, 0].set_xticks(x + width * (len(cols) - 1) / 2, d.labels, rotation=20, ha="right")
    ax[0, 0].set(ylabel="fraction of global tuples", ylim=(0, 1.05))
    ax[0, 0].legend(fontsize="small")
    _save(fig, path)
    return (
        "Data availability: fraction of steps whose global tuple reached each agent "
        "(mean ± std over seeds)."
    )


def fig_speed(d: Data, path: Path) -> str:
    g = d.runs.groupby("label")[["wall_s", "steps_per_s"]].mean().reindex(d.labels)
    fig, ax = _figure(1, 2, size=(max(7.0, 1.6 * len(d.labels) + 3), 4.0))
    for k, (col, name) in enumerate(
        (("wall_s", "wall time per run (s)"), ("steps_per_s", "steps per second"))
    ):
        ax[0, k].bar(np.arange(len(d.labels)), g[col])
        ax[0, k].set_xticks(np.arange(len(d.labels)), d.labels, rotation=20, ha="right")
        ax[0, k].set(ylabel=name)
    _save(fig, path)
    return "Wall time and steps per second per run, mean over seeds."


FIGURES: list[tuple[str, str, Callable[[Data, Path], str]]] = [
    ("reward", "Reward per epoch", fig_reward),
    ("eval_reward", "Eval reward", fig_eval),
    ("aoi_snapshot", "Policy AoI at agent 1 (snapshot)", fig_aoi_snapshot),
    ("aoi_ccdf", "Policy AoI CCDF", fig_aoi_ccdf),
    ("availability", "Data availability", fig_availability),
    ("speed", "Speed", fig_speed),
]


# ---------------------------------------------------------------------------- the report
def write_report(path: Path, out: Path | None = None) -> Path:
    """Figures, report.md, summary.csv and runs.csv for the run or sweep at ``path``."""
    res = load(path)
    sw = res if isinstance(res, Sweep) else Sweep.of_run(res)
    d = gather(sw)
    if d.runs.empty:
        raise ConfigError(str(path), "has no finished runs yet")
    out = Path(out) if out is not None else Path(path) / "report"
    out.mkdir(parents=True, exist_ok=True)
    table = summary_table(d)
    write_text(out / "summary.csv", table.to_csv(index=False))
    write_text(out / "runs.csv", d.runs.to_csv(index=False))
    lines = [f"# Report: {path}", ""]
    lines.append(
        f"{len(d.runs)} finished runs in {len(d.labels)} configs"
        + (f"; varied: {', '.join(sw.keys)}" if sw.keys else "")
        + "."
    )
    if sw.missing:
        ids = ", ".join(f"{e.id} ({e.status})" for e in sw.missing)
        lines.append(f"Not finished, left out: {ids}.")
    lines += ["", "## Summary", "", *markdown_table(table), "", _notes(d), "", "## Figures", ""]
    for name, title, draw in FIGURES:
        try:
            caption = draw(d, out / f"{name}.png")
        except Skip as why:
            (out / f"{name}.png").unlink(missing_ok=True)
            lines += [f"- **{title}**: skipped: {why}.", ""]
            continue
        lines += [f"### {title}", "", f"![{title}]({name}.png)", "", caption, ""]
    write_text(out / "report.md", "\n".join(lines))
    return out


def _notes(d: Data) -> str:
    rewards = (
        f"Final train reward: each seed's mean train reward over its last {d.window} epochs, "
        f"then mean ± std over seeds. Final eval reward: each run's final noise-free "
        f"evaluation, mean ± std over seeds. "
        if not d.epochs.empty
        else "No run has epochs (network-only runs): no rewards. "
    )
    return rewards + (
        f"Policy AoI: time average over steps, pooled over "
        f"receivers, origins and seeds; P(AoI > {OVER}) is the fraction of those steps. "
        f"Availability: fraction of steps whose global tuple is complete, mean over agents and "
        f"seeds. wall_s and steps/s: mean per run. Data: summary.csv, runs.csv."
    )


__all__ = ["FIGURES", "Data", "Skip", "gather", "summary_table", "write_report"]
