"""The ``sweep`` section of a scenario: named configs, a grid over dotted keys, seeds.

Configuration only (nothing here runs a sweep; see :mod:`cosim.sweep`), so that validating
a scenario never imports the run layer.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Any

from channels.fields import FieldError

__all__ = ["ConfigEntry", "SweepConfig"]

_KEY = re.compile(r"[A-Za-z_]\w*(\.[A-Za-z_]\w*)*")
_UNSAFE = re.compile(r"[^A-Za-z0-9._=,+^-]+")


def _sanitise(text: str) -> str:
    return _UNSAFE.sub("_", text).strip("._")


def _check_key(key: str, where: str) -> None:
    if not _KEY.fullmatch(key):
        raise FieldError(where, "not a dotted scenario key like network.channel.p")
    if key == "seed":
        raise FieldError(where, "seeds are set by sweep.seeds")
    if key.split(".")[0] == "sweep":
        raise FieldError(where, "a sweep cannot vary its own sweep section")


@dataclass(frozen=True)
class ConfigEntry:
    """A named override set, e.g. the paper's "centralized" run beside a grid over p."""

    label: str = field(metadata={"doc": "name of this config in run ids and reports"})
    set: dict[str, Any] = field(
        default_factory=dict,
        metadata={"doc": "dotted scenario key -> value, applied before the grid"},
    )
    with_grid: bool = field(
        default=True, metadata={"doc": "cross with sweep.grid (false: once per seed, beside it)"}
    )

    def __post_init__(self) -> None:
        if not _sanitise(self.label):
            raise FieldError("label", f"must contain a letter or digit, got {self.label!r}")
        for key in self.set:
            _check_key(key, f"set.{key}")


@dataclass(frozen=True)
class SweepConfig:
    """What ``cosim sweep`` runs: configs x product(grid) x seeds."""

    seeds: tuple[int, ...] = field(
        default=(0,), metadata={"doc": "root seeds; every config runs each"}
    )
    grid: dict[str, list[Any]] = field(
        default_factory=dict, metadata={"doc": "dotted scenario key -> values (cartesian product)"}
    )
    configs: tuple[ConfigEntry, ...] = field(
        default=(), metadata={"doc": "named override sets (default: one unnamed config)"}
    )

    def __post_init__(self) -> None:
        if not self.seeds:
            raise FieldError("seeds", "must list at least one seed")
        for k, s in enumerate(self.seeds):
            if s < 0:
                raise FieldError(f"seeds[{k}]", f"must be >= 0, got {s}")
        if len(set(self.seeds)) != len(self.seeds):
            raise FieldError("seeds", "each seed may appear once")
        for key, values in self.grid.items():
            _check_key(key, f"grid.{key}")
            if not values:
                raise FieldError(f"grid.{key}", "must list at least one value")
        labels: dict[str, int] = {}
        for k, entry in enumerate(self.configs):
            if entry.label in labels:
                raise FieldError(
                    f"configs[{k}].label",
                    f"{entry.label!r} is also configs[{labels[entry.label]}]",
                )
            labels[entry.label] = k
            if entry.with_grid:
                for key in entry.set:
                    if key in self.grid:
                        raise FieldError(f"configs[{k}].set.{key}", "is also a grid key")
