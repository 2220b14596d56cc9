"""Does the critic know that flying faster pays? On the states a run's final actors reach
(noise-free, the baselines' episodes), each agent's critic scores the joint action with
that agent's own action at the actor's speed and at full speed in the same direction.

    python docs/results/multihop_split/critic_speed.py RUN_DIR [RUN_DIR ...]

Only the first steps of an episode are used (t < 4: every agent is still on its way, since
the fewest steps to arrive are about 5 at D = 4). Prints ``run,seed,gamma,pairs,
actor_speed,faster_better,dq_mean,dq_per_step,mc_faster_better,dmc_mean`` rows: the share
of (state, agent) pairs where the critic puts full speed above the actor's own action, the
mean Q difference, and that difference per unit of speed added; then the same two for the
true discounted return (at the critic's final discount, of the agent's own reward, the last
reward held after the horizon as the critic bootstraps): the episode replayed with that
one action at full speed, then the actors again. ``learned_speed.py`` scores the actors
sped up at every step on the undiscounted reward.
"""

from __future__ import annotations

import sys
from typing import Any

import numpy as np
import torch
from learned_speed import trained  # the script beside this one

from cosim.diagnose import returns_from
from cosim.evaluation import baseline_rng
from learners.reference import ReferenceUpdate

EPISODES, EARLY = 100, 4


def full_speed(a: np.ndarray) -> np.ndarray:
    """The same direction with its largest action number at +-1."""
    return a / max(float(np.abs(a).max()), 1e-6)


def own_rewards(
    task: Any, ln: Any, start: dict, change: tuple[int, int] | None = None
) -> np.ndarray:
    """Each agent's own rewards [horizon, D] of the episode that starts from the rng state
    ``start``, the actors acting noise-free except agent ``change[1]`` at step ``change[0]``,
    which flies its action at full speed."""
    rng = np.random.default_rng()
    rng.bit_generator.state = start
    obs, out = task.reset(rng), []
    for t in range(task.spec.horizon):
        a = ln.act(obs, explore=False)
        if change is not None and t == change[0]:
            a[change[1]] = full_speed(a[change[1]])
        res = task.step(a)
        out.append(res.rewards)
        obs = res.next_states
    return np.asarray(out)


def true_gains(task: Any, ln: Any, starts: list, gamma: float) -> np.ndarray:
    """Return with one action at full speed minus the actors' own, [episode, t, agent] for
    t < EARLY, each of the agent's own reward from step t."""
    gains = np.zeros((len(starts), EARLY, ln.n_agents))
    for e, start in enumerate(starts):
        base = own_rewards(task, ln, start)[None]
        for t in range(EARLY):
            g0 = returns_from(base, t, gamma)[0]
            for i in range(ln.n_agents):
                g1 = returns_from(own_rewards(task, ln, start, (t, i))[None], t, gamma)[0]
                gains[e, t, i] = g1[i] - g0[i]
    return gains


def main(paths: list[str]) -> None:
    print(
        "run,seed,gamma,pairs,actor_speed,faster_better,dq_mean,dq_per_step,"
        "mc_faster_better,dmc_mean"
    )
    for path in paths:
        sc, task, ln = trained(path)
        ref = ReferenceUpdate(ln)
        rng = baseline_rng(0)
        states, actions, starts = [], [], []
        for _ in range(EPISODES):
            starts.append(rng.bit_generator.state)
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
        gamma = ln.discount()
        # [episode, t, agent] flattened agent-major, as the critic rows above
        dmc = torch.tensor(true_gains(task, ln, starts, gamma)).permute(2, 0, 1).flatten()
        print(
            f"{path},{sc.seed},{gamma:.3f},{int(moving.sum())},{top_all.mean():.3f},"
            f"{(dq_all[moving] > 0).float().mean():.3f},{dq_all[moving].mean():.4f},"
            f"{(dq_all[moving] / add[moving]).mean():.4f},"
            f"{(dmc[moving] > 0).float().mean():.3f},{dmc[moving].mean():.4f}",
            flush=True,
        )


if __name__ == "__main__":
    main(sys.argv[1:])
