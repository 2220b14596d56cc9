"""``cosim pack SWEEP DEST``: the finished runs of a sweep, small enough to keep.

A full run directory holds the trained learners (about 9 MB for the paper's nets) and every
delivery; a report needs neither once the post-hoc evaluation is done. A packed sweep keeps,
for each finished run, ``config.yaml``, ``summary.json``, ``epochs.parquet``,
``aoi.parquet`` and ``evaluations.json`` (evaluated first when ``eval_episodes`` > 0), plus
the sweep's index restricted to those runs. ``cosim report`` reads it like the sweep itself,
alone or beside other parts of the same sweep file (other seeds, run elsewhere or later),
and its reports equal the full sweep's: the same tables, figures and post-hoc rewards.

Writes into a fresh directory beside ``DEST`` and renames it into place when complete, so an
interrupted pack leaves nothing half-written.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

from cosim.configload import ConfigError
from cosim.outputs import write_json
from cosim.results import Run, evaluate_runs, load_sweep
from cosim.rundir import AOI, CONFIG, EPOCHS, EVALUATIONS, SUMMARY, SweepDir

__all__ = ["KEPT", "pack_sweep"]

COPIED = (CONFIG, EPOCHS, AOI)
"""The files of a run that a packed sweep copies as they are."""
KEPT = (*COPIED, EVALUATIONS, SUMMARY)
"""Every file of a packed run: the copies, the evaluations that hold, then the summary (last:
the completion mark)."""


def pack_sweep(
    src: Path,
    dest: Path,
    *,
    eval_episodes: int = 0,
    workers: int = 1,
    progress: Callable[[str], None] | None = None,
) -> int:
    """Pack the finished runs of the sweep at ``src`` into ``dest`` (evaluating them first
    in ``workers`` processes); the number packed."""
    sw = load_sweep(src)
    if dest.exists():
        raise ConfigError(str(dest), "already exists; pack into a new directory")
    runs = list(sw.runs())
    if not runs:
        raise ConfigError(str(src), "has no finished runs to pack")
    fresh: dict[str, float] = {}
    if eval_episodes > 0:
        learned = [(e.id, run) for e, run in runs if run.files.learners.is_file()]
        rewards = evaluate_runs([run for _, run in learned], eval_episodes, workers)
        fresh = dict(zip([i for i, _ in learned], rewards, strict=True))
        if progress is not None:
            progress(f"evaluated {len(learned)} runs on {eval_episodes} episodes")
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{dest.name}.", dir=dest.parent))
    try:
        for e, run in runs:
            (tmp / e.id).mkdir(parents=True, exist_ok=True)
            for name in COPIED:
                if (run.path / name).is_file():
                    shutil.copyfile(run.path / name, tmp / e.id / name)
            kept = _evaluations(run, fresh.get(e.id), eval_episodes)
            if kept:
                write_json(tmp / e.id / EVALUATIONS, kept)
            shutil.copyfile(run.files.summary, tmp / e.id / SUMMARY)  # last, as in a run
        index = json.loads(SweepDir(src).index.read_text())
        done = {e.id for e, _ in runs}
        index["runs"] = [r for r in index.get("runs", []) if r.get("id") in done]
        index["packed_from"] = str(src)
        write_json(SweepDir(tmp).index, index)
        _readable(tmp)
        tmp.rename(dest)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return len(runs)


def _evaluations(run: Run, reward: float | None, episodes: int) -> list[dict[str, Any]]:
    """What the packed run keeps: the evaluations that hold for its learners, with the one
    just made (also when the source could not be written)."""
    if reward is None:
        return run.kept_evaluations()
    kept = [
        e for e in run.kept_evaluations() if (e.get("episodes"), e.get("seed")) != (episodes, 0)
    ]
    digest = run.learners_digest()
    return [*kept, {"episodes": episodes, "seed": 0, "learners_sha256": digest, "reward": reward}]


def _readable(root: Path) -> None:
    """Directories as the umask gives new ones (``mkdtemp`` makes them private)."""
    umask = os.umask(0)
    os.umask(umask)
    for d in [root, *(p for p in root.rglob("*") if p.is_dir())]:
        d.chmod(0o777 & ~umask)
