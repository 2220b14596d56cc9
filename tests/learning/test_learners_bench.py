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


def test_the_floor_is_the_steps_own_matrix_products(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """Every bmm/baddbmm of a training step, with the same operand shapes, and nothing
    else: the multiset of products the floor times equals the step's."""
    from collections import Counter

    import numpy as np
    import torch

    from learners import build_learners
    from learners.three_dpg import ThreeDpgConfig

    ours = build_learners(ThreeDpgConfig(learning_starts=200, batch_size=32), [6] * 3, [2] * 3, 0)
    rng = np.random.default_rng(0)
    for i in range(3):
        ours.store(
            i,
            rng.normal(size=(300, 18)),
            rng.uniform(-1, 1, (300, 6)),
            rng.normal(size=300),
            rng.normal(size=(300, 18)),
        )
    seen: Counter[tuple[str, tuple[int, ...], ...]] = Counter()
    real_bmm, real_baddbmm = torch.bmm, torch.baddbmm

    def bmm(a, b, **kw):  # type: ignore[no-untyped-def]
        seen["bmm", tuple(a.shape), tuple(b.shape)] += 1
        return real_bmm(a, b, **kw)

    def baddbmm(c, a, b, **kw):  # type: ignore[no-untyped-def]
        seen["baddbmm", tuple(a.shape), tuple(b.shape)] += 1
        return real_baddbmm(c, a, b, **kw)

    def other(name: str):  # type: ignore[no-untyped-def]
        def product(*a, **kw):  # type: ignore[no-untyped-def]
            seen[name, (), ()] += 1  # a product the floor would not time
            return getattr(torch.Tensor, name)(*a, **kw) if name != "linear" else None

        return product

    monkeypatch.setattr(torch, "bmm", bmm)
    monkeypatch.setattr(torch, "baddbmm", baddbmm)
    for name in ("matmul", "mm", "addmm"):
        monkeypatch.setattr(torch, name, other(name))
    ours.train_step()
    step = Counter(seen)
    seen.clear()
    for op in ours.matmul_ops():
        op()
    assert seen == step and sum(step.values()) == len(ours.matmul_ops())


def test_bench_line_has_the_floor_and_the_machine() -> None:
    out = train_bench(steps=2, warmup=1, chunk=1, replay_rows=1300, threads=1)
    assert out["threads"] == 1 and out["matmul_floor_ms_per_step"] > 0
    assert out["ratio_to_floor"] == out["ms_per_step"] / out["matmul_floor_ms_per_step"]
    assert out["cpu"] and isinstance(out["bf16_hardware"], bool)


def test_the_activation_figure_times_the_steps_own_activations(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """Every activation call of a training step (forward and backward, with its input
    shape), and no other: the multiset the activation figure times equals the step's."""
    from collections import Counter

    import numpy as np

    from learners import build_learners, nets
    from learners.three_dpg import ThreeDpgConfig

    ours = build_learners(ThreeDpgConfig(learning_starts=200, batch_size=32), [6] * 3, [2] * 3, 0)
    rng = np.random.default_rng(0)
    for i in range(3):
        ours.store(
            i,
            rng.normal(size=(300, 18)),
            rng.uniform(-1, 1, (300, 6)),
            rng.normal(size=300),
            rng.normal(size=(300, 18)),
        )
    seen: Counter[tuple[str, str, tuple[int, ...]]] = Counter()
    real_fwd, real_bwd = nets._activation, nets.activation_backward

    def fwd(name, z, out):  # type: ignore[no-untyped-def]
        seen["forward", name, tuple(z.shape)] += 1
        return real_fwd(name, z, out)

    def bwd(name, grad, pre, post, out=None):  # type: ignore[no-untyped-def]
        seen["backward", name, tuple(pre.shape)] += 1
        return real_bwd(name, grad, pre, post, out)

    monkeypatch.setattr(nets, "_activation", fwd)
    monkeypatch.setattr(nets, "activation_backward", bwd)
    ours.train_step()
    step = Counter(seen)
    seen.clear()
    ops = ours.activation_ops()
    for op in ops:
        op()
    assert step and seen == step and sum(step.values()) == len(ops)


def test_bench_line_has_the_activation_figure() -> None:
    out = train_bench(steps=2, warmup=1, chunk=1, replay_rows=1300, threads=1, baseline=False)
    assert out["activation_ms_per_step"] > 0
    assert out["ratio_to_floor_with_activations"] == out["ms_per_step"] / (
        out["matmul_floor_ms_per_step"] + out["activation_ms_per_step"]
    )


def test_actor_bench_times_both_actor_kinds_on_the_split_shapes() -> None:
    from learners.bench import actor_bench

    out = actor_bench(3, steps=2, warmup=1, chunk=1, width=8, heads=2)
    assert out["steps"] == 2 and "D=3 obs=10" in out["case"]
    assert out["ratio_to_mlp_actor"] == out["entity_ms_per_step"] / out["mlp_ms_per_step"]
    # 64-8 MLP on 10 inputs with 2 actions; the entity actor's size does not depend on D
    assert out["mlp_policy_params"] == 10 * 64 + 64 + 64 * 8 + 8 + 8 * 2 + 2
    assert (
        out["entity_policy_params"]
        == actor_bench(2, steps=1, warmup=1, chunk=1, width=8, heads=2)["entity_policy_params"]
    )
