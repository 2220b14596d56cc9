"""Exploration noise: the discrete OU process's variance, gaussian scale, decay, reset."""

from __future__ import annotations

import math

import pytest
import torch

from learners import ExplorationConfig
from learners.noise import Exploration, ou_variance


def _run(cfg: ExplorationConfig, chains: int, steps: int, seed: int = 0) -> torch.Tensor:
    noise = Exploration(cfg, (chains,))
    gen = torch.Generator().manual_seed(seed)
    for _ in range(steps - 1):
        noise.sample(gen)
    return noise.sample(gen)


def test_ou_variance_closed_forms() -> None:
    cfg = ExplorationConfig()  # theta 0.1, sigma 0.25, dt 0.01
    rho = 1 - 0.1 * 0.01
    assert ou_variance(cfg) == pytest.approx(0.25**2 * 0.01 / (1 - rho**2))
    assert math.sqrt(ou_variance(cfg)) == pytest.approx(0.5592, abs=1e-4)
    assert ou_variance(cfg, 1) == pytest.approx(0.25**2 * 0.01)


def test_ou_transient_variance_of_the_paper_process() -> None:
    cfg = ExplorationConfig()
    x = _run(cfg, 20000, 300)
    assert x.var().item() == pytest.approx(ou_variance(cfg, 300), rel=0.05)
    assert abs(x.mean().item()) < 0.02


def test_ou_stationary_std_and_mean_reversion() -> None:
    cfg = ExplorationConfig(theta=5.0, dt=0.05, sigma=0.4, mu=0.3)  # rho = 0.75, fast mixing
    x = _run(cfg, 20000, 200)
    assert x.std().item() == pytest.approx(math.sqrt(ou_variance(cfg)), rel=0.03)
    assert x.mean().item() == pytest.approx(0.3, abs=0.01)


def test_gaussian_scale_decay_and_floor() -> None:
    cfg = ExplorationConfig(kind="gaussian", sigma=0.5, decay=0.5, sigma_min=0.1)
    noise = Exploration(cfg, (50000,))
    gen = torch.Generator().manual_seed(0)
    stds = [noise.sample(gen).std().item() for _ in range(5)]
    assert stds == pytest.approx([0.5, 0.25, 0.125, 0.1, 0.1], rel=0.02)


def test_reset_restarts_at_mu_and_none_is_zero() -> None:
    noise = Exploration(ExplorationConfig(mu=0.2), (3,))
    gen = torch.Generator().manual_seed(0)
    noise.sample(gen)
    assert not torch.all(noise.x == 0.2)
    noise.reset()
    assert torch.all(noise.x == 0.2)
    quiet = Exploration(ExplorationConfig(kind="none"), (3,))
    assert torch.all(quiet.sample(gen) == 0)


@pytest.mark.parametrize("when", ["epoch", "never"])
def test_reset_restarts_the_process_only_when_asked(when: str) -> None:
    cfg = ExplorationConfig(reset=when, mu=0.2)
    noise = Exploration(cfg, (3, 2))
    gen = torch.Generator().manual_seed(0)
    for _ in range(50):
        noise.sample(gen)
    before = noise.x.clone()
    assert not torch.allclose(before, torch.full((3, 2), 0.2))
    noise.reset()
    expected = torch.full((3, 2), 0.2) if when == "epoch" else before
    assert torch.equal(noise.x, expected)


def test_a_never_reset_process_reaches_its_stationary_spread_across_epochs() -> None:
    """25-step epochs: restarted, the std stays near the 25-step value (0.125 for the
    defaults); left running it grows to the stationary 0.56."""
    gen = torch.Generator().manual_seed(1)
    spread = {}
    for when in ("epoch", "never"):
        cfg = ExplorationConfig(reset=when)
        noise = Exploration(cfg, (4000,))
        for _epoch in range(120):
            noise.reset()
            for _ in range(25):
                x = noise.sample(gen)
        spread[when] = x.std().item()
    assert spread["epoch"] == pytest.approx(
        math.sqrt(ou_variance(ExplorationConfig(), 25)), rel=0.05
    )
    want = math.sqrt(ou_variance(ExplorationConfig(), 120 * 25))
    assert spread["never"] == pytest.approx(want, rel=0.05)
    assert spread["never"] > 3 * spread["epoch"]
