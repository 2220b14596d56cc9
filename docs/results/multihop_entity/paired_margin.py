"""How sure is the margin over greedy match? Each run's final learners and the greedy
match baseline on the same 500 episodes (the baselines' and the post-hoc evaluation's),
episode by episode.

    python docs/results/multihop_entity/paired_margin.py RUN_DIR [RUN_DIR ...]

Prints ``run,seed,learners,greedy_match,margin,margin_se,episodes_above`` rows: both
mean rewards per step, their mean difference per episode and its standard error (the
std of the per-episode differences over sqrt(500)), and the share of episodes in which
the learners score more. The learners' mean is checked against the run's stored post-hoc
evaluation, so the rows are those of the report.
"""

from __future__ import annotations

import csv
import json
import math
import sys
from pathlib import Path

from cosim.evaluation import baseline_configs, baseline_rng, episode_rewards
from cosim.results import load_run
from cosim.scenario import scenario_from_dict
from cosim.tasks import build_task
from learners import build_learners

EPISODES = 500


def greedy_match(task_cfg: object) -> object:
    """Per-episode rewards of the greedy match baseline, as ``cosim report`` scores it."""
    tcfg, lcfg = baseline_configs(task_cfg)["greedy match"]
    task = build_task(tcfg)
    try:
        ln = build_learners(lcfg, task.spec.obs_dims, task.spec.act_dims, 0)
        return episode_rewards(task, ln, EPISODES, baseline_rng(0))
    finally:
        task.close()


def main(paths: list[str]) -> None:
    out = csv.writer(sys.stdout, lineterminator="\n")  # sweep run ids hold commas
    out.writerow(
        ["run", "seed", "learners", "greedy_match", "margin", "margin_se", "episodes_above"]
    )
    for path in paths:
        run = load_run(path)
        sc = scenario_from_dict(run.config)
        task = build_task(sc.task)
        try:
            mine = episode_rewards(task, run.learners(), EPISODES, baseline_rng(0))
        finally:
            task.close()
        stored_at = Path(path) / "evaluations.json"
        stored = json.loads(stored_at.read_text()) if stored_at.is_file() else []
        done = [e["reward"] for e in stored if e["episodes"] == EPISODES and e["seed"] == 0]
        if done and not math.isclose(done[0], float(mine.mean()), abs_tol=1e-9):
            raise SystemExit(f"{path}: {mine.mean()} is not the stored post-hoc {done[0]}")
        ref = greedy_match(sc.task)
        diff = mine - ref
        se = float(diff.std(ddof=1)) / math.sqrt(len(diff))
        means = [f"{v:.4f}" for v in (mine.mean(), ref.mean(), diff.mean(), se)]
        out.writerow([path, sc.seed, *means, f"{(diff > 0).mean():.3f}"])
        sys.stdout.flush()


if __name__ == "__main__":
    main(sys.argv[1:])
