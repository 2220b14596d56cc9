"""Sweeps: every combination of named configs, a grid over dotted keys, and seeds.

A scenario's ``sweep`` section, e.g. the paper's Experiment 2 (centralized 3DPG beside a
grid over the channel access probability)::

    sweep:
      seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
      grid: {network.channel.p: [0.3679, 0.1353, 0.0498, 0.0183]}
      configs:
        - {label: centralized, set: {network.channel: {kind: ideal}}, with_grid: false}
        - {label: 3dpg}

Runs are (configs, or one unnamed) x product(grid) x seeds; each has its own directory
``OUT/<group>/seed_<s>`` (``group`` = config label and grid values, e.g.
``3dpg,p=0.0183``) holding the resolved ``config.yaml`` and the run's results, with
``summary.json`` written last as the completion mark. ``OUT/sweep.json`` indexes the runs
(id, label, overrides, seed, status) and is rewritten atomically after every run. Running
the same command again skips finished runs and redoes partial ones: a partial learning
run that left a checkpoint (``train.checkpoint_every``) continues from it, bit-identically;
any other partial directory is deleted and run again.

Every combination is validated before anything runs, so a typo in a grid key is one error
line, not a failed run hours later. Backends share one code path, a
``concurrent.futures.Executor``: a local spawn process pool (``--workers N``; 0 runs in this
process, for debugging) or a Dask cluster (``Client(address).get_executor()``; its workers
must import ``cosim`` and see OUT on shared storage; ``--workers`` is then the cluster's
business). Parallel learning runs use one torch/BLAS thread each.

One sweep at a time writes into OUT: it holds ``OUT/.sweep.lock`` while it runs (see
:func:`sweep_lock`), and a second sweep into the same OUT refuses with one error line.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import copy
import hashlib
import itertools
import json
import os
import re
import shutil
import socket
import sys
import time
import traceback
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cosim import checkpoints, stopping
from cosim.configload import ConfigError, apply_override, build, to_dict
from cosim.divergence import RunDiverged
from cosim.outputs import write_json, write_text
from cosim.progress import Progress
from cosim.rundir import RunDir, SweepDir
from cosim.runner import run_to_dir
from cosim.scenario import (
    Scenario,
    read_yaml,
    same_scenario,
    scenario_from_dict,
    with_overrides,
)
from cosim.sweepconfig import ConfigEntry, SweepConfig, _sanitise

INDEX = SweepDir.INDEX
LOCK = SweepDir.LOCK
_MAX_NAME = 100


# ---------------------------------------------------------------------------- planning
@dataclass(frozen=True)
class RunSpec:
    """One run of a sweep: where it goes and the raw scenario data that builds it."""

    id: str
    """``<label>/seed_<s>``: the run's directory under OUT."""
    label: str
    """The group across seeds (config label and grid values): one line in the report."""
    config: str | None
    """The ``ConfigEntry`` label, if any."""
    overrides: dict[str, Any]
    """Dotted key -> value: the config's set, then the grid values."""
    seed: int
    data: dict[str, Any]
    """Raw scenario data with the overrides and seed applied and the sweep section removed."""


def _fmt(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float | str):
        return str(value)
    return json.dumps(value, separators=(",", ":"), sort_keys=True, default=str)


def _digest(obj: Any) -> str:
    return hashlib.sha1(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()[:8]


def _short_names(keys: Sequence[str]) -> dict[str, str]:
    """The shortest dotted suffix that tells grid keys apart (``network.channel.p`` -> ``p``)."""
    out = {}
    for key in keys:
        parts = key.split(".")
        for n in range(1, len(parts) + 1):
            suffix = ".".join(parts[-n:])
            if sum(1 for k in keys if k == suffix or k.endswith("." + suffix)) == 1:
                out[key] = suffix
                break
        else:
            out[key] = key
    return out


def _apply(base: dict[str, Any], overrides: dict[str, Any], seed: int) -> dict[str, Any]:
    data = copy.deepcopy(base)
    for key, value in overrides.items():
        apply_override(data, key.split("."), copy.deepcopy(value))
    data["seed"] = seed
    return data


def _blame(exc: ConfigError, where: dict[str, str], label: str) -> ConfigError:
    """Point a build error at the sweep key that most likely caused it (longest shared prefix)."""
    if exc.path in where:
        return ConfigError(where[exc.path], exc.problem)
    err = re.sub(r"\[\d+\]", "", exc.path).split(".")

    def shared(key: str) -> int:
        n = 0
        for a, b in zip(key.split("."), err, strict=False):
            if a != b:
                break
            n += 1
        return n

    best = max(where, key=shared, default=None)
    if best is not None and shared(best) > 0:
        return ConfigError(where[best], f"{exc.problem} (at {exc.path})")
    return ConfigError(exc.path, f"{exc.problem} (in sweep run {label})")


def plan(data: dict[str, Any], cfg: SweepConfig) -> list[RunSpec]:
    """Every run of the sweep, each combination validated as a Scenario before anything runs."""
    base = {k: v for k, v in data.items() if k != "sweep"}
    keys = list(cfg.grid)
    short = _short_names(keys)
    combos = list(itertools.product(*cfg.grid.values()))
    groups: list[tuple[str, str | None, dict[str, Any], dict[str, str]]] = []
    entries: Sequence[tuple[int, ConfigEntry | None]] = list(enumerate(cfg.configs)) or [(0, None)]
    for k, entry in entries:
        for combo in combos if entry is None or entry.with_grid else [()]:
            grid_vals = dict(zip(keys, combo, strict=False)) if combo else {}
            parts = [entry.label] if entry else []
            parts += [f"{short[key]}={_fmt(v)}" for key, v in grid_vals.items()]
            label = _sanitise(",".join(parts)) or _sanitise(str(base.get("name", ""))) or "run"
            where = {key: f"sweep.configs[{k}].set.{key}" for key in (entry.set if entry else {})}
            where.update({key: f"sweep.grid.{key}" for key in grid_vals})
            overrides = {**(entry.set if entry else {}), **grid_vals}
            groups.append((label, entry.label if entry else None, overrides, where))
    labels = _unique_labels([(g[0], {"config": g[1], "set": g[2]}) for g in groups])
    specs = []
    for (_, config, overrides, where), label in zip(groups, labels, strict=True):
        first = _apply(base, overrides, cfg.seeds[0])
        try:
            scenario_from_dict(first)
        except ConfigError as exc:
            raise _blame(exc, where, label) from None
        for seed in cfg.seeds:
            data_s = first if seed == cfg.seeds[0] else {**first, "seed": seed}
            specs.append(RunSpec(f"{label}/seed_{seed}", label, config, overrides, seed, data_s))
    return specs


def seed_major(specs: list[RunSpec], seeds: Sequence[int]) -> list[RunSpec]:
    """The runs in the order they start: every group's first seed, then every group's second ...

    A sweep stopped or cut short then holds every config at (nearly) the same number of seeds,
    so its partial report still compares like with like.
    """
    rank = {seed: i for i, seed in enumerate(seeds)}
    order = sorted(range(len(specs)), key=lambda i: (rank.get(specs[i].seed, len(rank)), i))
    return [specs[i] for i in order]


def _unique_labels(groups: list[tuple[str, dict[str, Any]]]) -> list[str]:
    """Labels that collide (or are too long for a directory name) get a digest of what made them."""
    counts: dict[str, int] = {}
    for label, _ in groups:
        counts[label] = counts.get(label, 0) + 1
    out = []
    for label, origin in groups:
        if counts[label] > 1 or len(label) > _MAX_NAME:
            label = f"{label[: _MAX_NAME - 9]}~{_digest(origin)}"
        out.append(label)
    return out


def _leaves(key: str, value: Any) -> Iterator[str]:
    if isinstance(value, dict) and value:
        for k, v in value.items():
            yield from _leaves(f"{key}.{k}", v)
    else:
        yield key


def varied_keys(cfg: SweepConfig) -> list[str]:
    """The dotted leaf keys a sweep changes (config sets first, then the grid): report columns."""
    keys: dict[str, None] = {}
    for entry in cfg.configs:
        for key, value in entry.set.items():
            keys.update(dict.fromkeys(_leaves(key, value)))
    for key, values in cfg.grid.items():
        for value in values:
            keys.update(dict.fromkeys(_leaves(key, value)))
    return list(keys)


# ---------------------------------------------------------------------------- running
@dataclass
class SweepResult:
    """What a sweep did; ``failed`` holds (run id, message, is_user_error)."""

    out: Path
    runs: int
    skipped: int
    ran: int
    failed: list[tuple[str, str, bool]] = field(default_factory=list)
    stopped: int | None = None
    """The signal that stopped the sweep (SIGTERM/SIGINT), or None."""
    diverged: list[str] = field(default_factory=list)
    """Runs that stopped on a non-finite number (their outputs are written: not failures)."""

    @property
    def exit_code(self) -> int:
        if not self.failed:
            return 0
        return 2 if all(user for _, _, user in self.failed) else 1

    def line(self) -> str:
        return (
            f"sweep: {self.runs} runs ({self.skipped} already done, {self.ran} ran, "
            f"{len(self.failed)} failed) in {self.out}/"
        )


def _one_thread() -> None:
    """Parallel runs share the cores: one BLAS/torch thread each (torch reads these at import)."""
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.set_num_threads(1)


def _has_checkpoint(learning: bool, d: Path) -> bool:
    """Whether a partial run left a checkpoint (then it continues from there)."""
    return checkpoints.exists(RunDir(d).checkpoint(learning))


def _run_or_continue(sc: Scenario, out: Path) -> dict[str, Any]:
    if _has_checkpoint(sc.learning, out):
        try:
            return run_to_dir(sc, out, resume=True, progress=False)
        except ConfigError:  # a checkpoint of another config: start over
            shutil.rmtree(out)
    return run_to_dir(sc, out, progress=False)


def _run_one(data: dict[str, Any], path: str, one_thread: bool) -> dict[str, Any]:
    """Worker entry point (module level, so spawn and Dask can pickle it).

    Returns a plain dict rather than raising, so no exception has to survive pickling.
    """
    out = Path(path)
    if stopping.requested() is not None:  # the sweep is stopping: do not start
        return {"ok": False, "stopped": True, "error": "not started"}
    try:
        sc = scenario_from_dict(data)
        if one_thread and sc.learning:
            _one_thread()
        summary = _run_or_continue(sc, out)
    except stopping.Stopped as exc:
        return {"ok": False, "stopped": True, "error": str(exc)}
    except ConfigError as exc:
        return {"ok": False, "error": str(exc), "user": True}
    except RunDiverged as exc:  # a result: its outputs are written, the sweep goes on
        return {"ok": True, "diverged": str(exc.cause)}
    except Exception as exc:
        with contextlib.suppress(OSError):
            write_text(RunDir(out).error, traceback.format_exc())
        return {
            "ok": False,
            "error": f"{type(exc).__name__}: {exc} (traceback in {RunDir(out).error})",
            "user": False,
        }
    return {"ok": True, "wall_s": summary.get("wall_s")}


class _InlineExecutor(cf.Executor):
    """``--workers 0``: run each task in this process when submitted (debugging, tests)."""

    def submit(self, fn, /, *args, **kwargs):  # type: ignore[no-untyped-def, override]
        fut: cf.Future[Any] = cf.Future()
        try:
            fut.set_result(fn(*args, **kwargs))
        except Exception as exc:
            fut.set_exception(exc)
        return fut


def _dask_client(scheduler: str) -> Any:
    try:
        from distributed import Client
    except ImportError:
        raise ConfigError(
            "--backend", "dask needs the distributed package: pip install 'cosim-3dpg[dask]'"
        ) from None
    try:
        return Client(scheduler, timeout=20)
    except (OSError, TimeoutError, ValueError) as exc:
        raise ConfigError("--scheduler", f"cannot connect to {scheduler}: {exc}") from None


@contextlib.contextmanager
def _executor(
    backend: str, workers: int, client: Any, n_tasks: int
) -> Iterator[tuple[cf.Executor, bool]]:
    """The executor and whether its runs share cores (then one thread each)."""
    if backend == "dask":
        yield client.get_executor(), True
    elif workers == 0:
        yield _InlineExecutor(), False
    else:
        import multiprocessing

        n = max(1, min(workers, n_tasks))
        ex = cf.ProcessPoolExecutor(
            n, mp_context=multiprocessing.get_context("spawn"), initializer=stopping.install
        )
        try:
            yield ex, n > 1
        except BaseException:
            _stop(ex)
            raise
        ex.shutdown(wait=True)


def _forward(ex: cf.Executor) -> None:
    """Pass a stop request to the local worker processes (each finishes its step, writes a
    checkpoint and returns); a Dask cluster's workers are the cluster's business."""
    procs = list((getattr(ex, "_processes", None) or {}).values())  # public only in 3.14+
    for proc in procs:
        with contextlib.suppress(OSError, ValueError):
            os.kill(proc.pid, stopping.FORWARD)


def _stop(ex: cf.ProcessPoolExecutor) -> None:
    """Ctrl-C: drop the queued runs and end the running ones now, rather than letting each
    worker finish the runs already handed to it (their partial dirs are redone next time)."""
    procs = list((getattr(ex, "_processes", None) or {}).values())  # public only in 3.14+
    ex.shutdown(wait=False, cancel_futures=True)
    for proc in procs:
        proc.terminate()
    for proc in procs:
        proc.join(timeout=10)


def _scan(specs: list[RunSpec], out: Path) -> tuple[list[RunSpec], set[str]]:
    """Finished runs are kept (if their config matches); partial ones without a checkpoint
    are deleted."""
    todo, done = [], set()
    for spec in specs:
        files = SweepDir(out).run(spec.id)
        d = files.path
        if files.finished:
            stored = files.config.read_text() if files.config.is_file() else ""
            if not same_scenario(stored, scenario_from_dict(spec.data)):
                raise ConfigError(
                    str(d),
                    "holds a finished run of a different config; use another --out or delete it",
                )
            checkpoints.tidy_finished(d)  # what a kill during its last writes left
            done.add(spec.id)
            continue
        if d.exists():
            if not d.is_dir():
                raise ConfigError(str(d), "exists and is not a directory")
            if not SweepDir(out).index.is_file():
                raise ConfigError(
                    str(d), f"exists but is not a finished run and {out} has no {INDEX}"
                )
            if not _has_checkpoint(spec.data.get("learner") is not None, d):
                shutil.rmtree(d)
        todo.append(spec)
    return todo, done


def _finished_status(d: Path) -> str:
    """``done``, or ``diverged`` for a learning run that stopped on a non-finite number."""
    try:
        summary = json.loads(RunDir(d).summary.read_text())
    except (OSError, ValueError):
        return "done"
    return "diverged" if summary.get("status") == "diverged" else "done"


def _index(
    file: Path,
    overrides: list[str],
    cfg: SweepConfig,
    specs: list[RunSpec],
    status: dict[str, str],
    errors: dict[str, str],
) -> dict[str, Any]:
    runs = []
    for s in specs:
        row: dict[str, Any] = {
            "id": s.id,
            "label": s.label,
            "config": s.config,
            "overrides": s.overrides,
            "seed": s.seed,
            "status": status[s.id],
        }
        if s.id in errors:
            row["error"] = errors[s.id]
        runs.append(row)
    return {
        "scenario": str(file),
        "overrides": overrides,
        "sweep": to_dict(cfg),
        "keys": varied_keys(cfg),
        "runs": runs,
    }


def _outcome(fut: cf.Future[dict[str, Any]]) -> dict[str, Any]:
    try:
        return fut.result()
    except Exception as exc:  # the worker itself died (e.g. killed for memory)
        return {"ok": False, "error": f"{type(exc).__name__}: {exc}", "user": False}


def _record(
    run_id: str,
    res: dict[str, Any],
    result: SweepResult,
    status: dict[str, str],
    errors: dict[str, str],
) -> None:
    if res.get("stopped"):  # stopped on request: resumable (from its checkpoint), not failed
        status[run_id] = "stopped" if res["error"] != "not started" else "pending"
        return
    result.ran += 1
    if res["ok"]:
        status[run_id] = "diverged" if res.get("diverged") else "done"
        if res.get("diverged"):
            errors[run_id] = res["diverged"]
            result.diverged.append(run_id)
        return
    status[run_id] = "failed"
    errors[run_id] = res["error"]
    result.failed.append((run_id, res["error"], bool(res["user"])))


def _warm_kernels(todo: list[Any]) -> None:
    """Compile (first time on a machine) or load the compiled engine's kernels here, once,
    so that the local workers load them from the on-disk cache instead of each compiling."""
    if not any(s.data.get("learner") is None for s in todo):
        return
    from channels.compiled import numba_missing, warm_up

    if numba_missing() is None:
        warm_up()


# ---------------------------------------------------------------------------- the lock
_HELD: set[str] = set()
"""The lock files this process holds (a lock naming this pid is otherwise a stale one)."""


def _holder(path: Path) -> tuple[bytes, dict[str, Any] | None] | None:
    """The lock's raw content and holder (None: unreadable), or None when there is no lock.

    A lock just created may not be written yet: unreadable content is read again for a
    moment before it counts as garbage."""
    raw = b""
    for _ in range(10):
        try:
            raw = path.read_bytes()
        except FileNotFoundError:
            return None
        except OSError:
            raw = b""
        try:
            holder = json.loads(raw)
        except ValueError:
            holder = None
        if (
            isinstance(holder, dict)
            and type(holder.get("pid")) is int
            and holder["pid"] > 0
            and isinstance(holder.get("host"), str)
        ):
            return raw, holder
        time.sleep(0.05)
    return raw, None


def _gone(path: Path, holder: dict[str, Any]) -> bool:
    """Whether the holder is a process of this host that no longer runs."""
    if holder["host"] != socket.gethostname():
        return False  # cannot be checked from here
    pid = holder["pid"]
    if pid == os.getpid():  # e.g. a container restarted with the same pids
        return str(path.absolute()) not in _HELD
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    except PermissionError:  # another user's process
        return False
    return False


def _describe(holder: dict[str, Any]) -> str:
    return f"pid {holder['pid']} on {holder['host']}, started {holder.get('started', '?')}"


def _take_over(path: Path, seen: bytes) -> bool:
    """Remove the stale lock ``path`` if it still holds ``seen``: it is moved aside first,
    so that of two sweeps taking it over at once only one removes it, and a fresh lock
    moved aside by mistake is put back."""
    aside = path.with_name(f"{path.name}.{os.getpid()}.stale")
    try:
        os.replace(path, aside)
    except FileNotFoundError:
        return False  # another sweep removed it first
    try:
        if aside.read_bytes() != seen:  # another sweep took it over meanwhile
            with contextlib.suppress(OSError):  # unless a third one holds it by now
                os.link(aside, path)
            return False
    finally:
        aside.unlink(missing_ok=True)
    return True


@contextlib.contextmanager
def sweep_lock(out: Path) -> Iterator[None]:
    """Hold ``OUT/.sweep.lock`` for the duration: one sweep at a time per directory.

    Two sweeps into one directory would run the same runs at once, each deleting the
    other's partial run directories and overwriting the other's ``sweep.json``, so the
    second refuses (one ``--out`` error line) before it writes or deletes anything. The
    lock is a file created with ``O_CREAT | O_EXCL``, so of two sweeps starting at once
    exactly one gets it; it holds the holder's pid, host and start time, and is removed
    when the sweep ends, however it ends short of a kill. A sweep killed outright (SIGKILL,
    a second Ctrl-C, a crash of the machine) leaves it behind: a lock of this host whose
    process no longer exists, or one that cannot be read, is taken over with one warning
    line. A lock of another host (OUT on shared storage, as the Dask backend needs) cannot
    be checked from here: it is honoured, and the error says how to remove it if that
    host's sweep is gone.
    """
    created = not out.exists()
    out.mkdir(parents=True, exist_ok=True)
    path = SweepDir(out).lock
    mine = json.dumps(
        {
            "pid": os.getpid(),
            "host": socket.gethostname(),
            "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        }
    ).encode()
    for _ in range(10):
        try:
            fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            pass
        else:
            with os.fdopen(fd, "wb") as fh:
                fh.write(mine)
            break
        seen = _holder(path)
        if seen is None:
            continue  # removed meanwhile
        raw, holder = seen
        if holder is not None and not _gone(path, holder):
            if holder["host"] == socket.gethostname():
                how = f"wait for it to end or stop it (if that pid is no sweep, delete {path})"
            else:
                how = f"if that sweep is no longer running, delete {path} and run again"
            raise ConfigError(
                "--out", f"{out} is in use by another sweep ({_describe(holder)}); {how}"
            )
        if _take_over(path, raw):
            what = (
                f"of a sweep that is no longer running ({_describe(holder)})"
                if holder is not None
                else "that cannot be read"
            )
            print(f"warning: {path}: taking over a lock {what}", file=sys.stderr, flush=True)
    else:
        raise ConfigError("--out", f"could not take the lock {path}; run again")
    key = str(path.absolute())
    _HELD.add(key)
    try:
        yield
    finally:
        _HELD.discard(key)
        with contextlib.suppress(OSError):
            if path.read_bytes() == mine:  # still ours
                path.unlink()
        if created:  # nothing else was written (e.g. the scheduler was unreachable)
            with contextlib.suppress(OSError):
                out.rmdir()


def run_sweep(
    file: Path,
    out: Path,
    overrides: Sequence[str] = (),
    workers: int = 1,
    backend: str = "local",
    scheduler: str | None = None,
    progress: bool | None = None,
    limits: tuple[int, int] | None = None,
) -> SweepResult:
    """Run every combination of ``file``'s sweep section into ``out`` (resumable).

    ``limits``: (memory, disk) in bytes; the sweep is refused before it starts when a run
    would need more memory than its share (``workers`` run at once) or all the runs'
    outputs more disk (see :mod:`cosim.resources`)."""
    overrides = list(overrides)
    data = with_overrides(read_yaml(file), overrides)
    if data.get("sweep") is None:
        raise ConfigError("sweep", "is required for cosim sweep (e.g. sweep: {seeds: [0, 1, 2]})")
    if backend not in ("local", "dask"):
        raise ConfigError("--backend", f"must be local or dask, got {backend!r}")
    if workers < 0:
        raise ConfigError("--workers", f"must be >= 0, got {workers}")
    if backend == "dask" and not scheduler:
        raise ConfigError("--scheduler", "is required with --backend dask (e.g. tcp://host:8786)")
    cfg = build(SweepConfig, data["sweep"], "sweep")
    specs = plan(data, cfg)
    if out.exists() and not out.is_dir():
        raise ConfigError("--out", f"{out} exists and is not a directory")
    if limits is not None:
        from cosim.resources import check_sweep_limits

        scenarios = [(s.id, scenario_from_dict(s.data)) for s in specs]
        check_sweep_limits(scenarios, max(1, workers), *limits)
    with sweep_lock(out):  # before anything in OUT is written or deleted
        return _run_locked(file, out, overrides, cfg, specs, workers, backend, scheduler, progress)


def _run_locked(
    file: Path,
    out: Path,
    overrides: list[str],
    cfg: SweepConfig,
    specs: list[RunSpec],
    workers: int,
    backend: str,
    scheduler: str | None,
    progress: bool | None,
) -> SweepResult:
    todo, done = _scan(specs, out)
    todo = seed_major(todo, cfg.seeds)
    client = _dask_client(scheduler) if backend == "dask" and todo and scheduler else None
    status = {s.id: (_finished_status(out / s.id) if s.id in done else "pending") for s in specs}
    errors: dict[str, str] = {}
    out.mkdir(parents=True, exist_ok=True)

    def save() -> None:
        write_json(SweepDir(out).index, _index(file, overrides, cfg, specs, status, errors))

    save()
    result = SweepResult(out, len(specs), len(done), 0)
    if not todo:
        return result
    if backend == "local" and workers > 0:
        _warm_kernels(todo)
    try:
        with (
            _executor(backend, workers, client, len(todo)) as (ex, one_thread),
            Progress(len(todo), "sweep", enabled=progress) as bar,
        ):
            # the first submit spawns the local workers (inline runs must stay stoppable)
            spawning = backend == "local" and workers > 0
            with stopping.blocked() if spawning else contextlib.nullcontext():
                futures = {
                    ex.submit(_run_one, s.data, str(out / s.id), one_thread): s for s in todo
                }
            pending = set(futures)
            try:
                while pending:
                    done_now, pending = cf.wait(
                        pending, timeout=0.25, return_when=cf.FIRST_COMPLETED
                    )
                    for fut in done_now:
                        if not fut.cancelled():
                            _record(futures[fut].id, _outcome(fut), result, status, errors)
                    if done_now:
                        save()
                        extra = f"{len(result.failed)} failed" if result.failed else ""
                        bar.update(result.ran, extra)
                    signum = stopping.requested()
                    if signum is not None and result.stopped is None:
                        result.stopped = signum  # queued runs stay pending, running ones stop
                        for fut in pending:
                            fut.cancel()
                        _forward(ex)
            except BaseException:  # a second Ctrl-C: drop everything; sweep.json says what is left
                for fut in futures:
                    fut.cancel()
                raise
            save()
    finally:
        if client is not None:
            client.close()
    return result


__all__ = [
    "ConfigEntry",
    "RunSpec",
    "SweepConfig",
    "SweepResult",
    "plan",
    "run_sweep",
    "seed_major",
    "sweep_lock",
    "varied_keys",
]
