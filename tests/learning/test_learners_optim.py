"""Batched optimisers: agree with torch.optim per agent, and masked agents do not move."""

from __future__ import annotations

import pytest
import torch

from learners.optim import BatchedAdam, BatchedSGD


def _fused_available() -> bool:
    return hasattr(torch, "_fused_adam_")


@pytest.mark.parametrize(
    "fused",
    [
        False,
        pytest.param(
            True, marks=pytest.mark.skipif(not _fused_available(), reason="no fused Adam kernel")
        ),
    ],
)
def test_adam_matches_torch_adam_per_agent_with_its_own_step_count(fused: bool) -> None:
    torch.manual_seed(0)
    d, n = 3, 50
    init = torch.randn(d, n)
    opt = BatchedAdam(init.clone(), 0.9, 0.99, 1e-7, fused=fused)
    refs = [init[i].clone().requires_grad_() for i in range(d)]
    topts = [torch.optim.Adam([r], lr=1.0, betas=(0.9, 0.99), eps=1e-7) for r in refs]
    masks = [[True, False, True], [True, True, False], [True, True, True], [False, True, True]]
    for k, mask in enumerate(masks):
        grad = torch.randn(d, n)
        lr = [0.01 * (i + 1) / (k + 1) for i in range(d)]
        opt.grad.copy_(grad)
        opt.step(lr, mask)
        for i in range(d):
            if mask[i]:
                topts[i].param_groups[0]["lr"] = lr[i]
                refs[i].grad = grad[i].clone()
                topts[i].step()
    for i in range(d):
        assert torch.allclose(opt.param[i], refs[i].detach(), rtol=1e-5, atol=1e-6)
        assert opt.steps[i] == sum(m[i] for m in masks)


@pytest.mark.parametrize(
    "fused",
    [
        False,
        pytest.param(
            True, marks=pytest.mark.skipif(not _fused_available(), reason="no fused Adam kernel")
        ),
    ],
)
def test_masked_agent_is_bit_identical_after_steps(fused: bool) -> None:
    torch.manual_seed(1)
    opt = BatchedAdam(torch.randn(2, 20), 0.9, 0.999, 1e-8, fused=fused)
    opt.grad.normal_()
    opt.step([0.1, 0.1], [True, True])
    before = (opt.param[1].clone(), opt.exp_avg[1].clone(), opt.exp_avg_sq[1].clone())
    p0 = opt.param[0].clone()
    for _ in range(3):
        opt.grad.normal_()
        opt.step([0.1, 0.1], [True, False])
    assert opt.steps == [4, 1]
    assert torch.equal(opt.param[1], before[0])
    assert torch.equal(opt.exp_avg[1], before[1])
    assert torch.equal(opt.exp_avg_sq[1], before[2])
    assert not torch.equal(opt.param[0], p0)


def test_adam_works_on_a_strided_parameter_view() -> None:
    torch.manual_seed(2)
    joint = torch.randn(2, 2, 10)
    own = joint.diagonal(dim1=0, dim2=1).T  # rows [0,0] and [1,1]
    off = joint[0, 1].clone(), joint[1, 0].clone()
    diag = joint[0, 0].clone(), joint[1, 1].clone()
    opt = BatchedAdam(own, 0.9, 0.999, 1e-8)
    opt.grad.normal_()
    opt.step([0.1, 0.1], [True, True])
    assert torch.equal(joint[0, 1], off[0]) and torch.equal(joint[1, 0], off[1])
    assert not torch.equal(joint[0, 0], diag[0]) and not torch.equal(joint[1, 1], diag[1])
    assert torch.equal(joint[1, 1], own[1])


@pytest.mark.parametrize("momentum", [0.0, 0.9])
def test_sgd_matches_torch_sgd_and_respects_the_mask(momentum: float) -> None:
    torch.manual_seed(3)
    init = torch.randn(2, 10)
    opt = BatchedSGD(init.clone(), momentum)
    ref = init[0].clone().requires_grad_()
    topt = torch.optim.SGD([ref], lr=0.1, momentum=momentum)
    for _ in range(3):
        g = torch.randn(2, 10)
        opt.grad.copy_(g)
        opt.step([0.1, 0.1], [True, False])
        ref.grad = g[0].clone()
        topt.step()
    assert torch.allclose(opt.param[0], ref.detach(), atol=1e-6)
    assert torch.equal(opt.param[1], init[1]) and opt.steps == [3, 0]
