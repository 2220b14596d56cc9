"""Run and sweep directories as pandas DataFrames: the one place results are read back.

Example::

    from cosim.results import load_run, load_sweep

    sw = load_sweep("runs/exp2")        # a `cosim sweep --out runs/exp2` directory
    ep = sw.epochs()                    # run, label, seed, network.channel.p, epoch, reward, ...
    curves = ep.groupby(["label", "epoch"])["reward"].mean().unstack("label")
    curves.rolling(25, min_periods=1).mean().plot()          # mean reward per config
    sw.summaries()[["label", "seed", "wall_s", "steps_per_s", "availability"]]
    pol = sw.aoi_summary().query("kind == 'policy'")         # per run x receiver x origin
    pol.groupby("label")[["mean", "p99"]].mean()
    for run_id, d in sw.iter_deliveries(columns=["slot", "receiver", "kind", "bits"]):
        ...                                       # one run at a time: deliveries can be big

    run = load_run("runs/exp2/centralized/seed_0")
    run.config["network"]["channel"], run.summary["wall_s"], run.epochs().tail()

A run directory holds ``config.yaml``, ``summary.json`` (written last: its completion mark),
``deliveries.parquet``, ``aoi.parquet`` and, for learning runs, ``epochs.parquet`` and
``learners.pt`` (``Run.learners()`` loads it). A sweep
directory holds ``sweep.json`` and one run directory per run id.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import yaml

from cosim.analytics import segments
from cosim.configload import ConfigError
from cosim.outputs import write_json
from cosim.rundir import SUMMARY, RunDir, SweepDir
from cosim.scenario import upgrade_stored

INDEX = SweepDir.INDEX
"""The file that makes a directory a sweep directory."""
_SCALARS = (str, int, float, bool, type(None))


def lookup(config: dict[str, Any], key: str) -> Any:
    """The value at a dotted key of a resolved config, None where the path does not exist."""
    node: Any = config
    for part in key.split("."):
        if not isinstance(node, dict) or part not in node:
            return None
        node = node[part]
    return node


@dataclass
class Run:
    """One finished run directory."""

    path: Path
    config: dict[str, Any]
    """The resolved scenario (``config.yaml``)."""
    summary: dict[str, Any]
    """``summary.json``: timings, AoI per series, availability per agent, final rewards."""
    _digest: tuple[tuple[int, int], str] | None = field(default=None, repr=False, compare=False)
    """The last digest of ``learners.pt``, with the (size, mtime) it was taken at."""

    @property
    def steps(self) -> int:
        return int(self.summary.get("steps") or self.config.get("steps") or 0)

    @property
    def files(self) -> RunDir:
        """The paths of the run's files."""
        return RunDir(self.path)

    @property
    def has_epochs(self) -> bool:
        return self.files.epochs.is_file()

    def epochs(self) -> pd.DataFrame:
        """One row per epoch (empty for network-only runs)."""
        if not self.has_epochs:
            return pd.DataFrame(columns=["epoch", "seed", "step", "reward"])
        return pd.read_parquet(self.files.epochs)

    def deliveries(self, columns: Sequence[str] | None = None) -> pd.DataFrame:
        """One row per delivered fragment; ``columns`` reads only those."""
        return pd.read_parquet(self.files.deliveries, columns=list(columns) if columns else None)

    def aoi(self) -> pd.DataFrame:
        """The compact sawtooth table (see ``cosim.analytics``)."""
        return pd.read_parquet(self.files.aoi)

    def aoi_summary(self) -> pd.DataFrame:
        """Per series (receiver, origin, kind): time-average, mean peak, p99 and max age."""
        cols = ["receiver", "origin", "kind", "mean", "peak_mean", "p99", "max"]
        return pd.DataFrame(self.summary.get("aoi", []), columns=cols)

    def learners(self) -> Any:
        """The trained learners of a learning run (``learners.pt``), ready to ``act``.

        Built from the run's config and its task's sizes, then loaded with the final
        state (networks, copies, optimisers, replay, random streams).
        """
        path = self.files.learners
        if not path.is_file():
            what = "a network-only run" if not self.has_epochs else "written before learners.pt"
            raise ConfigError(str(self.path), f"has no learners.pt ({what})")
        import torch

        from cosim.scenario import scenario_from_dict
        from cosim.tasks import build_task
        from learners import build_learners

        sc = scenario_from_dict(self.config)
        task = build_task(sc.task)
        spec = task.spec
        task.close()
        ln = build_learners(sc.learner, spec.obs_dims, spec.act_dims, 0)
        ln.load_state_dict(torch.load(path, weights_only=True))
        return ln

    def evaluate(self, episodes: int, seed: int = 0) -> float:
        """Mean per-step reward of the trained learners over ``episodes`` noise-free
        episodes, on the same episodes the baselines are scored on
        (:func:`cosim.evaluation.baseline_rng`).

        Kept in ``evaluations.json`` with the digest of the ``learners.pt`` it scored, and
        read back from there while that file is unchanged (or gone: a packed run)."""
        known = self.evaluation(episodes, seed)
        if known is not None:
            return known
        import torch

        from cosim.evaluation import baseline_rng, episode_rewards
        from cosim.scenario import scenario_from_dict
        from cosim.tasks import build_task

        task = build_task(scenario_from_dict(self.config).task)
        threads = torch.get_num_threads()
        torch.set_num_threads(1)  # as in a worker process: the same figure either way
        try:
            reward = float(
                episode_rewards(task, self.learners(), episodes, baseline_rng(seed)).mean()
            )
        finally:
            torch.set_num_threads(threads)
            task.close()
        entry = {"episodes": episodes, "seed": seed, "learners_sha256": self.learners_digest()}
        others = [e for e in self._evaluations() if not _same_evaluation(e, entry)]
        with contextlib.suppress(OSError):  # read-only results: the figure is still returned
            write_json(self.files.evaluations, [*others, {**entry, "reward": reward}])
        return reward

    def evaluation(self, episodes: int, seed: int = 0) -> float | None:
        """The kept evaluation over ``episodes`` episodes of ``seed``, if any still holds."""
        want = {"episodes": episodes, "seed": seed}
        for e in self.kept_evaluations():
            if _same_evaluation(e, want):
                return float(e["reward"])
        return None

    def kept_evaluations(self) -> list[dict[str, Any]]:
        """The entries of ``evaluations.json`` that hold for the run's learners: those of
        its ``learners.pt`` as it is now (all of them in a packed run, which has none)."""
        digest = self.learners_digest()
        return [
            e
            for e in self._evaluations()
            if "reward" in e and (digest is None or e.get("learners_sha256") == digest)
        ]

    def _evaluations(self) -> list[dict[str, Any]]:
        if not self.files.evaluations.is_file():
            return []
        data = _read_json(self.files.evaluations)
        return [e for e in data if isinstance(e, dict)] if isinstance(data, list) else []

    def learners_digest(self) -> str | None:
        """SHA-256 of ``learners.pt`` (None: the run has none); hashed again only when the
        file's size or modification time changed."""
        path = self.files.learners
        try:
            st = path.stat()
        except FileNotFoundError:
            return None
        stamp = (st.st_size, st.st_mtime_ns)
        if self._digest is None or self._digest[0] != stamp:
            h = hashlib.sha256()
            with path.open("rb") as fh:
                for block in iter(lambda: fh.read(1 << 20), b""):
                    h.update(block)
            self._digest = (stamp, h.hexdigest())
        return self._digest[1]

    def availability(self) -> list[float]:
        """Fraction of steps whose global tuple is complete, per agent."""
        return [float(a["fraction"]) for a in self.summary.get("availability", [])]

    def age_counts(
        self, kind: str = "policy", receivers: Sequence[int] | None = None
    ) -> np.ndarray:
        """Steps with age a (index a), pooled over the series of ``kind`` (and ``receivers``)."""
        df = self.aoi()
        df = df[df["kind"].astype(str) == kind]
        if receivers is not None:
            df = df[df["receiver"].isin(list(receivers))]
        return age_counts(df, self.steps)


def age_counts(aoi: pd.DataFrame, steps: int) -> np.ndarray:
    """``counts[a]`` = number of (series, step) pairs with age a; undefined ages are left out."""
    seg = segments(aoi, steps)
    if seg.empty:
        return np.zeros(0, dtype=np.int64)
    lo = seg["lo"].to_numpy(dtype=np.int64)
    hi = seg["hi"].to_numpy(dtype=np.int64)
    diff = np.zeros(int(hi.max()) + 2, dtype=np.int64)
    np.add.at(diff, lo, 1)
    np.add.at(diff, hi + 1, -1)
    return np.cumsum(diff)[:-1]


def age_stats(counts: np.ndarray, over: float = 500) -> dict[str, float]:
    """Time-average age and P(age > over) from pooled counts (NaN if nothing arrived)."""
    total = counts.sum()
    if total == 0:
        return {"mean": float("nan"), "p_over": float("nan")}
    ages = np.arange(len(counts))
    tail = counts[int(np.floor(over)) + 1 :].sum() if over >= 0 else total
    return {"mean": float((ages * counts).sum() / total), "p_over": float(tail / total)}


def ccdf_from_counts(counts: np.ndarray) -> pd.DataFrame:
    """P(age > x) for x = 0 .. max age, from pooled counts."""
    total = counts.sum()
    above = total - np.cumsum(counts)
    return pd.DataFrame({"x": np.arange(len(counts)), "p": above / total if total else above * 0.0})


@dataclass(frozen=True)
class Entry:
    """One row of a sweep index."""

    id: str
    label: str
    seed: int
    status: str
    config: str | None = None
    overrides: dict[str, Any] = field(default_factory=dict)


class Sweep:
    """Finished runs of a sweep (or a single run) as tidy DataFrames, one row per run x ..."""

    def __init__(self, path: Path, entries: list[Entry], keys: list[str]) -> None:
        self.path = path
        self.entries = entries
        self.keys = keys
        """The dotted scenario keys the sweep varies (one column each)."""
        self._runs: dict[str, Run] = {}
        for e in entries:
            d = path / e.id
            if RunDir(d).finished:
                self._runs[e.id] = load_run(d)

    @classmethod
    def of_run(cls, run: Run, label: str | None = None) -> Sweep:
        """A one-run sweep, so reports treat runs and sweeps alike."""
        name = label or str(run.summary.get("name") or run.path.name)
        seed = int(run.summary.get("seed", run.config.get("seed", 0)))
        sw = cls.__new__(cls)
        sw.path, sw.keys = run.path, []
        sw.entries = [Entry(".", name, seed, "done")]
        sw._runs = {".": run}
        return sw

    @classmethod
    def combine(cls, sweeps: Sequence[Sweep]) -> Sweep:
        """One sweep of the runs of several, e.g. the seeds of one sweep file run in parts
        (on several machines, or in several sessions, or a packed part beside a new one).

        A finished run may come from one part only (an unfinished entry gives way to a
        finished one of another part), and a label's runs must share one scenario apart
        from the seed and the checkpoint spacing, compared in today's form (fields added
        since with their defaults); the first part's path stands for the whole."""
        if len(sweeps) == 1:
            return sweeps[0]
        out = cls.__new__(cls)
        out.path, out._runs = sweeps[0].path, {}
        out.keys = list(dict.fromkeys(k for sw in sweeps for k in sw.keys))
        entries: dict[str, Entry] = {}
        where: dict[str, Path] = {}
        scenario: dict[str, tuple[Path, dict[str, Any]]] = {}
        for sw in sweeps:
            for e, run in sw.runs():
                if e.id in out._runs:
                    raise ConfigError(str(sw.path), f"run {e.id} is also in {where[e.id]}")
                out._runs[e.id], where[e.id], entries[e.id] = run, sw.path, e
                mine = _comparable(run.config)
                first = scenario.setdefault(e.label, (sw.path, mine))
                if first[1] != mine:
                    key = _first_difference(first[1], mine)
                    raise ConfigError(
                        str(sw.path),
                        f"config {e.label!r} differs from the one in {first[0]} at {key}",
                    )
            for e in sw.entries:
                entries.setdefault(e.id, e)
        out.entries = list(entries.values())
        return out

    @property
    def labels(self) -> list[str]:
        """Config labels in sweep order (one line per label in reports)."""
        return list(dict.fromkeys(e.label for e in self.entries))

    @property
    def missing(self) -> list[Entry]:
        """Runs of the index without a finished directory (pending, failed, interrupted)."""
        return [e for e in self.entries if e.id not in self._runs]

    def runs(self) -> Iterator[tuple[Entry, Run]]:
        for e in self.entries:
            if e.id in self._runs:
                yield e, self._runs[e.id]

    def run(self, run_id: str) -> Run:
        return self._runs[run_id]

    def _ids(self, e: Entry, run: Run | None) -> dict[str, Any]:
        row: dict[str, Any] = {"run": e.id, "label": e.label, "seed": e.seed}
        for key in self.keys:
            row[key] = lookup(run.config, key) if run is not None else e.overrides.get(key)
        return row

    def _tidy(self, frames: list[tuple[Entry, Run, pd.DataFrame]]) -> pd.DataFrame:
        parts = []
        for e, run, df in frames:
            ids = self._ids(e, run)
            df = df.drop(columns=[c for c in ids if c in df.columns])
            for k, (col, value) in enumerate(ids.items()):
                df.insert(k, col, [value] * len(df))
            parts.append(df)
        if not parts:
            return pd.DataFrame(columns=["run", "label", "seed", *self.keys])
        return pd.concat(parts, ignore_index=True)

    def table(self) -> pd.DataFrame:
        """One row per run of the index, finished or not: run, label, seed, status, keys."""
        rows = [
            {
                **self._ids(e, self._runs.get(e.id)),
                "status": "done" if e.id in self._runs else e.status,
            }
            for e in self.entries
        ]
        return pd.DataFrame(rows, columns=["run", "label", "seed", *self.keys, "status"])

    def epochs(self) -> pd.DataFrame:
        """One row per run x epoch (learning runs only)."""
        return self._tidy([(e, r, r.epochs()) for e, r in self.runs() if r.has_epochs])

    def aoi(self) -> pd.DataFrame:
        """The runs' compact sawtooth AoI tables, stacked."""
        return self._tidy([(e, r, r.aoi()) for e, r in self.runs()])

    def aoi_summary(self) -> pd.DataFrame:
        """Per run x series: receiver, origin, kind, mean, peak_mean, p99, max."""
        return self._tidy([(e, r, r.aoi_summary()) for e, r in self.runs()])

    def summaries(self) -> pd.DataFrame:
        """One row per finished run: summary.json's scalar fields, steps_per_s, availability."""
        rows = []
        for e, r in self.runs():
            row = self._ids(e, r)
            row.update(
                {k: v for k, v in r.summary.items() if isinstance(v, _SCALARS) and k not in row}
            )
            if row.get("steps_per_s") is None:
                wall = r.summary.get("wall_s") or 0
                row["steps_per_s"] = r.steps / wall if wall else float("nan")
            avail = r.availability()
            row["availability"] = float(np.mean(avail)) if avail else float("nan")
            row.update({f"availability_{i}": a for i, a in enumerate(avail)})
            rows.append(row)
        return (
            pd.DataFrame(rows)
            if rows
            else pd.DataFrame(columns=["run", "label", "seed", *self.keys])
        )

    def iter_deliveries(
        self, columns: Sequence[str] | None = None
    ) -> Iterator[tuple[str, pd.DataFrame]]:
        """(run id, deliveries) one run at a time, reading only ``columns``."""
        for e, r in self.runs():
            yield e.id, r.deliveries(columns)

    def deliveries(
        self, columns: Sequence[str] | None = None, runs: Sequence[str] | None = None
    ) -> pd.DataFrame:
        """Deliveries of the chosen ``runs`` (default all), read only when asked for."""
        chosen = [(e, r) for e, r in self.runs() if runs is None or e.id in runs]
        return self._tidy([(e, r, r.deliveries(columns)) for e, r in chosen])


def _evaluate_at(path: str, episodes: int) -> float:
    """One run's post-hoc evaluation in a worker process."""
    return load_run(path).evaluate(episodes)


def evaluate_runs(runs: Sequence[Run], episodes: int, workers: int = 1) -> list[float]:
    """:meth:`Run.evaluate` of every run, in ``workers`` processes when > 1 (each keeps its
    figure in the run's ``evaluations.json``; kept ones are read back, not recomputed)."""
    out = [r.evaluation(episodes) for r in runs]
    todo = [k for k, v in enumerate(out) if v is None]
    if workers > 1 and len(todo) > 1:
        import concurrent.futures as cf
        import multiprocessing

        ctx = multiprocessing.get_context("spawn")
        with cf.ProcessPoolExecutor(min(workers, len(todo)), mp_context=ctx) as ex:
            done = ex.map(_evaluate_at, [str(runs[k].path) for k in todo], [episodes] * len(todo))
            for k, reward in zip(todo, done, strict=True):
                out[k] = reward
    else:
        for k in todo:
            out[k] = runs[k].evaluate(episodes)
    return [float(v) for v in out if v is not None]


_NOT_COMPARED = ("seed", "train.checkpoint_every", "traffic.checkpoint_every")
"""What parts of one sweep may differ in: the seed, how often runs checkpoint, and (in
:func:`_comparable`) the sections that are not of the run (``NOT_OF_THE_RUN``)."""


def _comparable(config: dict[str, Any]) -> dict[str, Any]:
    """A stored config in today's form, without what parts may differ in."""
    from cosim.scenario import NOT_OF_THE_RUN, dump_scenario, scenario_from_dict

    data = yaml.safe_load(dump_scenario(scenario_from_dict(config)))
    for key in (*_NOT_COMPARED, *NOT_OF_THE_RUN):
        *parents, last = key.split(".")
        node = data
        for part in parents:
            node = node.get(part) if isinstance(node, dict) else None
        if isinstance(node, dict):
            node.pop(last, None)
    return data


def _first_difference(a: Any, b: Any, path: str = "") -> str:
    """The first dotted key at which two configs differ."""
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b), key=str):
            if a.get(k) != b.get(k):
                return _first_difference(a.get(k), b.get(k), f"{path}.{k}" if path else str(k))
    return path or "<root>"


def _same_evaluation(a: dict[str, Any], b: dict[str, Any]) -> bool:
    return a.get("episodes") == b["episodes"] and a.get("seed") == b["seed"]


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise ConfigError(str(path), f"cannot be read: {exc}") from None


def load_run(path: str | Path) -> Run:
    """A finished run directory (``summary.json`` present)."""
    p = Path(path)
    files = RunDir(p)
    if not files.finished:
        if files.config.is_file():
            raise ConfigError(str(p), f"is an unfinished run (no {SUMMARY}); run it again")
        raise _not_results(p)
    config = yaml.safe_load(files.config.read_text()) if files.config.is_file() else {}
    # in today's form: a run written by an older version loads as a scenario again
    return Run(
        p, upgrade_stored(config) if isinstance(config, dict) else {}, _read_json(files.summary)
    )


def load_sweep(path: str | Path) -> Sweep:
    """A sweep directory (``sweep.json`` present); unfinished runs are listed in ``missing``."""
    p = Path(path)
    if not SweepDir(p).index.is_file():
        raise _not_results(p)
    index = _read_json(SweepDir(p).index)
    try:
        entries = [
            Entry(
                r["id"],
                r["label"],
                int(r["seed"]),
                r.get("status", "pending"),
                r.get("config"),
                r.get("overrides") or {},
            )
            for r in index["runs"]
        ]
    except (KeyError, TypeError, ValueError) as exc:
        raise ConfigError(str(p / INDEX), f"is not a sweep index ({exc})") from None
    return Sweep(p, entries, list(index.get("keys", [])))


def load(path: str | Path) -> Run | Sweep:
    """A run or a sweep directory, whichever ``path`` is."""
    p = Path(path)
    return load_sweep(p) if SweepDir(p).index.is_file() else load_run(p)


def load_parts(paths: Sequence[str | Path]) -> Sweep:
    """Several sweep directories (or one run or sweep) as one sweep (:meth:`Sweep.combine`)."""
    if len(paths) == 1:
        res = load(paths[0])
        return res if isinstance(res, Sweep) else Sweep.of_run(res)
    for p in paths:
        if not SweepDir(Path(p)).index.is_file() and RunDir(Path(p)).finished:
            raise ConfigError(str(p), "is a run, not a sweep: several directories must be sweeps")
    return Sweep.combine([load_sweep(p) for p in paths])


def _not_results(p: Path) -> ConfigError:
    if not p.exists():
        return ConfigError(str(p), "not found")
    return ConfigError(str(p), f"is not a run or sweep directory (no {SUMMARY} or {INDEX})")


__all__ = [
    "Entry",
    "Run",
    "Sweep",
    "age_counts",
    "age_stats",
    "ccdf_from_counts",
    "evaluate_runs",
    "load",
    "load_parts",
    "load_run",
    "load_sweep",
    "lookup",
]
