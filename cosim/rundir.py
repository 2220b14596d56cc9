"""The files of run and sweep directories, named in one place.

Runs write these files, sweeps look for them to decide what is finished or resumable, and
the results API and the reports read them: all of them take the names from here. The
module imports nothing of the project, so every layer may use it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

__all__ = ["CHECKPOINTS", "RUN_FILES", "RunDir", "SweepDir"]

CONFIG = "config.yaml"
SUMMARY = "summary.json"
EPOCHS = "epochs.parquet"
AOI = "aoi.parquet"
DELIVERIES = "deliveries.parquet"
LEARNERS = "learners.pt"
LEARNING_CHECKPOINT = "checkpoint.pt"
NETWORK_CHECKPOINT = "checkpoint.npz"
ERROR = "error.txt"
EVALUATIONS = "evaluations.json"

RUN_FILES = (CONFIG, DELIVERIES, AOI, EPOCHS, LEARNERS, SUMMARY)
"""What a finished run directory holds (a network-only run has no epochs or learners)."""
CHECKPOINTS = (LEARNING_CHECKPOINT, NETWORK_CHECKPOINT)


def log_parts_glob(checkpoint: str) -> str:
    """The append-only log parts that belong to the checkpoint file ``checkpoint``."""
    return f"{Path(checkpoint).stem}.log-*.npz"


@dataclass(frozen=True)
class RunDir:
    """One run's directory: the path of each file a run writes there."""

    path: Path

    @property
    def config(self) -> Path:
        """The resolved scenario, written first (a directory with it but no summary is an
        unfinished run)."""
        return self.path / CONFIG

    @property
    def summary(self) -> Path:
        """Written last: its presence is what makes a run finished."""
        return self.path / SUMMARY

    @property
    def epochs(self) -> Path:
        return self.path / EPOCHS

    @property
    def aoi(self) -> Path:
        return self.path / AOI

    @property
    def deliveries(self) -> Path:
        return self.path / DELIVERIES

    @property
    def learners(self) -> Path:
        return self.path / LEARNERS

    @property
    def evaluations(self) -> Path:
        """Post-hoc evaluations of the final learners, kept so that a report need not
        evaluate again, and so that a packed run (no ``learners.pt``) still has them."""
        return self.path / EVALUATIONS

    @property
    def error(self) -> Path:
        """The traceback of a sweep run that failed on an unexpected error."""
        return self.path / ERROR

    def checkpoint(self, learning: bool) -> Path:
        """The checkpoint a learning (torch) or network-only (npz) run keeps while running."""
        return self.path / (LEARNING_CHECKPOINT if learning else NETWORK_CHECKPOINT)

    @property
    def finished(self) -> bool:
        return self.summary.is_file()


@dataclass(frozen=True)
class SweepDir:
    """A sweep's output directory: its index, its lock and one run directory per run."""

    path: Path

    INDEX = "sweep.json"
    LOCK = ".sweep.lock"

    @property
    def index(self) -> Path:
        """The sweep's record of its runs and their status (what makes a sweep directory)."""
        return self.path / self.INDEX

    @property
    def lock(self) -> Path:
        return self.path / self.LOCK

    def run(self, name: str) -> RunDir:
        """The run directory ``name`` (``<group>/seed_<s>``) under the sweep."""
        return RunDir(self.path / name)
