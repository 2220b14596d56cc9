"""Batched MLPs: layout, initialisation, and the hand-written backward passes vs autograd."""

from __future__ import annotations

import math

import pytest
import torch
import torch.nn.functional as F

from learners.nets import (
    MlpLayout,
    MlpPass,
    activation_backward,
    clip_backward,
    mlp_backward,
    mlp_forward,
    squash,
)

ACT = {"gelu": F.gelu, "relu": torch.relu, "tanh": torch.tanh, "clip": lambda z: squash("clip", z)}


def test_paper_actor_has_986_parameters() -> None:
    layout = MlpLayout((6, 64, 8, 2))
    assert layout.n_params == 6 * 64 + 64 + 64 * 8 + 8 + 8 * 2 + 2 == 986
    assert layout.real_index(6, 2).tolist() == list(range(986))


def test_real_index_of_a_padded_net_selects_exactly_the_real_block() -> None:
    layout = MlpLayout((5, 4, 3))  # padded in=5, out=3
    idx = layout.real_index(2, 1)
    assert idx.numel() == 2 * 4 + 4 + 4 * 1 + 1
    row = torch.arange(layout.n_params, dtype=torch.float32)
    (w1, b1), (w2, b2) = layout.layers(row.unsqueeze(0))
    expect = torch.cat([w1[0, :2].flatten(), b1.flatten(), w2[0, :, :1].flatten(), b2[0, 0, :1]])
    assert torch.equal(row[idx], expect)


def test_init_schemes_and_padding() -> None:
    layout = MlpLayout((7, 300, 4))
    gen = torch.Generator().manual_seed(0)
    row = layout.init(gen, 5, 3, "glorot_uniform", 0.01)
    (w1, b1), (w2, b2) = layout.layers(row.unsqueeze(0))
    bound = math.sqrt(6.0 / (5 + 300))
    assert w1[0, :5].abs().max() <= bound and w1[0, :5].abs().max() > 0.9 * bound
    assert torch.all(w1[0, 5:] == 0) and torch.all(b1 == 0) and torch.all(b2 == 0)
    assert w2[0, :, :3].abs().max() <= 0.01 and torch.all(w2[0, :, 3:] == 0)
    row = layout.init(gen, 5, 3, "torch_default", 0.0)
    (w1, b1), _ = layout.layers(row.unsqueeze(0))
    assert w1[0, :5].abs().max() <= 1 / math.sqrt(5) and b1.abs().max() > 0


def _reference(
    rows: torch.Tensor, layout: MlpLayout, x: torch.Tensor, act: str, out_act: str | None
) -> torch.Tensor:
    """Plain per-network forward (x @ W + b), differentiable in ``rows``."""
    outs = []
    for t in range(rows.shape[0]):
        h = x[t]
        layers = layout.layers(rows[t : t + 1])
        for k, (w, b) in enumerate(layers):
            h = h @ w[0] + b[0, 0]
            if k < len(layers) - 1:
                h = ACT[act](h)
            elif out_act is not None:
                h = ACT[out_act](h)
        outs.append(h)
    return torch.stack(outs)


@pytest.mark.parametrize("act", ["gelu", "relu", "tanh"])
@pytest.mark.parametrize("out_act", [None, "tanh", "clip"])
def test_reference_backward_matches_autograd(act: str, out_act: str | None) -> None:
    torch.manual_seed(0)
    layout = MlpLayout((4, 6, 5, 3))
    rows = torch.randn(3, layout.n_params, dtype=torch.float64) * 1.5
    x = torch.randn(3, 7, 4, dtype=torch.float64)
    g = torch.randn(3, 7, 3, dtype=torch.float64)
    cache = mlp_forward(layout.layers(rows), x, act, out_act)
    grads = torch.zeros_like(rows)
    dx = mlp_backward(
        layout.layers(rows),
        cache,
        g,
        act,
        out_act,
        grads=layout.layers(grads),
        input_rows=slice(1, 3),
    )
    r = rows.clone().requires_grad_()
    xr = x.clone().requires_grad_()
    out = _reference(r, layout, xr, act, out_act)
    assert torch.allclose(cache.out, out.detach())
    gr, gx = torch.autograd.grad((out * g).sum(), (r, xr))
    assert torch.allclose(grads, gr)
    assert dx is not None and torch.allclose(dx, gx[:, :, 1:3])
    if out_act == "clip":  # both sides of the box's edge are exercised
        assert (cache.out.abs() == 1).any() and (cache.out.abs() < 1).any()


@pytest.mark.parametrize("out_act", ["tanh", "clip"])
@pytest.mark.parametrize("hidden", [(), (6,), (6, 5)])
def test_mlp_pass_matches_autograd_for_the_first_n_networks(
    hidden: tuple[int, ...], out_act: str
) -> None:
    torch.manual_seed(1)
    layout = MlpLayout((4, *hidden, 3))
    t, n, batch = 4, 2, 5
    rows = torch.randn(t, layout.n_params) * (0.5 if out_act == "tanh" else 1.0)
    grads = torch.zeros(n, layout.n_params)
    p = MlpPass(layout, rows, batch, "gelu", out_act, n_back=n, grads=grads, input_grad=True)
    x = torch.randn(t, batch, 4)
    p.x[..., :4] = x
    p.x[..., 4] = 1.0  # the folded bias column
    out = p.forward().clone()
    g = torch.randn(n, batch, 3)
    dx = p.backward(g)
    r = rows.clone().requires_grad_()
    xr = x.clone().requires_grad_()
    ref = _reference(r, layout, xr, "gelu", out_act)
    assert torch.allclose(out, ref.detach(), atol=1e-6)
    gr, gx = torch.autograd.grad((ref[:n] * g).sum(), (r, xr))
    assert torch.allclose(grads, gr[:n], atol=1e-5)
    assert torch.all(gr[n:] == 0)
    assert dx is not None and torch.allclose(dx, gx[:n], atol=1e-5)
    if out_act == "clip":  # some outputs sit on the box's edge, where no gradient passes
        assert (out[:n].abs() == 1).any() and (out[:n].abs() < 1).any()


def test_a_clip_output_is_the_identity_inside_the_box_and_its_edge_outside() -> None:
    """What ``clip`` is for: the box's edge at a finite pre-activation, which tanh never
    reaches, and the pre-activation itself inside the box."""
    layout = MlpLayout((1, 1))
    rows = torch.tensor([[1.0, 0.0], [1.0, 0.0]])  # w = 1, b = 0: the output is the input
    x = torch.tensor([-3.0, -1.0, -0.25, 0.0, 0.5, 1.0, 2.0]).view(1, -1, 1).expand(2, -1, 1)
    got = {o: MlpPass(layout, rows, 7, "gelu", o) for o in ("clip", "tanh")}
    for p in got.values():
        p.x[..., :1], p.x[..., 1] = x, 1.0
    clip, tanh = (got[o].forward()[0, :, 0].tolist() for o in ("clip", "tanh"))
    assert clip == [-1.0, -1.0, -0.25, 0.0, 0.5, 1.0, 1.0]
    assert all(abs(v) < 1.0 for v in tanh) and tanh[-1] < 0.97


def test_mlp_pass_sharing_buffers_reads_its_own_weights() -> None:
    torch.manual_seed(2)
    layout = MlpLayout((3, 8, 1))
    both = torch.randn(4, layout.n_params)
    big = MlpPass(layout, both, 6, "gelu", None, n_back=2, grads=torch.zeros(2, layout.n_params))
    small = MlpPass(
        layout,
        both[:2],
        6,
        "gelu",
        None,
        n_back=2,
        input_grad=True,
        like=big,
        out=torch.empty(2, 6, 1),
    )
    x = torch.randn(2, 6, 3)
    small.x[..., :3] = x
    small.x[..., 3] = 1.0
    assert small.x.data_ptr() == big.x.data_ptr()
    out = small.forward()
    ref = _reference(both[:2], layout, x, "gelu", None)
    assert torch.allclose(out, ref, atol=1e-6)


@pytest.mark.parametrize("in_place", [False, True])
def test_the_clip_backward_drops_only_a_push_beyond_the_edge(in_place: bool) -> None:
    pre = torch.tensor([-2.0, -1.0, -0.5, 0.0, 0.999, 1.0, 3.0], requires_grad=True)
    post = pre.detach().clamp(-1.0, 1.0)
    grad = torch.tensor([1.0, -2.0, 3.0, -4.0, 5.0, -6.0, 7.0])  # d loss / d action
    # descent moves an action by -grad: at -1 a grad of 1 pushes further out (dropped), a
    # grad of -2 back in (kept); at +1 a grad of -6 out (dropped), 7 back in (kept)
    want = [0.0, -2.0, 3.0, -4.0, 5.0, 0.0, 7.0]
    out = grad.clone() if in_place else None
    got = activation_backward("clip", grad.clone() if out is None else out, pre, post, out=out)
    assert got.tolist() == want
    assert clip_backward(grad, post).tolist() == want
    (auto,) = torch.autograd.grad((squash("clip", pre) * grad).sum(), pre)
    assert auto.tolist() == want


def test_an_action_on_the_edge_comes_back_when_the_loss_asks() -> None:
    """The trap the clip's gradient avoids: an output pushed far past the edge, whose loss
    now wants it inside. Plain hardtanh passes no gradient there and it never moves."""
    ends = {}
    for name, f in (("clip", lambda z: squash("clip", z)), ("hardtanh", F.hardtanh)):
        z = torch.tensor([3.0, -3.0], requires_grad=True)
        opt = torch.optim.SGD([z], lr=0.1)
        for _ in range(300):
            opt.zero_grad()
            (f(z) - torch.tensor([0.5, -0.25])).square().sum().backward()
            opt.step()
        ends[name] = f(z).tolist()
    assert ends["clip"] == pytest.approx([0.5, -0.25], abs=1e-4)
    assert ends["hardtanh"] == [1.0, -1.0]
