"""Run a scenario into a result directory (network-only or learning)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from cosim.configload import ConfigError
from cosim.rundir import RunDir
from cosim.scenario import Scenario


def run_to_dir(
    sc: Scenario, out: Path, *, resume: bool = False, progress: bool | None = None
) -> dict[str, Any]:
    """Run ``sc`` and write its results under ``out``; returns the summary."""
    if out.exists() and not out.is_dir():
        raise ConfigError("--out", f"{out} exists and is not a directory")
    if sc.learning:
        from cosim.lockstep import run_learning

        return run_learning(sc, out, resume=resume, progress=progress)
    from cosim.netrun import run_traffic, write_run_outputs

    checkpoint = RunDir(out).checkpoint(learning=False)
    res = run_traffic(sc, progress=progress, checkpoint=checkpoint, resume=resume)
    return write_run_outputs(sc, res, out)
