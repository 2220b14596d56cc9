"""What speed is worth: the ``greedy match`` baseline with every action number scaled by
s, scored on the baselines' 500 episodes, for the split study's parts.

    python docs/results/multihop_split/greedy_speed.py 4 8

Prints ``part,speed,reward`` rows. The learners pick better splits than greedy matching
but fly them slower (``cosim diagnose``'s ``speed_before_arrival``); this puts a price on
the speed with the matching's own splits.
"""

from __future__ import annotations

import sys
from typing import Any

import numpy as np

from cosim.evaluation import baseline_configs, baseline_rng, episode_rewards
from cosim.scenario import load_scenario
from learners import build_learners

SPEEDS = (1.0, 0.9, 0.8, 0.72)


class Slowed:
    """A policy's actions scaled by ``speed`` (everything else its own)."""

    def __init__(self, inner: Any, speed: float) -> None:
        self.inner, self.speed = inner, np.float32(speed)

    def act(self, states: Any, explore: bool = False) -> list[np.ndarray]:
        return [self.speed * a for a in self.inner.act(states, explore=explore)]

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)


def main(parts: list[int]) -> None:
    print("part,speed,reward")
    for part in parts:
        sc = load_scenario(f"scenarios/multihop_split_d{part}.yaml")
        task_cfg, match_cfg = baseline_configs(sc.task)["greedy match"]
        task = task_cfg.build()
        match = build_learners(match_cfg, task.spec.obs_dims, task.spec.act_dims, 0)
        for s in SPEEDS:
            r = episode_rewards(task, Slowed(match, s), 500, baseline_rng(0)).mean()
            print(f"{part},{s},{r:.4f}", flush=True)


if __name__ == "__main__":
    main([int(p) for p in sys.argv[1:]] or [4, 8])
