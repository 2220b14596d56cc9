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


def main(part: int, hidden: tuple[int, ...], steps: int, episodes: int) -> None:
    torch.manual_seed(0)
    torch.set_num_threads(1)
    task_cfg, match_cfg = baseline_configs(
        load_scenario(f"scenarios/multihop_split_d{part}.yaml").task
    )["greedy match"]
    task = task_cfg.build()
    expert = build_learners(match_cfg, task.spec.obs_dims, task.spec.act_dims, 0)
    rng = np.random.default_rng(123)
    xs: list[np.ndarray] = []
    ys: list[np.ndarray] = []
    t0 = time.time()
    for _ in range(episodes):
        states, sigma = task.reset(rng), rng.choice([0.0, 0.3, 0.6])
        for _ in range(task_cfg.horizon):
            acts = expert.act(states, explore=False)
            xs += states
            ys += acts
            noisy = [np.clip(a + sigma * rng.standard_normal(2), -1, 1) for a in acts]
            states = task.step([a.astype(np.float32) for a in noisy]).next_states
    x, y = torch.tensor(np.array(xs)), torch.tensor(np.array(ys))
    print(f"D = {part}, hidden {hidden}: {len(x)} pairs in {time.time() - t0:.0f} s", flush=True)
    layers: list[torch.nn.Module] = []
    width = x.shape[1]
    for h in hidden:
        layers += [torch.nn.Linear(width, h), torch.nn.GELU()]
        width = h
    net = torch.nn.Sequential(*layers, torch.nn.Linear(width, 2), torch.nn.Tanh())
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
