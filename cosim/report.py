"""``cosim report DIR``: the paper's figures and a summary table for a run or a sweep.

Writes into DIR/report (or ``out``): ``report.md`` (the table, then each figure or the
reason it was skipped), ``summary.csv`` (one row per config), ``runs.csv`` (one row per
run) and PNG figures: reward per epoch (the paper's "comparison with centralized
training" and "3DPG with communication"), eval reward, a snapshot of the policy AoI at
agent 1 (the paper's AoI figure), the policy AoI CCDF, data availability, the policy and
data AoI against the hop distance (``aoi_hops.csv`` too, with the lone-flooding-source
reference hops / p - 1) and speed.
Learning runs also get ``baselines.csv`` (random, stand-still, best-constant and, for the
spread task, nearest-landmark policies scored on the runs' task, drawn as reference lines on
the reward figures), ``variance.csv`` (the training-variance measures of
:mod:`cosim.variance` over the plateau) and, with ``eval_episodes``, a post-hoc noise-free
evaluation of every run's final learners on the baselines' episodes.
A figure whose data the runs lack (network-only runs have no epochs) is skipped with a
line saying so, never an error. A "config" is a sweep label: one line per config, the
band across its seeds.
"""

from __future__ import annotations

import weakref
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import yaml

from cosim.analytics import (
    against_axis,
    aoi_by_hops,
    expand,
    flooding_reference,
    pair_hops,
    shared_prefix,
    swept_axis,
)
from cosim.configload import ConfigError
from cosim.outputs import write_text
from cosim.results import (
    Sweep,
    age_counts,
    age_stats,
    ccdf_from_counts,
    evaluate_runs,
    load_parts,
    lookup,
)
from cosim.variance import speed_table, variance_table

AGENT = 0
"""The paper's agent 1 (agents are 0-indexed in the data)."""
OVER = 500
"""The AoI threshold of the table's P(AoI > 500) (the paper: "frequently over 500")."""
SNAPSHOT_STEPS = 3000
"""Steps shown in the AoI snapshot (the last ones of the run)."""
MAX_WINDOW = 25
PLATEAU = 2 / 3
"""The variance measures read the epochs from this fraction of the run on."""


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
    baselines: pd.DataFrame = field(default_factory=pd.DataFrame)
    """One row per task group x baseline: group, labels, baseline, reward, std, episodes."""
    posthoc: pd.Series = field(default_factory=lambda: pd.Series(dtype=float))
    """Per run id: the post-hoc noise-free evaluation of its final learners."""
    posthoc_episodes: int = 0
    """Episodes of the post-hoc evaluation asked for (0: none)."""
    hops: pd.DataFrame = field(default_factory=pd.DataFrame)
    """Policy and data AoI against the hop distance (``cosim.analytics.aoi_by_hops``)."""

    @property
    def labels(self) -> list[str]:
        present = set(self.runs["label"]) if len(self.runs) else set()
        return [lb for lb in self.sweep.labels if lb in present]

    @property
    def plateau_start(self) -> int:
        """First epoch of the plateau the variance measures read."""
        if self.epochs.empty:
            return 0
        return int(self.epochs["epoch"].max() * PLATEAU)

    @property
    def window(self) -> int:
        """Rolling-mean window in epochs: about a tenth of the run, at most 25."""
        if self.epochs.empty:
            return 1
        n = int(self.epochs.groupby("run")["epoch"].count().max())
        return max(1, min(MAX_WINDOW, n // 10))


def gather(sw: Sweep) -> Data:
    data = Data(sw, sw.epochs(), sw.summaries())
    hops, refs = {}, {}
    for e, run in sw.runs():
        n = int(lookup(run.config, "network.topology.n_agents") or 0)
        hops[e.id] = pair_hops(run.config, n)
        refs[e.id] = partial(flooding_reference, config=run.config)
    data.hops = aoi_by_hops(sw.aoi_summary(), hops, refs)
    for e, run in sw.runs():
        aoi = run.aoi()
        c = age_counts(aoi[aoi["kind"].astype(str) == "policy"], run.steps)
        prev = data.ages.get(e.label, np.zeros(0, dtype=np.int64))
        n = max(len(prev), len(c))
        data.ages[e.label] = np.pad(prev, (0, n - len(prev))) + np.pad(c, (0, n - len(c)))
    return data


def _task_key(config: dict[str, Any]) -> str | None:
    """What a fixed policy's reward depends on: the task config minus its observation."""
    task = config.get("task")
    if not isinstance(task, dict):
        return None
    return yaml.safe_dump({k: v for k, v in task.items() if k != "observation"}, sort_keys=True)


def task_name(labels: list[str], group: int) -> str:
    """A short name of one task group for legends: the leading comma-separated parts its
    config labels share (``d4`` for ``d4,centralized`` and ``d4,line,...``), else
    ``task <n>``."""
    return shared_prefix(labels) or f"task {group + 1}"


def _unique(names: list[str]) -> list[str]:
    """``names`` with repeats told apart by their position (``d2``, ``d2 (task 2)``)."""
    seen = {n for n in names if names.count(n) == 1}
    out = []
    for g, n in enumerate(names):
        out.append(n if n in seen else f"{n} (task {g + 1})")
    return out


def gather_baselines(sw: Sweep, episodes: int) -> pd.DataFrame:
    """Baselines of every distinct task of the finished runs (see :mod:`cosim.evaluation`)."""
    from cosim.evaluation import measure_baselines
    from cosim.scenario import scenario_from_dict

    groups: dict[str, tuple[Any, list[str]]] = {}
    for e, run in sw.runs():
        key = _task_key(run.config)
        if key is None:
            continue
        if key not in groups:
            groups[key] = (scenario_from_dict(run.config).task, [])
        if e.label not in groups[key][1]:
            groups[key][1].append(e.label)
    rows = []
    names = _unique([task_name(labels, g) for g, (_, labels) in enumerate(groups.values())])
    for g, (task_cfg, labels) in enumerate(groups.values()):
        for name, m in measure_baselines(task_cfg, episodes).items():
            rows.append(
                {
                    "group": g,
                    "task": names[g],
                    "labels": ";".join(labels),
                    "baseline": name,
                    "reward": m["reward"],
                    "std": m["std"],
                    "episodes": m["episodes"],
                    "action": ", ".join(f"{v:.3g}" for v in m.get("action", [])),
                }
            )
    return pd.DataFrame(rows)


def gather_posthoc(sw: Sweep, episodes: int, workers: int = 1) -> pd.Series:
    """Per run: its final learners' noise-free reward on the baselines' episodes."""
    chosen = [
        (e.id, run)
        for e, run in sw.runs()
        if run.files.learners.is_file() or run.evaluation(episodes) is not None
    ]
    rewards = evaluate_runs([run for _, run in chosen], episodes, workers)
    return pd.Series(dict(zip([i for i, _ in chosen], rewards, strict=True)), dtype=float)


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
    bad = _diverged(d)
    learned = set(d.epochs["run"]) if not d.epochs.empty else set()
    for label in d.labels:
        ids = runs.index[runs["label"] == label]
        ok = [i for i in ids if i not in bad]  # a diverged run has no final numbers
        tr = train.reindex(ok).dropna()
        ev = evals.reindex(ok).dropna()
        ages = age_stats(d.ages.get(label, np.zeros(0, dtype=np.int64)), OVER)
        row: dict[str, Any] = {"label": label, "n_seeds": len(ids)}
        for key in d.sweep.keys:
            row[key] = runs.loc[ids[0], key]
        ph = d.posthoc.reindex(ok).dropna()
        if bad:
            row["diverged"] = len(ids) - len(ok)
        learning = [i for i in ok if i in learned]
        if d.posthoc_episodes and len(ph) < len(learning):
            row["posthoc_missing"] = len(learning) - len(ph)  # the post-hoc mean is over fewer
        row.update(
            {
                "final_train_reward": tr.mean() if len(tr) else np.nan,
                "final_train_reward_std": tr.std(ddof=1) if len(tr) > 1 else np.nan,
                "final_eval_reward": ev.mean() if len(ev) else np.nan,
                "final_eval_reward_std": ev.std(ddof=1) if len(ev) > 1 else np.nan,
                "posthoc_eval_reward": ph.mean() if len(ph) else np.nan,
                "posthoc_eval_reward_std": ph.std(ddof=1) if len(ph) > 1 else np.nan,
                "policy_aoi_mean": ages["mean"],
                f"p_policy_aoi_gt_{OVER}": ages["p_over"],
                "availability": runs.loc[ids, "availability"].mean(),
                "wall_s": runs.loc[ids, "wall_s"].mean(),
                "steps_per_s": runs.loc[ids, "steps_per_s"].mean(),
            }
        )
        rows.append(row)
    return pd.DataFrame(rows)


def _diverged(d: Data) -> dict[str, str]:
    """Run id -> what diverged, for the runs that stopped on a non-finite number."""
    out = {}
    for e, run in d.sweep.runs():
        if run.summary.get("status") == "diverged":
            info = run.summary.get("diverged") or {}
            who = f"agent {info.get('agent')}'s " if info.get("agent") is not None else ""
            out[e.id] = (
                f"step {info.get('step')}: {who}{info.get('quantity')} is {info.get('value')}"
            )
    return out


def _num(v: Any, fmt: str) -> str:
    return "–" if v is None or (isinstance(v, float) and np.isnan(v)) else format(v, fmt)


def _pm(mean: float, std: float, fmt: str) -> str:
    if np.isnan(mean):
        return "–"
    return _num(mean, fmt) + ("" if np.isnan(std) else f" ± {_num(std, fmt)}")


def markdown_table(t: pd.DataFrame) -> list[str]:
    posthoc = "posthoc_eval_reward" in t and t["posthoc_eval_reward"].notna().any()
    head = [
        "config",
        "seeds",
        "final train reward",
        "final eval reward",
        *(["post-hoc eval reward"] if posthoc else []),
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
            *(
                [_pm(r["posthoc_eval_reward"], r["posthoc_eval_reward_std"], ".4f")]
                if posthoc
                else []
            ),
            _num(r["policy_aoi_mean"], ".1f"),
            _num(r[f"p_policy_aoi_gt_{OVER}"], ".4f"),
            _num(r["availability"], ".3f"),
            _num(r["wall_s"], ".2f"),
            _num(r["steps_per_s"], ".1f"),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def baselines_markdown(b: pd.DataFrame) -> list[str]:
    many = b["group"].nunique() > 1
    head = ["configs" if many else None, "baseline", "reward per step", "episodes", "action"]
    head = [h for h in head if h is not None]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in b.to_dict("records"):
        cells = [r["labels"].replace(";", ", ")] if many else []
        cells += [r["baseline"], _pm(r["reward"], r["std"], ".4f"), str(r["episodes"]), r["action"]]
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def variance_markdown(v: pd.DataFrame) -> list[str]:
    head = ["config", "across-seed std", "within-seed std", "smoothed band std", "final std"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in v.to_dict("records"):
        cells = [r["label"].replace("|", "\\|")]
        cells += [_num(r[k], ".4f") for k in ("across_seed_std", "within_seed_std", "band_std")]
        cells.append(_num(r["final_std"], ".4f"))
        lines.append("| " + " | ".join(cells) + " |")
    return lines


# ---------------------------------------------------------------------------- figures
def _figure(
    rows: int = 1, cols: int = 1, size: tuple[float, float] = (7.0, 4.0), curves: int = 0
) -> Any:
    """A figure of ``rows`` x ``cols`` axes; with more than 10 ``curves`` a panel cycles
    through 20 colours, not 10 (no two configs share a colour)."""
    from cycler import cycler
    from matplotlib import colormaps
    from matplotlib.figure import Figure  # lazily: the Agg canvas, no pyplot global state

    fig = Figure(figsize=size, layout="constrained")
    ax = fig.subplots(rows, cols, squeeze=False)
    if curves > 10:
        for a in ax.flat:
            a.set_prop_cycle(cycler(color=colormaps["tab20"].colors))
    return fig, ax


def _save(fig: Any, path: Path) -> None:
    fig.savefig(path, dpi=110, format="png", bbox_inches="tight")


LEGEND_INSIDE = 8
"""Legends with more entries go beside the axes, where they hide no curve."""
_WIDENED: weakref.WeakSet[Any] = weakref.WeakSet()


def _legend(ax: Any) -> None:
    if len(ax.get_legend_handles_labels()[1]) > LEGEND_INSIDE:
        ax.legend(fontsize="small", loc="upper left", bbox_to_anchor=(1.01, 1.0))
        fig = ax.get_figure()
        if fig is not None and fig not in _WIDENED:  # room for the legend, once a figure
            w, h = fig.get_size_inches()
            rows = len(ax.get_legend_handles_labels()[1])
            fig.set_size_inches(w + 3.5, max(h, 0.2 * rows + 0.8))
            _WIDENED.add(fig)
    else:
        ax.legend(fontsize="small")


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


_BASELINE_STYLES = {
    "random": ":",
    "stand still": "--",
    "best constant": "-.",
    "nearest landmark": (0, (5, 1, 1, 1, 1, 1)),
    "own landmark": (0, (8, 2)),
    "greedy match": (0, (2, 2)),
}


def _plot_baselines(ax: Any, b: pd.DataFrame) -> None:
    """Each baseline as a grey horizontal line (one set per task group)."""
    many = b["group"].nunique() > 1
    for r in b.to_dict("records"):
        name = r["baseline"] + (f" ({r['task']})" if many else "")
        style = _BASELINE_STYLES.get(r["baseline"], "--")
        ax.axhline(r["reward"], color="0.35", lw=1.0, ls=style, label=name)


def _plot_band(d: Data, col: str, smooth: int, path: Path, ylabel: str) -> None:
    curves = _band(d, col, smooth)
    if not curves:
        raise Skip(f"no run has {col} values")
    fig, ax = _figure(curves=len(curves))
    for label, (x, m, s) in curves.items():
        (line,) = ax[0, 0].plot(x, m, label=label, lw=1.2)
        ax[0, 0].fill_between(x, m - s, m + s, color=line.get_color(), alpha=0.2, lw=0)
    if not d.baselines.empty:
        _plot_baselines(ax[0, 0], d.baselines)
    ax[0, 0].set(xlabel="epoch", ylabel=ylabel)
    _legend(ax[0, 0])
    _save(fig, path)


def fig_reward(d: Data, path: Path) -> str:
    if d.epochs.empty:
        raise Skip("no run has epochs.parquet (network-only runs)")
    _plot_band(d, "reward", d.window, path, "average reward per step")
    return (
        f"Train reward per epoch: mean over seeds, band ± 1 std over seeds; each seed "
        f"smoothed by a rolling mean over {d.window} epochs."
        + (" Grey lines: the baselines (noise-free)." if not d.baselines.empty else "")
    )


def fig_eval(d: Data, path: Path) -> str:
    if d.epochs.empty or "eval_reward" not in d.epochs or d.epochs["eval_reward"].isna().all():
        raise Skip("no run has evaluations in epochs.parquet (train.eval_every = 0 or no epochs)")
    _plot_band(d, "eval_reward", 1, path, "noise-free eval reward per step")
    return "Eval reward at each evaluation: mean over seeds, band ± 1 std, not smoothed." + (
        " Grey lines: the baselines." if not d.baselines.empty else ""
    )


def fig_aoi_snapshot(d: Data, path: Path) -> str:
    first = {}
    for e, run in d.sweep.runs():
        first.setdefault(e.label, run)
    series = {}  # label -> the policy AoI at AGENT of each origin, first seed
    for label in d.labels:
        run = first[label]
        aoi = run.aoi()
        aoi = aoi[(aoi["kind"].astype(str) == "policy") & (aoi["receiver"] == AGENT)]
        ages = expand(aoi, run.steps)
        if ages.shape[1]:
            series[label] = (run.steps, ages)
    if not series:
        raise Skip(f"no policy arrived at agent {AGENT + 1} in any run")
    # one panel per config once the origins of all would crowd one legend
    crowded = sum(a.shape[1] for _, a in series.values()) > LEGEND_INSIDE and len(series) > 1
    cols = min(4, len(series)) if crowded else 1
    rows = -(-len(series) // cols) if crowded else 1
    fig, ax = _figure(rows, cols, size=(7.0, 4.0) if not crowded else (4.0 * cols, 3.0 * rows))
    for k, (label, (steps, ages)) in enumerate(series.items()):
        a = ax[k // cols, k % cols] if crowded else ax[0, 0]
        lo = max(0, steps - SNAPSHOT_STEPS)
        for (_, origin, _), col in ages.items():
            origin_named = crowded or ages.shape[1] > 1
            name = ", ".join(([] if crowded else [label]) + ([f"j={origin + 1}"] * origin_named))
            a.plot(np.arange(lo, steps), col.to_numpy()[lo:], lw=0.9, label=name)
        if crowded:
            a.set_title(label, fontsize="small")
    for k in range(rows * cols):
        a = ax[k // cols, k % cols]
        if k >= len(series):
            a.set_visible(False)
            continue
        a.set(xlabel="step n", ylabel=r"policy AoI $\tau_{1j}(n)$")
        _legend(a)
    _save(fig, path)
    return (
        f"Policy AoI at agent {AGENT + 1} (index {AGENT}) over the last {SNAPSHOT_STEPS} "
        f"steps, first seed of each config; j is the origin."
    )


def fig_aoi_ccdf(d: Data, path: Path) -> str:
    fig, ax = _figure(curves=len(d.labels))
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
    _legend(ax[0, 0])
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
    _legend(ax[0, 0])
    _save(fig, path)
    return (
        "Data availability: fraction of steps whose global tuple reached each agent "
        "(mean ± std over seeds)."
    )


def fig_aoi_hops(d: Data, path: Path) -> str:
    h = d.hops
    if h.empty or int(h["hops"].max()) <= 1:
        raise Skip("every receiver is one hop from every origin")
    fig, ax = _figure(1, 2, size=(10.0, 4.0), curves=int(h["label"].nunique()))
    for k, kind in enumerate(("policy", "data")):
        a = ax[0, k]
        for label in d.labels:
            g = h[(h["label"] == label) & (h["kind"] == kind)]
            if g.empty:
                continue
            line = a.errorbar(
                g["hops"], g["mean"], yerr=g["std"].fillna(0.0), marker="o", capsize=2, label=label
            )
            if kind == "policy" and g["reference"].notna().any():
                a.plot(g["hops"], g["reference"], ls="--", color=line[0].get_color(), lw=1)
        a.set(xlabel="hops from the origin", ylabel=f"mean {kind} AoI (steps)")
        if a.lines:
            a.set_yscale("log")
            _legend(a)
        else:
            a.text(0.5, 0.5, f"no {kind} series", ha="center", va="center", transform=a.transAxes)
    _save(fig, path)
    return (
        "Time-average AoI against the hop distance between receiver and origin (mean ± std "
        "over seeds of each run's mean over its pairs). Dashed: hops / p - 1, the mean age "
        "under a lone flooding source with one-fragment policies (a lower reference)."
    )


def hops_markdown(h: pd.DataFrame) -> list[str]:
    head = ["config", "kind", "hops", "mean AoI", "pairs", "lone-source reference"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in h.to_dict("records"):
        cells = [str(r["label"]).replace("|", "\\|"), r["kind"], str(int(r["hops"]))]
        cells += [
            _pm(r["mean"], r["std"], ".2f"),
            str(int(r["pairs"])),
            _num(r["reference"], ".2f"),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def wrap_label(label: str, width: int = 28) -> str:
    """A config label on lines of at most ``width`` characters, broken after its commas
    (a part longer than that keeps a line of its own)."""
    lines: list[str] = []
    for part in str(label).split(","):
        if lines and len(lines[-1]) + 1 + len(part) <= width:
            lines[-1] += "," + part
        else:
            if lines:
                lines[-1] += ","
            lines.append(part)
    return "\n".join(lines)


def fig_speed(d: Data, path: Path) -> str:
    g = d.runs.groupby("label")[["wall_s", "steps_per_s"]].mean().reindex(d.labels)
    names = [wrap_label(label) for label in d.labels]
    tall = sum(n.count("\n") + 1 for n in names)  # the labels' lines set the height
    fig, ax = _figure(1, 2, size=(9.0, max(3.0, 0.28 * tall + 0.35 * len(names) + 1.2)))
    y = np.arange(len(names))
    for k, (col, name) in enumerate(
        (("wall_s", "wall time per run (s)"), ("steps_per_s", "steps per second"))
    ):
        ax[0, k].barh(y, g[col])
        ax[0, k].set_yticks(y, names if k == 0 else [""] * len(names))
        ax[0, k].invert_yaxis()  # the configs top to bottom in sweep order
        ax[0, k].set(xlabel=name)
    _save(fig, path)
    return "Wall time and steps per second per run, mean over seeds."


AXIS_METRICS = {
    "reward": "reward",
    "policy_aoi": "mean policy AoI (steps)",
    "availability": "data availability",
}
"""What the swept-value figure and tables read per run (``_axis_runs``)."""


def _axis_runs(d: Data) -> tuple[pd.DataFrame, str]:
    """One row per run: its swept values, reward (post-hoc when evaluated, else the final
    train reward; none for a diverged run), policy AoI (time average, mean over its
    receiver-origin pairs) and availability; and the reward's name."""
    runs = d.runs.copy()
    if not d.posthoc.empty:
        runs["reward"], what = runs["run"].map(d.posthoc), "post-hoc eval reward"
    elif not d.epochs.empty:
        runs["reward"] = runs["run"].map(_final_train(d.epochs, d.window))
        what = "final train reward"
    else:
        runs["reward"], what = np.nan, ""
    runs.loc[runs["run"].isin(_diverged(d)), "reward"] = np.nan  # as in the summary table
    policy = {}
    for e, run in d.sweep.runs():
        means = [a["mean"] for a in run.summary.get("aoi", []) if a.get("kind") == "policy"]
        policy[e.id] = float(np.mean(means)) if means else np.nan
    runs["policy_aoi"] = runs["run"].map(policy)
    return runs, what


def _set_keys(d: Data) -> pd.DataFrame:
    """One row per run (aligned with ``d.runs``), one boolean column per dotted key its
    config's overrides set (nested mappings flattened)."""

    def flat(over: dict[str, Any], prefix: str = "") -> list[str]:
        out = []
        for k, v in over.items():
            key = f"{prefix}{k}"
            out += flat(v, f"{key}.") if isinstance(v, dict) else [key]
        return out

    entries = {e.id: set(flat(e.overrides)) for e, _ in d.sweep.runs()}
    found = set().union(*entries.values()) if entries else set()
    # the sweep's own key order first (a tie between axes goes to the earlier key)
    keys = [k for k in d.sweep.keys if k in found] + sorted(found - set(d.sweep.keys))
    ids = list(d.runs["run"])
    return pd.DataFrame(
        {k: [k in entries.get(i, set()) for i in ids] for k in keys}, index=d.runs.index
    )


def axis_table(d: Data) -> tuple[str, pd.DataFrame, str]:
    """The swept numeric key with the most values among the runs that set it
    (``cosim.analytics.swept_axis``) and the runs' rewards, policy AoI and availability
    read against it (``against_axis``; runs that do not set it are references)."""
    runs, what = _axis_runs(d)
    sets = _set_keys(d)
    axis = swept_axis(runs, sets)
    if axis is None:
        raise Skip("no swept numeric key with 3 or more values")
    t = against_axis(runs, axis, d.sweep.keys, list(AXIS_METRICS), sets[axis])
    t = t[t.groupby(["series", "metric"])["n"].transform("sum") > 0]  # nothing to show
    if t.empty:
        raise Skip(f"no run has a figure to read against {axis}")
    return axis, t.reset_index(drop=True), what


def fig_against_axis(d: Data, path: Path) -> str:
    axis, t, what = axis_table(d)
    metrics = [m for m in AXIS_METRICS if m in set(t["metric"])]
    fig, ax = _figure(1, len(metrics), size=(4.6 * len(metrics) + 1.0, 4.0))
    for k, metric in enumerate(metrics):
        a, m = ax[0, k], t[t["metric"] == metric]
        colours = {}
        for series, g in m[m["value"].notna()].groupby("series", sort=False):
            line = a.errorbar(
                g["value"],
                g["mean"],
                yerr=g["std"].fillna(0.0),
                marker="o",
                capsize=2,
                label=series,
            )
            colours[series] = line[0].get_color()
        for r in m[m["value"].isna() & m["mean"].notna()].itertuples():
            a.axhline(r.mean, ls="--", lw=1.2, color=colours.get(r.of), label=r.series)
        a.set(xlabel=axis, ylabel=what if metric == "reward" else AXIS_METRICS[metric])
        positive = m["mean"][m["mean"] > 0]
        if metric == "policy_aoi" and len(positive) and positive.max() > 20 * positive.min():
            a.set_yscale("log")  # ages that span decades
        _legend(a)
    _save(fig, path)
    shown = ", ".join(what if m == "reward" else AXIS_METRICS[m] for m in metrics)
    return (
        f"{shown[0].upper()}{shown[1:]} against {axis}: one line per combination of the other "
        "swept keys, mean ± std over seeds; dashed lines: configs that do not set it, in the "
        "colour of the line whose other keys they share. Data: against_axis.csv."
    )


def axis_markdown(axis: str, t: pd.DataFrame, what: str) -> list[str]:
    """One table per metric: a row per series, a column per swept value, the best value of
    the reward; then the configs outside the grid."""
    short = axis.rsplit(".", 1)[-1]
    out: list[str] = []
    for metric, name in AXIS_METRICS.items():
        m = t[(t["metric"] == metric) & t["value"].notna()]
        if m.empty:
            continue
        values = sorted(m["value"].unique())
        fmt = ".3f" if metric != "policy_aoi" else ".1f"
        best = metric == "reward"
        head = [f"{what if best else name}: series", *(f"{short} = {v:g}" for v in values)]
        head += [f"best {short}"] if best else []
        out += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for series, g in m.groupby("series", sort=False):
            g = g.set_index("value")
            cells = [
                _pm(g.loc[v, "mean"], g.loc[v, "std"], fmt) if v in g.index else "–" for v in values
            ]
            if best:
                cells.append(f"{g['mean'].idxmax():g}" if g["mean"].notna().any() else "–")
            out.append("| " + " | ".join([str(series), *cells]) + " |")
        out.append("")
    refs = t[t["value"].isna()]
    if not refs.empty:
        metrics = [m for m in AXIS_METRICS if m in set(refs["metric"])]
        head = ["outside the grid", *(what if m == "reward" else AXIS_METRICS[m] for m in metrics)]
        out += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for series, g in refs.groupby("series", sort=False):
            g = g.set_index("metric")
            cells = [
                _pm(g.loc[m, "mean"], g.loc[m, "std"], ".1f" if m == "policy_aoi" else ".3f")
                for m in metrics
            ]
            out.append("| " + " | ".join([str(series), *cells]) + " |")
        out.append("")
    return out


FIGURES: list[tuple[str, str, Callable[[Data, Path], str]]] = [
    ("reward", "Reward per epoch", fig_reward),
    ("eval_reward", "Eval reward", fig_eval),
    ("aoi_snapshot", "Policy AoI at agent 1 (snapshot)", fig_aoi_snapshot),
    ("aoi_ccdf", "Policy AoI CCDF", fig_aoi_ccdf),
    ("availability", "Data availability", fig_availability),
    ("aoi_hops", "AoI by hop distance", fig_aoi_hops),
    ("against_axis", "Against the swept value", fig_against_axis),
    ("speed", "Speed", fig_speed),
]


# ---------------------------------------------------------------------------- the report
def write_report(
    path: Path | Sequence[Path],
    out: Path | None = None,
    *,
    baseline_episodes: int = 0,
    eval_episodes: int = 0,
    workers: int = 1,
) -> Path:
    """Figures, report.md, summary.csv and runs.csv for the run or sweep at ``path`` (or
    the parts of one sweep at several paths, read as one: :func:`cosim.results.load_parts`;
    then ``out`` is required); ``baseline_episodes`` > 0 scores the baselines on that many
    episodes, ``eval_episodes`` > 0 evaluates every run's final learners on as many (in
    ``workers`` processes)."""
    paths = [Path(path)] if isinstance(path, str | Path) else [Path(p) for p in path]
    if len(paths) > 1 and out is None:
        raise ConfigError("--out", "is required when the report reads several directories")
    sw = load_parts(paths)
    where = ", ".join(map(str, paths))
    d = gather(sw)
    unevaluated: list[str] = []
    if d.runs.empty:
        raise ConfigError(where, "has no finished runs yet")
    if baseline_episodes > 0 and not d.epochs.empty:
        d.baselines = gather_baselines(sw, baseline_episodes)
    if eval_episodes > 0:
        d.posthoc = gather_posthoc(sw, eval_episodes, workers)
        d.posthoc_episodes = eval_episodes
        if not d.posthoc.empty:
            d.runs["posthoc_eval_reward"] = d.runs["run"].map(d.posthoc)
        unevaluated = [e.id for e, r in sw.runs() if r.has_epochs and e.id not in d.posthoc]
    out = Path(out) if out is not None else paths[0] / "report"
    out.mkdir(parents=True, exist_ok=True)
    table = summary_table(d)
    write_text(out / "summary.csv", table.to_csv(index=False))
    write_text(out / "runs.csv", d.runs.to_csv(index=False))
    lines = [f"# Report: {where}", ""]
    lines.append(
        f"{len(d.runs)} finished runs in {len(d.labels)} configs"
        + (f"; varied: {', '.join(sw.keys)}" if sw.keys else "")
        + "."
    )
    if sw.missing:
        ids = ", ".join(f"{e.id} ({e.status})" for e in sw.missing)
        lines.append(f"Not finished, left out: {ids}.")
    if eval_episodes > 0 and unevaluated:
        lines.append(
            f"No post-hoc evaluation on {eval_episodes} episodes (no learners.pt and none "
            f"kept), so the post-hoc column leaves them out: {', '.join(unevaluated)}."
        )
    lines += ["", "## Summary", "", *markdown_table(table), "", _notes(d), ""]
    bad = _diverged(d)
    if bad:
        lines += [
            "Diverged (stopped on a non-finite number; their finished epochs are in the "
            "figures, not in the final numbers): "
            + "; ".join(f"{rid} ({why})" for rid, why in bad.items())
            + ".",
            "",
        ]
    if not d.baselines.empty:
        write_text(out / "baselines.csv", d.baselines.to_csv(index=False))
        lines += ["## Baselines", "", *baselines_markdown(d.baselines), "", _BASELINE_NOTE, ""]
    if not d.epochs.empty:
        learning = [lb for lb in d.labels if lb in set(d.epochs["label"])]
        var = variance_table(d.epochs, d.window, d.plateau_start, learning)
        write_text(out / "variance.csv", var.to_csv(index=False))
        lines += ["## Training variance", "", *variance_markdown(var), ""]
        lines += [_variance_note(d), ""]
        speed = _speed_tables(d, learning)
        if speed:
            write_text(out / "learning_speed.csv", pd.concat(speed.values()).to_csv(index=False))
            lines += ["## Learning speed", ""]
            for task, t in speed.items():
                heading = [f"### {task}", ""] if len(speed) > 1 else []
                lines += [*heading, *_speed_markdown(t.drop(columns="task", errors="ignore")), ""]
            lines += [_SPEED_NOTE, ""]
    if not d.hops.empty:
        write_text(out / "aoi_hops.csv", d.hops.to_csv(index=False))
        lines += ["## AoI by hop distance", "", *hops_markdown(d.hops), "", _HOPS_NOTE, ""]
    try:
        axis, against, what = axis_table(d)
    except Skip:
        pass
    else:
        write_text(out / "against_axis.csv", against.to_csv(index=False))
        lines += [f"## Against {axis}", "", *axis_markdown(axis, against, what), _AXIS_NOTE, ""]
    lines += ["## Figures", ""]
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


_AXIS_NOTE = (
    "Mean ± std over seeds of each run's figure. A series is one combination of the other "
    "swept keys, named by its labels' shared prefix; policy AoI: the run's time average, "
    "mean over its receiver-origin pairs; availability: fraction of steps whose global "
    "tuple is complete, mean over agents. Data: against_axis.csv."
)

_HOPS_NOTE = (
    "Time-average AoI (steps) of the pairs at each hop distance (the ideal channel is a "
    "central bus: one hop), mean ± std over seeds; data: the local tuples of that origin. "
    "Reference: hops / p - 1, a lone flooding source on a line with one-fragment policies "
    "over Bernoulli(p) (tests/oracles/test_netrun_closed_forms.py); real runs, where every agent "
    "floods and relays share their slots, sit above it. Data: aoi_hops.csv."
)

_BASELINE_NOTE = (
    "Fixed policies scored noise-free on the runs' task (one set per task; the "
    "observation layout does not change them), every baseline on the same episodes, "
    "mean ± std over episodes. random: uniform actions; stand still: the constant action "
    "(0.001, 0); best constant: the best of a grid of constant actions; nearest landmark: "
    "every agent heads for its closest landmark; own landmark: agent i heads for landmark i, "
    "an assignment agreed in advance; greedy match: every agent works out the greedy "
    "matching of agents to landmarks (the closest pair first) from where all of them are "
    "and heads for its own (spread tasks). See cosim/evaluation.py."
)


SPEED_WINDOW = 100
"""Epochs of the trailing mean the learning-speed table reads (the paper's figures smooth
over about as many)."""
_SPEED_NOTE = (
    f"The first epoch at which the seed mean of the {SPEED_WINDOW}-epoch trailing mean "
    "train reward reaches each level (empty: never within the run): the baselines' noise-free "
    "rewards and 90 % of the lowest config's final train reward, each level's value in "
    "brackets. See cosim/variance.py (epochs_to_reach)."
)


def _speed_tables(d: Data, learning: list[str]) -> dict[str, pd.DataFrame]:
    """One learning-speed table per task group, read against that group's own levels (a
    baseline of one task says nothing about another's learners); with several groups each
    table leads with a ``task`` column, so the CSV keeps them apart."""
    tables: dict[str, pd.DataFrame] = {}
    if d.baselines.empty:
        return tables
    several = d.baselines["group"].nunique() > 1
    for _, b in d.baselines.groupby("group", sort=True):
        labels = [lb for lb in str(b["labels"].iloc[0]).split(";") if lb in learning]
        levels = _speed_levels(d, b, labels)
        if not labels or not levels:
            continue
        t = speed_table(d.epochs, SPEED_WINDOW, levels, labels)
        task = str(b["task"].iloc[0])
        if several:
            t.insert(0, "task", task)
        tables[task] = t
    return tables


def _speed_levels(d: Data, baselines: pd.DataFrame, labels: list[str]) -> dict[str, float]:
    """One task group's levels: its baselines' rewards, and 90 % of the lowest final train
    reward among its configs (a level every one of them reaches)."""
    levels = {str(r.baseline): float(r.reward) for r in baselines.itertuples()}
    final = _final_train(d.epochs, d.window).groupby(d.runs.set_index("run")["label"]).mean()
    final = final[final.index.isin(labels)]
    if len(final):
        levels["0.9 x lowest final"] = 0.9 * float(final.min())
    return levels


def _speed_markdown(t: pd.DataFrame) -> list[str]:
    cols = list(t.columns)
    out = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for r in t.itertuples(index=False):
        cells = [str(r[0])] + ["" if pd.isna(v) else f"{int(v)}" for v in r[1:]]
        out.append("| " + " | ".join(cells) + " |")
    return out


def _variance_note(d: Data) -> str:
    return (
        f"Over the plateau, epochs {d.plateau_start} on, of the train reward: across-seed "
        f"std: std over seeds of the unsmoothed reward at each epoch, averaged over epochs; "
        f"within-seed std: std of each seed's reward around its centred {d.window}-epoch "
        f"rolling mean, averaged over seeds; smoothed band std: std over seeds of the "
        f"{d.window}-epoch trailing means (the figures' band); final std: std over seeds of "
        f"each seed's plateau mean. See cosim/variance.py."
    )


def _notes(d: Data) -> str:
    rewards = (
        f"Final train reward: each seed's mean train reward over its last {d.window} epochs, "
        f"then mean ± std over seeds. Final eval reward: each run's final noise-free "
        f"evaluation, mean ± std over seeds. "
        + (
            "Post-hoc eval reward: each run's final learners evaluated noise-free on the "
            "baselines' episodes, mean ± std over seeds. "
            if not d.posthoc.empty
            else ""
        )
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
