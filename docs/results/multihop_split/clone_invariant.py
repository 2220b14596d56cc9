"""Is the greedy matching out of reach of any small actor, or only of a plain MLP fed a
flat vector? Behaviour cloning of the scripted ``greedy match`` baseline with DAgger
(the clone flies, the matching labels the states the clone reaches), comparing the MLP of
``clone_greedy_match.py`` with the learners' entity actor (``learner.actor.kind: entity``,
:mod:`learners.entity`), which treats the landmarks and the other agents as sets.

    python docs/results/multihop_split/clone_invariant.py 8 entity-16-2-4 24000 2000 3
    python docs/results/multihop_split/clone_invariant.py 8 mlp-256-256 60000 2000 3
    python docs/results/multihop_split/clone_invariant.py 4 entity-16-2-4-clip 24000 2000 3

arguments: the split study's part (4 or 8), the actor ("mlp-W-W..." hidden widths, or
"entity-WIDTH-LAYERS-HEADS", with "-clip" for ``learner.actor.output: clip`` in place of
tanh), Adam steps in all, episodes of the first data set (the
matching flying, with Gaussian noise of std 0, 0.3 or 0.6 drawn per episode, as in
``clone_greedy_match.py``), DAgger rounds after it (each adds half as many episodes flown
by the clone, with noise of std 0 or 0.3, labelled by the matching). Batch 256, step size
1e-3 then 3e-4 for the last half. Prints one CSV row.
"""

from __future__ import annotations

import sys
import time

import numpy as np
import torch
from clone_greedy_match import Cloned, collect, mlp  # the script beside this one

from cosim.evaluation import baseline_configs, baseline_rng, episode_rewards
from cosim.scenario import load_scenario
from learners import build_learners
from learners.entity import EntityLayout
from learners.nets import squash


class EntityActor(torch.nn.Module):
    """The learners' entity actor (``learner.actor.kind: entity``), one parameter row."""

    def __init__(self, layout: EntityLayout, output: str = "tanh") -> None:
        super().__init__()
        self.layout, self.output = layout, output
        self.row = torch.nn.Parameter(layout.init(torch.Generator().manual_seed(0), 2, 0.0))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        pre = self.layout.pre_output(self.row.unsqueeze(0), x.unsqueeze(0))[0]
        return squash(self.output, pre)


def main(part: int, actor: str, steps: int, episodes: int, rounds: int) -> None:
    torch.manual_seed(0)
    torch.set_num_threads(1)
    task_cfg, match_cfg = baseline_configs(
        load_scenario(f"scenarios/multihop_split_d{part}.yaml").task
    )["greedy match"]
    task = task_cfg.build()
    expert = build_learners(match_cfg, task.spec.obs_dims, task.spec.act_dims, 0)
    rng = np.random.default_rng(123)
    x, y = collect(task, expert, None, episodes, [0.0, 0.3, 0.6], rng)
    if actor.startswith("entity"):
        width, layers, heads = (int(v) for v in actor.split("-")[1:4])
        output = "clip" if actor.endswith("-clip") else "tanh"
        k = task_cfg.n_landmarks
        sets = ((0, k), (2 * k, part - 1))  # observation [landmarks, others]
        layout = EntityLayout(sets, width, layers, heads, 2)
        net: torch.nn.Module = EntityActor(layout, output)
    else:
        net = mlp(x.shape[1], tuple(int(h) for h in actor.split("-")[1:]))
    params = sum(p.numel() for p in net.parameters())
    opt = torch.optim.Adam(net.parameters(), lr=1e-3)
    t0 = time.time()
    per_round = steps // (rounds + 1)
    for r in range(rounds + 1):
        if r > 0:
            nx, ny = collect(task, expert, Cloned(net), episodes // 2, [0.0, 0.3], rng)
            x, y = torch.cat([x, nx]), torch.cat([y, ny])
        for k in range(per_round):
            if r * per_round + k == steps // 2:
                for group in opt.param_groups:
                    group["lr"] = 3e-4
            idx = torch.randint(0, len(x), (256,))
            loss = (net(x[idx]) - y[idx]).square().mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
        with torch.no_grad():
            mse = float(
                np.mean(
                    [
                        (net(c) - d).square().mean().item()
                        for c, d in zip(x.split(8192), y.split(8192), strict=True)
                    ]
                )
            )
        print(f"# round {r}: {len(x)} pairs, mse {mse:.4f}, {time.time() - t0:.0f} s", flush=True)
    cloned = episode_rewards(task, Cloned(net), 500, baseline_rng(0)).mean()
    scripted = episode_rewards(task, expert, 500, baseline_rng(0)).mean()
    print("agents,actor,parameters,dagger_rounds,mse,clone_reward,greedy_match_reward")
    print(f"{part},{actor},{params},{rounds},{mse:.4f},{cloned:.3f},{scripted:.3f}", flush=True)


if __name__ == "__main__":
    a_part, a_actor, a_steps, a_episodes, a_rounds = sys.argv[1:6]
    main(int(a_part), a_actor, int(a_steps), int(a_episodes), int(a_rounds))
