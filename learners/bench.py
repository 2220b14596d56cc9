"""Training-step benchmark: the batched learners against a plain per-agent PyTorch loop.

Both sides do one env step's worth of training for the paper's configuration (2 agents,
local observations of 6, actions of 2, critic GELU 1024-64, actor GELU 64-8, batch 128,
3DPG: critic step on the replay sample with the target joint actor, actor step through
the updated critic with the other agents' actions recomputed from local copies, Polyak over
everything). The baseline is written the way MADDPG code usually is: one parameter
tensor per network, one ``torch.optim.Adam`` per network, autograd, a Python loop over
agents: :class:`learners.reference.PlainLoop`, built on the same reference update that the
gradient tests check the learners against.

Run: ``python -m learners.bench`` (prints a JSON line).
"""

from __future__ import annotations

import dataclasses
import json
import statistics
import time
from typing import Any

import numpy as np
import torch

from .heap import HEAP_ENV, keep_freed_memory
from .reference import PlainLoop
from .three_dpg import ThreeDpgConfig

__all__ = ["actor_bench", "bf16_hardware", "cpu_model", "heap_bench", "train_bench"]


def _time_chunk(fn: Any, n: int) -> float:
    t0 = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - t0) / n * 1e3


def cpu_model() -> str:
    """The CPU's model name (Linux ``/proc/cpuinfo``; the platform's processor elsewhere)."""
    import platform

    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.lower().startswith(("model name", "hardware", "cpu model")):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def bf16_hardware() -> bool:
    """Whether the CPU multiplies bf16 in hardware (x86 AVX512-BF16 or AMX, Arm BF16)."""
    try:
        with open("/proc/cpuinfo") as fh:
            flags = {
                f
                for line in fh
                if line.lower().startswith(("flags", "features"))
                for f in line.split(":", 1)[1].split()
            }
    except OSError:
        return False
    return bool(flags & {"avx512_bf16", "amx_bf16", "bf16"})


def train_bench(
    steps: int = 200,
    warmup: int = 20,
    *,
    n_agents: int = 2,
    obs_dim: int = 6,
    act_dim: int = 2,
    chunk: int = 10,
    replay_rows: int = 20000,
    seed: int = 0,
    baseline: bool = True,
    threads: int | None = None,
    critic_activation: str = "gelu",
) -> dict[str, Any]:
    """Time ``train_step`` (all agents updating) against the plain loop and against the
    step's own matrix products alone (``matmul_floor_ms_per_step``: the same shapes,
    buffers, threads and dtype, see ``ActorCriticLearners.matmul_ops``), in the same run.
    The step's activation functions alone (``activation_ms_per_step``, exact GELU and tanh
    forward and backward) are timed the same way: with them the floor is what a step of
    these networks costs before any bookkeeping (``ratio_to_floor_with_activations``).

    The three are timed in alternating chunks of ``chunk`` steps so that load from other
    processes hits them alike; ``ms_per_step`` is the median chunk, ``*_min`` the best.
    ``threads``: torch intra-op threads for the whole benchmark (None: as set).
    ``critic_activation``: the critic's hidden activation (the paper's GELU by default;
    ``relu`` shows what the exact GELU costs, with different numbers).
    """
    heap = keep_freed_memory()
    if threads is not None:
        torch.set_num_threads(threads)
    from . import build_learners

    cfg = ThreeDpgConfig()
    cfg = dataclasses.replace(
        cfg, critic=dataclasses.replace(cfg.critic, activation=critic_activation)
    )
    obs, act = [obs_dim] * n_agents, [act_dim] * n_agents
    ours = build_learners(cfg, obs, act, seed)
    rng = np.random.default_rng(seed)
    s_dim, a_dim = sum(obs), sum(act)
    for i in range(n_agents):
        ours.store(
            i,
            rng.normal(size=(replay_rows, s_dim)),
            rng.uniform(-1, 1, size=(replay_rows, a_dim)),
            rng.normal(size=replay_rows),
            rng.normal(size=(replay_rows, s_dim)),
        )
    plain = PlainLoop(ours, seed) if baseline else None  # same start, same replay
    ops, act_ops = ours.matmul_ops(), ours.activation_ops()

    def floor() -> None:
        for op in ops:
            op()

    def activations() -> None:
        for op in act_ops:
            op()

    for _ in range(warmup):
        ours.train_step()
        floor()
        activations()
        if plain is not None:
            plain.train_step()
    t_ours: list[float] = []
    t_floor: list[float] = []
    t_act: list[float] = []
    t_plain: list[float] = []
    for _ in range(max(1, steps // chunk)):
        t_ours.append(_time_chunk(ours.train_step, chunk))
        t_floor.append(_time_chunk(floor, chunk))
        t_act.append(_time_chunk(activations, chunk))
        if plain is not None:
            t_plain.append(_time_chunk(plain.train_step, chunk))
    ms, ms_floor, ms_act = (statistics.median(x) for x in (t_ours, t_floor, t_act))
    out: dict[str, Any] = {
        "case": f"3dpg D={n_agents} obs={obs_dim} act={act_dim} critic="
        f"{'-'.join(map(str, cfg.critic.hidden))} {cfg.critic.activation} actor="
        f"{'-'.join(map(str, cfg.actor.hidden))} batch={cfg.batch_size} "
        f"torch_threads={torch.get_num_threads()}",
        "agents": n_agents,
        "threads": torch.get_num_threads(),
        "ms_per_step": ms,
        "ms_per_step_min": min(t_ours),
        "matmul_floor_ms_per_step": ms_floor,
        "ratio_to_floor": ms / ms_floor,
        "matmuls_per_step": len(ops),
        "activation_ms_per_step": ms_act,
        "ratio_to_floor_with_activations": ms / (ms_floor + ms_act),
        "steps": len(t_ours) * chunk,
        "heap": heap,
        "cpu": cpu_model(),
        "bf16_hardware": bf16_hardware(),
    }
    if plain is not None:
        out["baseline_ms_per_step"] = statistics.median(t_plain)
        out["baseline_ms_per_step_min"] = min(t_plain)
        out["speedup"] = out["baseline_ms_per_step"] / out["ms_per_step"]
    return out


def actor_bench(
    n_agents: int = 8,
    steps: int = 100,
    warmup: int = 10,
    *,
    chunk: int = 10,
    width: int = 16,
    layers: int = 2,
    heads: int = 4,
    threads: int | None = None,
    seed: int = 0,
) -> dict[str, Any]:
    """Time the 3DPG training step with entity actors against the same step with the
    paper's 64-8 MLP actors, on the split study's shapes: D agents observing D landmarks
    and the D - 1 others (``4D - 2`` numbers, the sets ``[0, D, 2D, D - 1]``), critic GELU
    256-64, batch 64. Alternating chunks of ``chunk`` steps, as :func:`train_bench`;
    ``ms_per_step`` are the medians."""
    heap = keep_freed_memory()
    if threads is not None:
        torch.set_num_threads(threads)
    from . import build_learners
    from .config import NetConfig

    d = n_agents
    obs, act = [4 * d - 2] * d, [2] * d
    entity = NetConfig(
        kind="entity",
        sets=(0, d, 2 * d, d - 1),
        width=width,
        layers=layers,
        heads=heads,
        out_init=0.01,
    )
    base = ThreeDpgConfig(
        critic=NetConfig(hidden=(256, 64)), batch_size=64, learning_starts=64, tau=0.05
    )
    sides = {
        "mlp": build_learners(base, obs, act, seed),
        "entity": build_learners(dataclasses.replace(base, actor=entity), obs, act, seed),
    }
    rng = np.random.default_rng(seed)
    rows, s_dim = 2000, sum(obs)
    data = [
        (
            rng.normal(size=(rows, s_dim)),
            rng.uniform(-1, 1, size=(rows, 2 * d)),
            rng.normal(size=rows),
            rng.normal(size=(rows, s_dim)),
        )
        for _ in range(d)
    ]
    for ln in sides.values():
        for i, (s, a, r, s2) in enumerate(data):
            ln.store(i, s, a, r, s2)
        for _ in range(warmup):
            ln.train_step()
    times: dict[str, list[float]] = {k: [] for k in sides}
    for _ in range(max(1, steps // chunk)):
        for k, ln in sides.items():
            times[k].append(_time_chunk(ln.train_step, chunk))
    ms = {k: statistics.median(v) for k, v in times.items()}
    return {
        "case": f"3dpg D={d} obs={4 * d - 2} critic=256-64 batch=64 entity actor "
        f"width={width} layers={layers} heads={heads} against mlp 64-8 "
        f"torch_threads={torch.get_num_threads()}",
        "agents": d,
        "threads": torch.get_num_threads(),
        "entity_ms_per_step": ms["entity"],
        "mlp_ms_per_step": ms["mlp"],
        "ratio_to_mlp_actor": ms["entity"] / ms["mlp"],
        "entity_policy_params": sides["entity"].n_policy_params(0),
        "mlp_policy_params": sides["mlp"].n_policy_params(0),
        "steps": len(times["mlp"]) * chunk,
        "heap": heap,
        "cpu": cpu_model(),
    }


def heap_bench(
    n_agents: int = 8, steps: int = 30, rounds: int = 3, warmup: int = 10
) -> dict[str, Any]:
    """:func:`actor_bench` (one torch thread) with the C library's allocator as it comes
    (``system``) and with freed memory kept (``kept``, :mod:`learners.heap`), in fresh
    processes taken in turn, ``rounds`` each; the medians and ``speedup`` (system / kept)
    for both actors. A process cannot undo the setting, hence one process per timing."""
    import concurrent.futures as cf
    import multiprocessing as mp
    import os

    times: dict[str, dict[str, list[float]]] = {
        m: {"entity": [], "mlp": []} for m in ("system", "kept")
    }
    modes: dict[str, str] = {}
    before = os.environ.get(HEAP_ENV)
    try:
        for _ in range(rounds):
            for mode, got in times.items():
                os.environ[HEAP_ENV] = mode  # the spawned child reads it at its start
                with cf.ProcessPoolExecutor(1, mp_context=mp.get_context("spawn")) as ex:
                    line = ex.submit(actor_bench, n_agents, steps, warmup, threads=1).result()
                modes[mode] = line["heap"]
                got["entity"].append(line["entity_ms_per_step"])
                got["mlp"].append(line["mlp_ms_per_step"])
    finally:
        if before is None:
            os.environ.pop(HEAP_ENV, None)
        else:
            os.environ[HEAP_ENV] = before
    ms = {m: {k: statistics.median(v) for k, v in t.items()} for m, t in times.items()}
    return {
        "case": f"3dpg D={n_agents} split-study shapes (bench actor), torch_threads=1, "
        f"heap system against kept, {rounds} fresh processes each",
        "agents": n_agents,
        "heap_modes": modes,
        "entity_ms_per_step_system": ms["system"]["entity"],
        "entity_ms_per_step_kept": ms["kept"]["entity"],
        "entity_speedup": ms["system"]["entity"] / ms["kept"]["entity"],
        "mlp_ms_per_step_system": ms["system"]["mlp"],
        "mlp_ms_per_step_kept": ms["kept"]["mlp"],
        "mlp_speedup": ms["system"]["mlp"] / ms["kept"]["mlp"],
        "steps": steps,
        "cpu": cpu_model(),
    }


if __name__ == "__main__":
    print(json.dumps(train_bench()))
