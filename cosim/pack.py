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
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path

from cosim.configload import ConfigError
from cosim.outputs import write_json
from cosim.results import evaluate_runs, load_sweep
from cosim.rundir import AOI, CONFIG, EPOCHS, EVALUATIONS, SUMMARY, SweepDir

__all__ = ["KEPT", "pack_sweep"]

KEPT = (CONFIG, EPOCHS, AOI, EVALUATIONS, SUMMARY)
"""The files of a run that a packed sweep keeps (summary last: the completion mark)."""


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
    if eval_episodes > 0:
        learned = [run for _, run in runs if run.files.learners.is_file()]
        evaluate_runs(learned, eval_episodes, workers)
        if progress is not None:
            progress(f"evaluated {len(learned)} runs on {eval_episodes} episodes")
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{dest.name}.", dir=dest.parent))
    try:
        for e, run in runs:
            for name in KEPT:
                f = run.path / name
                if f.is_file():
                    (tmp / e.id).mkdir(parents=True, exist_ok=True)
                    shutil.copyfile(f, tmp / e.id / name)
        index = json.loads(SweepDir(src).index.read_text())
        done = {e.id for e, _ in runs}
        index["runs"] = [r for r in index.get("runs", []) if r.get("id") in done]
        index["packed_from"] = str(src)
        write_json(SweepDir(tmp).index, index)
        tmp.rename(dest)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return len(runs)
