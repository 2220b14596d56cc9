"""Is the learners' slow flight what costs them? Their final actors with every action number
scaled by s (the task clips to [-1, 1]), scored on the baselines' 500 episodes.

    python docs/results/multihop_split/learned_speed.py RUN_DIR [RUN_DIR ...]

Prints ``run,seed,output,speed,reward`` rows. ``greedy_speed.py`` prices a slower flight of
the greedy matching; this asks the converse of the learners: s > 1 speeds up every move,
including the last, short ones before a stop (which it overshoots).
"""

from __future__ import annotations

import sys
from typing import Any

from greedy_speed import Slowed  # the script beside this one

from cosim.evaluation import baseline_rng, episode_rewards
from cosim.results import load_run
from cosim.scenario import scenario_from_dict
from cosim.tasks import build_task

SPEEDS = (1.0, 1.2, 1.4, 1.7)


def trained(path: str) -> tuple[Any, Any, Any]:
    """A finished run's scenario, a fresh task of it and its final learners."""
    run = load_run(path)
    sc = scenario_from_dict(run.config)
    return sc, build_task(sc.task), run.learners()


def main(paths: list[str]) -> None:
    print("run,seed,output,speed,reward")
    for path in paths:
        sc, task, ln = trained(path)
        for s in SPEEDS:
            r = episode_rewards(task, Slowed(ln, s), 500, baseline_rng(0)).mean()
            print(f"{path},{sc.seed},{sc.learner.actor_output},{s},{r:.4f}", flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
