"""Tests of the task interface: spec checks, config registry, metadata, lazy imports."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from dataclasses import dataclass

import numpy as np
import pytest

from cosim.tasks import SpreadConfig, Task, TaskConfig, TaskSpec, build_task
from cosim.tasks.base import check_actions, param

ALLOWED_METADATA = {"doc", "ge", "gt", "le", "lt", "choices"}


def test_registry_holds_both_kinds() -> None:
    assert TaskConfig.registry["spread"].__name__ == "SpreadConfig"
    assert TaskConfig.registry["pettingzoo"].__name__ == "PettingZooConfig"


@pytest.mark.parametrize("kind", sorted(TaskConfig.registry))
def test_every_field_documented_and_default_valid(kind: str) -> None:
    cls = TaskConfig.registry[kind]
    assert kind == cls.KIND
    for f in dataclasses.fields(cls):
        assert isinstance(f.metadata.get("doc"), str) and f.metadata["doc"], f.name
        assert set(f.metadata) <= ALLOWED_METADATA, f.name
    cfg = cls()  # real defaults: constructible without arguments
    with pytest.raises(dataclasses.FrozenInstanceError):
        setattr(cfg, dataclasses.fields(cls)[0].name, None)


def test_duplicate_kind_is_rejected() -> None:
    with pytest.raises(
        TypeError,
        match=r"^KIND: 'spread' is already registered by cosim\.tasks\.spread\.SpreadConfig; "
        r".*Other defines it again$",
    ):

        @dataclass(frozen=True)
        class Other(TaskConfig):
            KIND = "spread"

    assert TaskConfig.registry["spread"] is SpreadConfig


def test_metadata_bounds_and_choices_are_enforced() -> None:
    @dataclass(frozen=True)
    class Probe(TaskConfig):
        x: int = param(1, doc="x", ge=1, lt=5)
        mode: str = param("a", doc="mode", choices=("a", "b"))

    Probe(x=4, mode="b")
    with pytest.raises(ValueError, match=r"^x: must be >= 1, got 0$"):
        Probe(x=0)
    with pytest.raises(ValueError, match=r"^x: must be < 5, got 5$"):
        Probe(x=5)
    with pytest.raises(ValueError, match=r"^mode: must be one of a, b, got 'c'$"):
        Probe(mode="c")


def test_task_spec_checks_lengths() -> None:
    TaskSpec(2, (6, 6), (2, 2), 25)
    with pytest.raises(ValueError, match=r"^obs_dims:"):
        TaskSpec(2, (6,), (2, 2), 25)
    with pytest.raises(ValueError, match=r"^act_dims:"):
        TaskSpec(2, (6, 6), (2, 0), 25)
    with pytest.raises(ValueError, match=r"^horizon:"):
        TaskSpec(2, (6, 6), (2, 2), 0)


def test_build_task_returns_a_task() -> None:
    task = build_task(SpreadConfig())
    assert isinstance(task, Task)
    with pytest.raises(TypeError, match="expected a TaskConfig"):
        build_task({"kind": "spread"})  # type: ignore[arg-type]


def test_check_actions_clips_and_validates() -> None:
    out = check_actions([np.array([2.0, -0.5]), [-3.0, 1.0]], (2, 2))
    np.testing.assert_array_equal(out[0], [1.0, -0.5])
    np.testing.assert_array_equal(out[1], [-1.0, 1.0])
    with pytest.raises(ValueError, match="expected 2 actions"):
        check_actions([np.zeros(2)], (2, 2))
    with pytest.raises(ValueError, match=r"actions\[1\]: expected 2 numbers"):
        check_actions([np.zeros(2), np.zeros(3)], (2, 2))
    with pytest.raises(ValueError, match=r"actions\[0\]: contains non-finite"):
        check_actions([np.array([np.nan, 0.0]), np.zeros(2)], (2, 2))


def test_import_does_not_load_pettingzoo() -> None:
    code = (
        "import sys, cosim.tasks; "
        "print(any(m in sys.modules for m in ('pettingzoo', 'mpe2', 'gymnasium')))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
