"""Keeping freed memory in the heap (learners.heap): set once, refused when misspelt, and
no change to what a run computes."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

ROOT = Path(__file__).resolve().parents[2]
TINY = ROOT / "scenarios" / "tiny" / "multihop_split_d4.yaml"
COSIM_RUN = [sys.executable, "-m", "cosim", "run", str(TINY)]
ENTITY = "learner.actor={kind: entity, sets: [0, 4, 8, 3], width: 8, layers: 1, heads: 2}"
glibc = pytest.mark.skipif(
    not sys.platform.startswith("linux") or os.confstr("CS_GNU_LIBC_VERSION") is None,
    reason="the thresholds are glibc's",
)


def python(code: str, heap: str | None) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if k != "COSIM_HEAP"}
    if heap is not None:
        env["COSIM_HEAP"] = heap
    return subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=60
    )


PROBE = """
from learners import heap
print(heap.heap_mode(), heap.keep_freed_memory(), heap.keep_freed_memory(), heap.heap_mode())
"""


@glibc
def test_kept_by_default_and_system_on_request() -> None:
    kept = python(PROBE, None)
    assert kept.returncode == 0, kept.stderr
    assert kept.stdout.split() == ["not", "set", "kept", "kept", "kept"]
    system = python(PROBE, "System")
    assert system.stdout.split() == ["not", "set", "system", "system", "system"]


@glibc
def test_a_training_step_stops_faulting_pages() -> None:
    """The point of it: in steady state, a 4-agent 3DPG step with entity actors maps
    thousands of fresh pages per step with the allocator as it comes (its temporaries are
    megabytes), and next to none with freed memory kept."""
    code = """
import dataclasses, resource, numpy as np, torch
from learners import build_learners
from learners.config import NetConfig, ThreeDpgConfig
from learners.heap import keep_freed_memory
keep_freed_memory()
torch.set_num_threads(1)
d = 4
obs, act = [4 * d - 2] * d, [2] * d
actor = NetConfig(kind="entity", sets=(0, d, 2 * d, d - 1), width=16, layers=2, heads=4)
cfg = ThreeDpgConfig(actor=actor, critic=NetConfig(hidden=(256, 64)), batch_size=64,
                     learning_starts=64)
ln = build_learners(cfg, obs, act, 0)
rng = np.random.default_rng(0)
for i in range(d):
    ln.store(i, rng.normal(size=(300, sum(obs))), rng.uniform(-1, 1, size=(300, 2 * d)),
             rng.normal(size=300), rng.normal(size=(300, sum(obs))))
for _ in range(3):
    ln.train_step()
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(5):
    ln.train_step()
print((resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before) / 5)
"""
    kept, system = python(code, None), python(code, "system")
    assert kept.returncode == 0 and system.returncode == 0, kept.stderr + system.stderr
    assert float(system.stdout) > 1000  # about 3,300 pages (13 MiB) a step
    assert float(kept.stdout) < float(system.stdout) / 10


def test_a_misspelt_mode_is_a_user_error(tmp_path: Path) -> None:
    out = tmp_path / "never"
    env = {**os.environ, "COSIM_HEAP": "jemalloc"}
    proc = subprocess.run(
        [*COSIM_RUN, "--out", str(out), "--quiet"],
        capture_output=True,
        text=True,
        env=env,
        cwd=tmp_path,
        timeout=60,
    )
    assert proc.returncode == 2
    assert proc.stderr.strip() == ("error: COSIM_HEAP: expected 'kept' or 'system', got 'jemalloc'")
    assert not out.exists()


@glibc
def test_the_heap_mode_does_not_change_a_run(tmp_path: Path) -> None:
    """The same entity-actor run with the allocator as it comes and with memory kept:
    the same epochs, bit for bit."""
    frames = []
    for mode in ("system", "kept"):
        out = tmp_path / mode
        env = {**os.environ, "COSIM_HEAP": mode}
        proc = subprocess.run(
            [*COSIM_RUN, "--set", ENTITY, "--out", str(out), "--quiet"],
            capture_output=True,
            text=True,
            env=env,
            timeout=120,
        )
        assert proc.returncode == 0, proc.stderr
        frames.append(pd.read_parquet(out / "epochs.parquet"))
    assert len(frames[0]) > 0
    pd.testing.assert_frame_equal(frames[0], frames[1], check_exact=True)


def test_heap_bench_times_both_modes_in_fresh_processes() -> None:
    from learners.bench import heap_bench

    line = heap_bench(2, steps=2, rounds=1, warmup=1)
    if line["heap_modes"]["kept"] != "unavailable":
        assert line["heap_modes"] == {"system": "system", "kept": "kept"}
    for k in ("entity", "mlp"):
        assert line[f"{k}_ms_per_step_system"] > 0 and line[f"{k}_ms_per_step_kept"] > 0
        assert line[f"{k}_speedup"] == pytest.approx(
            line[f"{k}_ms_per_step_system"] / line[f"{k}_ms_per_step_kept"]
        )
