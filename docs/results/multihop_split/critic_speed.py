"""Does the critic know that flying faster pays? On the states a run's final actors reach
(noise-free, the baselines' episodes), each agent's critic scores the joint action with
that agent's own action at the actor's speed and at full speed in the same direction.

    python docs/results/multihop_split/critic_speed.py RUN_DIR [RUN_DIR ...]

Only the first steps of an episode are used (t < 4: every agent is still on its way, since
the fewest steps to arrive are about 5 at D = 4). Prints ``run,seed,pairs,actor_speed,
faster_better,dq_mean,dq_per_step`` rows: the share of (state, agent) pairs where the
critic puts full speed above the actor's own action, the mean Q difference, and that
difference per unit of speed added. The true return of flying faster is what
``learned_speed.py`` measures (the actors sped up score higher).
"""

from __future__ import annotations

import sys

import numpy as np
import torch
from learned_speed import trained  # the script beside this one

from cosim.evaluation import baseline_rng
from learners.reference import ReferenceUpdate

EPISODES, EARLY = 100, 4


def main(paths: list[str]) -> None:
    print("run,seed,pairs,actor_speed,faster_better,dq_mean,dq_per_step")
    for path in paths:
        sc, task, ln = trained(path)
        ref = ReferenceUpdate(ln)
        rng = baseline_rng(0)
        states, actions = [], []
        for _ in range(EPISODES):
            obs = task.reset(rng)
            for _t in range(EARLY):
                a = ln.act(obs, explore=False)
                states.append(np.concatenate(obs))
                actions.append(np.concatenate(a))
                obs = task.step(a).next_states
        s = torch.tensor(np.array(states), dtype=torch.float32)
        a = torch.tensor(np.array(actions), dtype=torch.float32)
        dq, speed, gain = [], [], []
        with torch.no_grad():
            for i in range(ln.n_agents):
                o = ln.act_offsets[i]
                own = a[:, o : o + ln.act_dims[i]]
                top = own.abs().max(1, keepdim=True).values.clamp_min(1e-6)
                fast = a.clone()
                fast[:, o : o + ln.act_dims[i]] = own / top
                row = ln.critics[0, i]
                d = ref.q(row, s, fast, i) - ref.q(row, s, a, i)
                dq.append(d)
                speed.append(top[:, 0])
                gain.append(1.0 - top[:, 0])
        dq_all, top_all, add = torch.cat(dq), torch.cat(speed), torch.cat(gain)
        moving = add > 0.01  # pairs the actor does not already fly at full speed
        print(
            f"{path},{sc.seed},{int(moving.sum())},{top_all.mean():.3f},"
            f"{(dq_all[moving] > 0).float().mean():.3f},{dq_all[moving].mean():.4f},"
            f"{(dq_all[moving] / add[moving]).mean():.4f}",
            flush=True,
        )


if __name__ == "__main__":
    main(sys.argv[1:])
