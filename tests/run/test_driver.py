"""The one run loop (cosim.driver.drive) on a scripted run: stops, boundaries, checkpoints
and stop requests, whatever kind of run it drives."""

from __future__ import annotations

import signal
from collections.abc import Iterator
from pathlib import Path

import pytest

from cosim import stopping
from cosim.driver import drive
from cosim.stopping import Stopped


class Scripted:
    """Stretches of 3 steps, a boundary every second stop, a checkpoint every fourth."""

    def __init__(self, stop_request_at: int | None = None) -> None:
        self.steps_done = 0
        self.log: list[str] = []
        self.stop_request_at = stop_request_at

    def stops(self, steps: int) -> range:
        return range(self.steps_done + 3, steps + 1, 3)

    def advance(self, step: int) -> None:
        self.log.append(f"advance {self.steps_done}->{step}")
        self.steps_done = step
        if step == self.stop_request_at:
            stopping.request(signal.SIGTERM)

    def at_boundary(self) -> bool:
        return self.steps_done % 6 == 0

    def checkpoint_due(self, step: int, steps: int) -> bool:
        return step % 12 == 0 and step < steps

    def save_checkpoint(self, path: Path) -> None:
        self.log.append(f"save {path.name} at {self.steps_done}")

    def bar_text(self) -> str:
        return ""

    def finish(self) -> None:
        self.log.append("finish")


@pytest.fixture(autouse=True)
def no_pending_stop() -> Iterator[None]:
    stopping._state["signum"] = None
    yield
    stopping._state["signum"] = None


def test_due_checkpoints_at_boundaries_only_and_finish_last(tmp_path: Path) -> None:
    run = Scripted()
    drive(run, 24, "t", progress=False, checkpoint=tmp_path / "ck", stop_path=tmp_path / "ck")
    saves = [e for e in run.log if e.startswith("save")]
    assert saves == ["save ck at 12"]  # 24 is the end: its outputs replace a checkpoint
    assert run.log[-1] == "finish" and run.steps_done == 24
    assert len([e for e in run.log if e.startswith("advance")]) == 8


def test_no_checkpoint_path_writes_none(tmp_path: Path) -> None:
    run = Scripted()
    drive(run, 24, "t", progress=False)
    assert not [e for e in run.log if e.startswith("save")]


def test_a_stop_request_waits_for_the_next_boundary_and_checkpoints(tmp_path: Path) -> None:
    run = Scripted(stop_request_at=9)  # not a boundary: the run goes on to step 12
    with pytest.raises(Stopped) as stop:
        drive(run, 30, "t", progress=False, checkpoint=None, stop_path=tmp_path / "ck")
    assert (stop.value.step, stop.value.checkpointed) == (12, True)
    assert run.log[-1] == "save ck at 12" and "finish" not in run.log


def test_a_stop_request_without_a_stop_path_stops_without_a_checkpoint() -> None:
    run = Scripted(stop_request_at=6)
    with pytest.raises(Stopped) as stop:
        drive(run, 30, "t", progress=False)
    assert (stop.value.step, stop.value.checkpointed) == (6, False)


def test_a_stop_request_at_the_last_step_lets_the_run_finish(tmp_path: Path) -> None:
    run = Scripted(stop_request_at=30)
    drive(run, 30, "t", progress=False, stop_path=tmp_path / "ck")
    assert run.log[-1] == "finish"


def test_bench_step_splits_a_learning_step_into_training_and_the_rest() -> None:
    from cosim.bench import _grid_shape, bench_step, step_scenario
    from cosim.scenario import scenario_from_dict

    assert [_grid_shape(n) for n in (2, 8, 16, 7)] == [(1, 2), (2, 4), (4, 4), (1, 7)]
    sc = scenario_from_dict(step_scenario(8, {"kind": "random"}, 50))
    assert sc.network.topology.kind == "grid" and sc.task.n_landmarks == 8
    assert sc.network.slots_per_step == 1
    many = scenario_from_dict(step_scenario(8, {"kind": "random"}, 50, slots_per_step=8))
    assert many.network.slots_per_step == 8
    line = bench_step(2, steps=30, train_steps=10, slots_per_step=2)
    assert line["slots_per_step"] == 2
    assert line["nontrain_ms_per_step"] > 0 and line["train_ms_per_step"] > 0
    share = line["nontrain_ms_per_step"] / (
        line["nontrain_ms_per_step"] + line["train_ms_per_step"]
    )
    assert line["nontrain_share"] == share and 0 < share < 1
