"""The reward at each step of an episode (``cosim diagnose --by-step``): the same episodes
as the post-hoc evaluation and the baselines, step by step."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from cosim.diagnose import rewards_by_step
from cosim.evaluation import baseline_rng, baseline_step_rewards, episode_rewards, step_rewards
from cosim.tasks.spread import SpreadConfig
from learners.config import ScriptedConfig
from learners.scripted import ScriptedLearners

FIXED = SpreadConfig(
    n_agents=4,
    n_landmarks=4,
    coordination=False,
    observation=("landmarks", "others"),
    landmark_positions=(-0.5, -0.5, 0.5, -0.5, -0.5, 0.5, 0.5, 0.5),
)


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "cosim", *args], capture_output=True, text=True, timeout=120
    )


def test_step_rewards_average_to_the_episode_rewards() -> None:
    task = FIXED.build()
    own = ScriptedLearners(
        ScriptedConfig(policy="own_landmark", n_landmarks=4, gain=10.0),
        task.spec.obs_dims,
        task.spec.act_dims,
        0,
    )
    per_step = step_rewards(task, own, 30, baseline_rng(0))
    per_episode = episode_rewards(task, own, 30, baseline_rng(0))
    assert per_step.shape == (30, FIXED.horizon)
    assert per_step.mean(axis=1) == pytest.approx(per_episode, abs=1e-15)


def test_the_fixed_assignment_settles_on_the_stations() -> None:
    """own landmark reaches every station within the horizon (2 / 0.1 = 20 steps at most,
    per axis), where the coverage reward is exactly 1, and so does greedy match on these
    episodes; the greedy rule's collisions keep it below that at every step."""
    base = baseline_step_rewards(FIXED, 40)
    own, greedy = base["own landmark"].mean(axis=0), base["nearest landmark"].mean(axis=0)
    assert own[20:] == pytest.approx(1.0, abs=1e-12)
    assert np.all(np.diff(own) >= 0)  # never farther: each agent flies straight to its own
    assert own[0] < 0.7
    assert greedy.max() < 0.9 and own.mean() > greedy.mean()
    # the split chosen by the state: it too ends on every station, and it gets there sooner
    match = base["greedy match"].mean(axis=0)
    assert match[20:] == pytest.approx(1.0, abs=1e-12)
    assert match.mean() > own.mean() + 0.02
    assert set(base) == {
        "random",
        "stand still",
        "nearest landmark",
        "own landmark",
        "greedy match",
    }


def test_by_step_table_and_cli_on_a_finished_run(tmp_path: Path) -> None:
    from cosim.results import load_run
    from cosim.runner import run_to_dir
    from cosim.scenario import scenario_from_dict

    sc = scenario_from_dict(
        {
            "steps": 100,
            "task": {"kind": "spread"},
            "learner": {"kind": "random"},
        }
    )
    run_to_dir(sc, tmp_path / "run", progress=False)
    table = rewards_by_step(tmp_path / "run", episodes=6)
    run_rows = table[table["seed"] >= 0]
    assert sorted(run_rows["step"]) == list(range(1, 26))
    # the mean over the steps is the post-hoc evaluation on the same episodes
    posthoc = load_run(tmp_path / "run").evaluate(6)
    assert run_rows["reward"].mean() == pytest.approx(posthoc, abs=1e-12)
    assert {"random", "stand still", "nearest landmark"} <= set(table["label"])

    # the CLI writes the table and its figure, also for a learner diagnose has no row for
    out = tmp_path / "steps.csv"
    r = _cli("diagnose", str(tmp_path / "run"), "--episodes", "2", "--by-step", str(out))
    assert r.returncode == 0, r.stderr
    assert "no run of an actor-critic learner" in r.stderr
    assert len(pd.read_csv(out)) == len(table) and out.with_suffix(".png").stat().st_size > 0
    bad = tmp_path / "other.png"
    r = _cli("diagnose", str(tmp_path / "run"), "--by-step", str(bad))
    assert r.returncode == 2 and not bad.exists()
    assert r.stderr.strip() == (
        "error: --by-step: must name a .csv file (its figure goes beside it, .png)"
    )
