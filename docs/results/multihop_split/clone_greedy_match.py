"""Can an actor of a given size represent the greedy matching? Behaviour cloning of the
scripted ``greedy match`` baseline on a split-study task, then the clone scored on the
baselines' 500 episodes.

    python docs/results/multihop_split/clone_greedy_match.py 8 64-8 60000 2000

arguments: the split study's part (4 or 8), the hidden widths, Adam steps (batch 256, step
size 1e-3, then 3e-4 from half way), episodes of data. The data are the matching's own
actions on the states of episodes flown with it plus Gaussian noise of std 0, 0.3 or 0.6
(drawn per episode), so the clone also sees states off the matching's paths. One network
for all agents: the matching treats every agent alike, so one function maps any agent's
local state to its action. GELU hidden layers and a tanh output, as the learners' actors.
"""

from __future__ import annotations

import sys
import time
from typing import Any

import numpy as np
import torch

from cosim.evaluation import baseline_configs, baseline_rng, episode_rewards
from cosim.scenario import load_scenario
from learners import build_learners


class Cloned:
    """The clone, acting for every agent (the evaluation loop's learner interface)."""

    def __init__(self, net: torch.nn.Module) -> None:
        self.net = net

    def act(self, states: list[np.ndarray], explore: bool) -> list[np.ndarray]:
        with torch.no_grad():
            return list(self.net(torch.tensor(np.array(states))).numpy())

    def reset_noise(self) -> None:
        """No noise to reset."""


def mlp(inputs: int, hidden: tuple[int, ...]) -> torch.nn.Module:
    """GELU hidden layers and a tanh output of 2 actions, as the learners' actors."""
    layers: list[torch.nn.Module] = []
    for h in hidden:
        layers += [torch.nn.Linear(inputs, h), torch.nn.GELU()]
        inputs = h
    return torch.nn.Sequential(*layers, torch.nn.Linear(inputs, 2), torch.nn.Tanh())


def collect(
    task: Any,
    expert: Any,
    pilot: Any,
    episodes: int,
    sigmas: list[float],
    rng: np.random.Generator,
) -> tuple[torch.Tensor, torch.Tensor]:
    """(states, the matching's actions on them) of ``episodes`` flown by ``pilot`` (None:
    by the matching itself), each with Gaussian noise of a std drawn from ``sigmas``."""
    xs: list[np.ndarray] = []
    ys: list[np.ndarray] = []
    for _ in range(episodes):
        states, sigma = task.reset(rng), rng.choice(sigmas)
        for _ in range(task.spec.horizon):
            labels = expert.act(states, explore=False)
            flown = labels if pilot is None else pilot.act(states, explore=False)
            xs += states
            ys += labels
            noisy = [np.clip(a + sigma * rng.standard_normal(2), -1, 1) for a in flown]
            states = task.step([a.astype(np.float32) for a in noisy]).next_states
    return torch.tensor(np.array(xs)), torch.tensor(np.array(ys))


def main(part: int, hidden: tuple[int, ...], steps: int, episodes: int) -> None:
    torch.manual_seed(0)
    torch.set_num_threads(1)
    task_cfg, match_cfg = baseline_configs(
        load_scenario(f"scenarios/multihop_split_d{part}.yaml").task
    )["greedy match"]
    task = task_cfg.build()
    expert = build_learners(match_cfg, task.spec.obs_dims, task.spec.act_dims, 0)
    rng = np.random.default_rng(123)
    t0 = time.time()
    x, y = collect(task, expert, None, episodes, [0.0, 0.3, 0.6], rng)
    print(f"D = {part}, hidden {hidden}: {len(x)} pairs in {time.time() - t0:.0f} s", flush=True)
    net = mlp(x.shape[1], hidden)
    opt = torch.optim.Adam(net.parameters(), lr=1e-3)
    t0 = time.time()
    for k in range(steps):
        idx = torch.randint(0, len(x), (256,))
        loss = (net(x[idx]) - y[idx]).square().mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        if k == steps // 2:
            for group in opt.param_groups:
                group["lr"] = 3e-4
    with torch.no_grad():
        mse = (net(x) - y).square().mean().item()
    print(f"  {steps} steps in {time.time() - t0:.0f} s, mean squared error {mse:.4f}")
    cloned = episode_rewards(task, Cloned(net), 500, baseline_rng(0)).mean()
    scripted = episode_rewards(task, expert, 500, baseline_rng(0)).mean()
    print(f"  clone {cloned:.3f}, greedy match {scripted:.3f}", flush=True)


if __name__ == "__main__":
    part, sizes, n_steps, n_episodes = sys.argv[1:5]
    main(int(part), tuple(int(h) for h in sizes.split("-")), int(n_steps), int(n_episodes))
