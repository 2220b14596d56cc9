"""The training benchmark runs end to end (a smoke test with a handful of steps)."""

from __future__ import annotations

from learners.bench import train_bench


def test_train_bench_smoke() -> None:
    out = train_bench(steps=2, warmup=1, chunk=1, replay_rows=1300)
    assert out["steps"] == 2
    assert out["ms_per_step"] > 0 and out["baseline_ms_per_step"] > 0
    assert out["speedup"] == out["baseline_ms_per_step"] / out["ms_per_step"]
    assert "3dpg D=2 obs=6 act=2" in out["case"]


def test_train_bench_with_more_agents() -> None:
    out = train_bench(steps=1, warmup=1, chunk=1, replay_rows=1300, n_agents=3)
    assert "3dpg D=3 obs=6 act=2" in out["case"] and out["speedup"] > 0
