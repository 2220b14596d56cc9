"""cosim report: every promised figure and table, numbers that match the runs, clean errors."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
import yaml

from cosim.analytics import expand
from cosim.report import write_report
from cosim.sweep import run_sweep

PNG = b"\x89PNG\r\n\x1a\n"
FIGURES = ["reward", "eval_reward", "aoi_snapshot", "aoi_ccdf", "availability", "speed"]
LEARN = {
    "traffic": None,
    "task": {"kind": "spread"},
    "learner": {"kind": "random"},
    "train": {"eval_every": 5, "eval_episodes": 1},
    "steps": 500,  # learning runs cost more; the network-only ones need length for AoI > 500
}
SCENARIO = {
    "name": "rep",
    "steps": 1500,
    "network": {
        "topology": {"kind": "full", "n_agents": 2},
        "channel": {"kind": "bernoulli", "p": 0.3},
    },
    "traffic": {},
    "sweep": {
        "seeds": [0, 1],
        "grid": {"network.channel.p": [0.3679, 0.0183]},
        "configs": [
            {"label": "random", "with_grid": False, "set": LEARN},
            {"label": "net"},
        ],
    },
}


def _sweep(tmp: Path, data: dict) -> Path:
    (tmp / "s.yaml").write_text(yaml.safe_dump(data))
    res = run_sweep(tmp / "s.yaml", tmp / "out", workers=0, progress=False)
    assert res.exit_code == 0, res.failed
    return tmp / "out"


@pytest.fixture(scope="module")
def report(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    out = _sweep(tmp_path_factory.mktemp("rep"), SCENARIO)
    return out, write_report(out)


def _runs(out: Path, label: str) -> list[Path]:
    return sorted(
        p.parent for p in out.glob("*/seed_*/summary.json") if p.parent.parent.name == label
    )


def _png(path: Path) -> None:
    assert path.is_file() and path.stat().st_size > 2000, path
    assert path.read_bytes()[:8] == PNG


def test_every_figure_and_table_is_written(report: tuple[Path, Path]) -> None:
    out, rep = report
    assert rep == out / "report"
    for name in FIGURES:
        _png(rep / f"{name}.png")
    md = (rep / "report.md").read_text()
    for name in FIGURES:
        assert f"]({name}.png)" in md
    # on two agents every pair is one hop apart, and a grid of two values is no axis: only
    # the hop and swept-value figures have nothing to show
    assert md.count("skipped") == 2
    assert "**Against the swept value**: skipped: no swept numeric key with 3" in md
    assert "**AoI by hop distance**: skipped: every receiver is one hop" in md
    hops = pd.read_csv(rep / "aoi_hops.csv")
    assert set(hops["hops"]) == {1} and {"policy", "data"} <= set(hops["kind"])
    table = pd.read_csv(rep / "summary.csv")
    assert list(table["label"]) == ["random", "net,p=0.3679", "net,p=0.0183"]
    assert len(pd.read_csv(rep / "runs.csv")) == 6


def test_table_numbers_match_the_runs(report: tuple[Path, Path]) -> None:
    out, rep = report
    table = pd.read_csv(rep / "summary.csv").set_index("label")
    md = (rep / "report.md").read_text()
    for label in table.index:
        dirs = _runs(out, label)
        row = table.loc[label]
        summaries = [json.loads((d / "summary.json").read_text()) for d in dirs]
        assert row["n_seeds"] == len(dirs) == 2
        avail = np.mean([[a["fraction"] for a in s["availability"]] for s in summaries])
        assert row["availability"] == pytest.approx(avail)
        assert row["wall_s"] == pytest.approx(np.mean([s["wall_s"] for s in summaries]))
        speed = [s.get("steps_per_s") or s["steps"] / s["wall_s"] for s in summaries]
        assert row["steps_per_s"] == pytest.approx(np.mean(speed))
        ages = []
        for d in dirs:
            aoi = pd.read_parquet(d / "aoi.parquet")
            a = expand(aoi[aoi["kind"] == "policy"], summaries[0]["steps"]).to_numpy().ravel()
            ages.append(a[~np.isnan(a)])
        pooled = np.concatenate(ages)
        if label == "random":  # 0 policy parameters: nothing to deliver, no policy age
            assert pooled.size == 0 and np.isnan(row["policy_aoi_mean"])
            epochs = [pd.read_parquet(d / "epochs.parquet") for d in dirs]
            window = max(1, min(25, len(epochs[0]) // 10))
            assert f"last {window} epochs" in md
            finals = [e.sort_values("epoch")["reward"].tail(window).mean() for e in epochs]
            assert row["final_train_reward"] == pytest.approx(np.mean(finals))
            assert row["final_train_reward_std"] == pytest.approx(np.std(finals, ddof=1))
            evals = [s["final_eval_reward"] for s in summaries]
            assert row["final_eval_reward"] == pytest.approx(np.mean(evals))
            assert f"{np.mean(finals):.4f} ± {np.std(finals, ddof=1):.4f}" in md
        else:
            assert np.isnan(row["final_train_reward"]) and np.isnan(row["final_eval_reward"])
            assert row["policy_aoi_mean"] == pytest.approx(pooled.mean())
            assert row["p_policy_aoi_gt_500"] == pytest.approx((pooled > 500).mean())
            assert (
                f"| {label} | 2 | – | – | {pooled.mean():.1f} | {(pooled > 500).mean():.4f} |" in md
            )
    assert table.loc["net,p=0.0183", "p_policy_aoi_gt_500"] > 0  # the threshold is exercised
    assert table.loc["net,p=0.0183", "network.channel.p"] == 0.0183


def test_network_only_sweep_skips_reward_figures(tmp_path: Path) -> None:
    data = {
        **SCENARIO,
        "steps": 300,
        "sweep": {"seeds": [0], "grid": {"network.channel.p": [0.3, 0.1]}},
    }
    rep = write_report(_sweep(tmp_path, data), tmp_path / "rep")
    md = (rep / "report.md").read_text()
    assert "**Reward per epoch**: skipped: no run has epochs.parquet" in md
    assert "**Eval reward**: skipped" in md
    assert not (rep / "reward.png").exists() and not (rep / "eval_reward.png").exists()
    for name in ("aoi_snapshot", "aoi_ccdf", "availability", "speed"):
        _png(rep / f"{name}.png")
    assert "| p=0.3 | 1 | – | – |" in md


def test_report_of_a_single_run(report: tuple[Path, Path], tmp_path: Path) -> None:
    out, _ = report
    rep = write_report(out / "random/seed_1", tmp_path / "one")
    assert rep == tmp_path / "one"
    table = pd.read_csv(rep / "summary.csv")
    assert list(table["label"]) == ["rep"] and table["n_seeds"].item() == 1
    assert np.isnan(table["final_train_reward_std"].item())
    _png(rep / "reward.png")
    assert "**Policy AoI CCDF**: skipped" in (rep / "report.md").read_text()


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "cosim", *args], capture_output=True, text=True, timeout=120
    )


def test_cli_report_on_a_directory_that_is_not_a_run(tmp_path: Path) -> None:
    (tmp_path / "x.txt").write_text("x")
    res = _cli("report", str(tmp_path))
    assert res.returncode == 2
    assert res.stderr.strip().splitlines() == [
        f"error: {tmp_path}: is not a run or sweep directory (no summary.json or sweep.json)"
    ]
    (tmp_path / "config.yaml").write_text("steps: 1\n")
    res = _cli("report", str(tmp_path))
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert res.stderr.strip().splitlines() == [
        f"error: {tmp_path}: is an unfinished run (no summary.json); run it again"
    ]
    assert not (tmp_path / "report").exists()


def test_baselines_variance_and_posthoc_evaluation(
    report: tuple[Path, Path], tmp_path: Path
) -> None:
    from cosim.evaluation import baseline_rng
    from cosim.tasks.spread import SpreadConfig, SpreadTask

    out, _ = report
    rep = write_report(out, tmp_path / "b", baseline_episodes=40, eval_episodes=6)
    b = pd.read_csv(rep / "baselines.csv").set_index("baseline")
    assert list(b.index) == [
        "random",
        "stand still",
        "nearest landmark",
        "own landmark",
        "greedy match",
        "best constant",
    ]
    assert (b["episodes"] == 40).all() and b["group"].nunique() == 1
    # stand still, scored by hand on the same episodes
    task, rng, per_episode = SpreadTask(SpreadConfig()), baseline_rng(0), []
    for _ in range(40):
        task.reset(rng)
        a = np.float32([0.001, 0.0])
        per_episode.append(np.mean([task.step([a, a]).rewards.mean() for _ in range(25)]))
    assert b.loc["stand still", "reward"] == pytest.approx(np.mean(per_episode), abs=1e-12)
    assert b.loc["best constant", "reward"] >= b.loc["stand still", "reward"] - 1e-12
    assert (
        b.loc["random", "reward"]
        < b.loc["nearest landmark", "reward"]
        < b.loc["stand still", "reward"]
    )
    md = (rep / "report.md").read_text()
    assert "## Baselines" in md and "| stand still |" in md
    assert "Grey lines: the baselines" in md
    # variance: one row per learning config, finite within-seed std
    v = pd.read_csv(rep / "variance.csv")
    assert list(v["label"]) == ["random"] and np.isfinite(v["within_seed_std"]).all()
    assert "## Training variance" in md
    # learning speed: one column per baseline level, the epoch or nothing
    speed = pd.read_csv(rep / "learning_speed.csv").set_index("label")
    assert len(speed.columns) == len(b) + 1 and "## Learning speed" in md
    assert speed.columns[-1].startswith("0.9 x lowest final (") and speed.iloc[:, -1].notna().all()
    assert speed.columns[0] == f"random ({b.loc['random', 'reward']:.3f})"
    still = f"stand still ({b.loc['stand still', 'reward']:.3f})"
    assert np.isnan(speed.loc["random", still])  # random actions never stand still's level
    # post-hoc: each run's learners on the baselines' first 6 episodes
    runs = pd.read_csv(rep / "runs.csv").set_index("run")
    learned = runs[runs["label"] == "random"]["posthoc_eval_reward"]
    assert len(learned) == 2 and learned.between(0.05, 0.4).all()
    summary = pd.read_csv(rep / "summary.csv").set_index("label")
    assert summary.loc["random", "posthoc_eval_reward"] == pytest.approx(learned.mean())
    assert "post-hoc eval reward" in md


def test_baseline_lines_are_drawn_one_per_baseline() -> None:
    from matplotlib.figure import Figure

    from cosim.report import _plot_baselines

    b = pd.DataFrame(
        {
            "group": [0, 0],
            "labels": ["x", "x"],
            "baseline": ["random", "stand still"],
            "reward": [0.1, 0.5],
        }
    )
    ax = Figure().subplots()
    _plot_baselines(ax, b)
    ys = sorted(line.get_ydata()[0] for line in ax.get_lines())
    assert ys == [0.1, 0.5]
    assert sorted(line.get_label() for line in ax.get_lines()) == ["random", "stand still"]


def test_baselines_of_several_tasks_are_named_by_their_labels_shared_prefix() -> None:
    from matplotlib.figure import Figure

    from cosim.report import _legend, _plot_baselines, task_name

    assert task_name(["d4,centralized", "d4,line,flooding,lambda=e^-1"], 0) == "d4"
    assert task_name(["centralized", "lambda=e^-1"], 1) == "task 2"
    b = pd.DataFrame(
        {
            "group": [0, 1],
            "task": ["d4", "d8"],
            "labels": ["d4,a;d4,b", "d8,a"],
            "baseline": ["random", "random"],
            "reward": [0.6, 0.66],
        }
    )
    ax = Figure().subplots()
    for k in range(8):
        ax.plot([0, 1], [k, k], label=f"config {k}")
    _plot_baselines(ax, b)
    labels = [line.get_label() for line in ax.get_lines()]
    assert labels[-2:] == ["random (d4)", "random (d8)"]
    _legend(ax)  # 10 entries: beside the axes, not over the curves
    assert ax.get_legend().get_bbox_to_anchor().x0 > ax.bbox.x1 - 1


def _diagnosed_3dpg_run(
    run_dir: Path, scenario: dict, critic: list[int], episodes: int
) -> tuple[Any, pd.Series]:
    """A short 3DPG run of ``scenario`` (steps, task, network) in ``run_dir`` and its
    ``cosim diagnose`` row on ``episodes`` episodes."""
    from cosim.diagnose import diagnose_sweep
    from cosim.runner import run_to_dir
    from cosim.scenario import scenario_from_dict

    learner = {"kind": "3dpg", "critic": {"hidden": critic}, "batch_size": 16}
    learner |= {"learning_starts": 32, **scenario.get("learner", {})}
    sc = scenario_from_dict({**scenario, "learner": learner})
    run_to_dir(sc, run_dir, progress=False)
    return sc, diagnose_sweep(run_dir, episodes=episodes).iloc[0]


def test_diagnose_gives_no_tanh_slope_for_a_clip_actor(tmp_path: Path) -> None:
    """A clip output has slope 1 inside the box: 1 - a^2 would describe a tanh it lacks."""
    spread = {"steps": 150, "task": {"kind": "spread"}, "learner": {"actor_output": "clip"}}
    _, row = _diagnosed_3dpg_run(tmp_path / "run", spread, [32, 16], episodes=2)
    assert np.isnan(row["tanh_slope"])
    assert 0.0 <= row["saturated"] <= 1.0 and np.isfinite(row["q"])


def test_diagnose_agrees_with_the_post_hoc_evaluation(tmp_path: Path) -> None:
    from cosim.results import load_run

    spread = {"steps": 150, "task": {"kind": "spread"}}
    _, row = _diagnosed_3dpg_run(tmp_path / "run", spread, [32, 16], episodes=4)
    assert row["reward"] == pytest.approx(load_run(tmp_path / "run").evaluate(4), abs=1e-12)
    for key in ("coverage", "angle_factor", "saturated", "direction_R"):
        assert 0.0 <= row[key] <= 1.0, key
    assert 0.0 < row["tanh_slope"] <= 1.0 and row["action_norm"] <= 2**0.5 + 1e-6
    assert np.isfinite(row["q"]) and np.isfinite(row["q_radial"]) and row["mc_return"] > 0
    assert 0.0 <= row["end_distance"] <= 2 * 2**0.5
    assert np.isfinite(row["reach_q_gain"]) and np.isfinite(row["reach_mc_gain"])
    assert np.isnan(row["matched_share"])  # 2 agents, 3 landmarks: no one-to-one assignment
    assert 0.0 < row["end_split_flown"] <= 1.0
    assert np.isnan(row["least_split_flown"])  # likewise
    assert 0.0 <= row["arrived"] <= 1.0
    if row["arrived"] > 0:  # no agent arrives before the fewest steps allow
        assert row["arrival_steps"] >= row["arrival_fewest"] >= 0
        assert row["arrival_late"] == pytest.approx(row["arrival_steps"] - row["arrival_fewest"])
    r = _cli("diagnose", str(tmp_path / "run"), "--episodes", "2")
    assert r.returncode == 0 and "angle_factor" in r.stdout, r.stderr
    r = _cli("diagnose", str(tmp_path / "run"), "--episodes", "0")
    assert r.returncode == 2 and r.stderr.strip() == "error: --episodes: must be >= 1"


def test_learning_speed_is_read_per_task_group(tmp_path: Path) -> None:
    """Two tasks in one report: each task's learners get their own baselines' levels."""

    def learn(n: int) -> dict:
        return {
            **LEARN,
            "steps": 250,
            "network.topology": {"kind": "full", "n_agents": n},
            "task": {"kind": "spread", "n_agents": n, "n_landmarks": n},
        }

    data = {
        "name": "two-tasks",
        "steps": 250,
        "network": {"topology": {"kind": "full", "n_agents": 2}, "channel": {"kind": "ideal"}},
        "sweep": {
            "seeds": [0],
            "configs": [
                {"label": "d2,random", "set": learn(2)},
                {"label": "d3,random", "set": learn(3)},
            ],
        },
    }
    rep = write_report(_sweep(tmp_path, data), tmp_path / "r", baseline_episodes=20)
    b = pd.read_csv(rep / "baselines.csv")
    # one config per task: its name is the whole label
    assert sorted(b["task"].unique()) == ["d2,random", "d3,random"]
    speed = pd.read_csv(rep / "learning_speed.csv")
    assert list(speed["task"]) == list(speed["label"]) == ["d2,random", "d3,random"]
    for task, row in speed.set_index("task").iterrows():
        random = b[(b["task"] == task) & (b["baseline"] == "random")]["reward"].item()
        own = [c for c in speed.columns if c.startswith("random (") and pd.notna(row[c])]
        # each task's row is filled in its own baseline's column, not the other task's
        assert own == [f"random ({random:.3f})"], (task, own)
    md = (rep / "report.md").read_text()
    assert "## Learning speed" in md and "### d2,random" in md and "### d3,random" in md


def test_network_figures_are_read_against_a_swept_value(tmp_path: Path) -> None:
    ideal = {"label": "ideal", "with_grid": False, "set": {"network.channel": {"kind": "ideal"}}}
    sweep = {
        "seeds": [0, 1],
        "grid": {"network.channel.p": [0.05, 0.2, 0.8]},
        "configs": [{"label": "net"}, ideal],
    }
    data = {**SCENARIO, "name": "axis", "steps": 600, "sweep": sweep}
    rep = write_report(_sweep(tmp_path, data), tmp_path / "r", baseline_episodes=0)
    t = pd.read_csv(rep / "against_axis.csv")
    assert set(t["metric"]) == {"policy_aoi", "availability"}  # network-only: no reward
    aoi = t[(t["metric"] == "policy_aoi") & t["value"].notna()].sort_values("value")
    assert list(aoi["value"]) == [0.05, 0.2, 0.8] and (aoi["n"] == 2).all()
    assert aoi["mean"].is_monotonic_decreasing  # more access, fresher policies
    ref = t[(t["metric"] == "policy_aoi") & t["value"].isna()]
    assert list(ref["series"]) == ["ideal"] and ref["mean"].item() < aoi["mean"].min()
    md = (rep / "report.md").read_text()
    assert "## Against network.channel.p" in md and "| ideal |" in md
    _png(rep / "against_axis.png")


def test_a_learning_grid_is_read_against_its_key_per_task(tmp_path: Path) -> None:
    """A grid over the landmarks: three tasks of one name prefix, rewards against the key."""
    data = {
        "name": "grid-tasks",
        "steps": 250,
        "network": {"topology": {"kind": "full", "n_agents": 2}, "channel": {"kind": "ideal"}},
        "task": {"kind": "spread"},
        "learner": {"kind": "random"},
        "train": {"eval_every": 5, "eval_episodes": 1},
        "sweep": {
            "seeds": [0],
            "grid": {"task.n_landmarks": [2, 3, 4]},
            "configs": [
                {"label": "x,a"},
                {"label": "x,b", "set": {"learner.kind": "scripted", "learner.policy": "constant"}},
            ],
        },
    }
    rep = write_report(_sweep(tmp_path, data), tmp_path / "r", baseline_episodes=10)
    b = pd.read_csv(rep / "baselines.csv")
    tasks = list(dict.fromkeys(b["task"]))
    assert len(tasks) == 3 and len(set(tasks)) == 3  # one prefix "x", three tasks kept apart
    speed = pd.read_csv(rep / "learning_speed.csv")
    assert sorted(speed["task"].unique()) == sorted(tasks) and len(speed) == 6
    t = pd.read_csv(rep / "against_axis.csv")
    reward = t[t["metric"] == "reward"]
    assert set(reward["series"]) == {"x,a", "x,b"}
    assert sorted(reward["value"].unique()) == [2, 3, 4] and reward["mean"].notna().all()
    runs = pd.read_csv(rep / "runs.csv")
    assert len(runs) == 6
    md = (rep / "report.md").read_text()
    assert "## Against task.n_landmarks" in md and "final train reward: series" in md


def test_diagnose_flies_each_start_s_least_distance_split(tmp_path: Path) -> None:
    """``least_split_flown`` is the mean reward of the start's least-distance assignment
    flown straight, on the evaluation's episodes (here two agents and two stations)."""
    from cosim.diagnose import fly_split, least_distance_assignment
    from cosim.evaluation import baseline_rng

    task_cfg = {
        "kind": "spread",
        "n_agents": 2,
        "n_landmarks": 2,
        "coordination": False,
        "landmark_positions": [-0.5, 0.0, 0.5, 0.0],
    }
    two = {"steps": 100, "network": {"topology": {"kind": "full", "n_agents": 2}}}
    sc, row = _diagnosed_3dpg_run(tmp_path / "run", {**two, "task": task_cfg}, [16, 8], 6)
    task, rng, by_hand, splits = sc.task.build(), baseline_rng(0), [], set()
    for _ in range(6):
        task.reset(rng)
        split = least_distance_assignment(task.agents, task.landmarks)
        splits.add(split)
        by_hand.append(fly_split(task, split, sc.task.max_displacement).mean())
    assert splits == {(0, 1), (1, 0)}  # both splits occur, so a fixed one would not match
    assert row["least_split_flown"] == pytest.approx(np.mean(by_hand), abs=1e-12)


def test_diagnose_reads_difference_rewards_against_each_agents_own_return(tmp_path: Path) -> None:
    """With difference rewards each critic learns its agent's own reward: ``mc_return`` is
    the mean over agents of their own discounted returns, ``reward`` the team's."""
    from cosim.evaluation import baseline_rng
    from cosim.results import load_run

    task_cfg = {"kind": "spread", "n_agents": 2, "n_landmarks": 2, "reward": "difference"}
    two = {"steps": 150, "network": {"topology": {"kind": "full", "n_agents": 2}}}
    sc, row = _diagnosed_3dpg_run(tmp_path / "run", {**two, "task": task_cfg}, [16, 8], 3)
    ln, task, rng = load_run(tmp_path / "run").learners(), sc.task.build(), baseline_rng(0)
    own, team = [], []
    for _ in range(3):
        st = task.reset(rng)
        for _t in range(task.spec.horizon):
            res = task.step(ln.act(st, explore=False))
            own.append(res.rewards)
            team.append(res.score)
            st = res.next_states
    gamma, h = ln.discount(), task.spec.horizon
    own_r = np.asarray(own).reshape(3, h, 2)
    disc = gamma ** np.arange(h)
    by_hand = (np.einsum("eha,h->ea", own_r, disc) + gamma**h * own_r[:, -1] / (1 - gamma)).mean()
    assert row["mc_return"] == pytest.approx(by_hand, rel=1e-9)
    assert row["reward"] == pytest.approx(np.mean(team), abs=1e-12)
    assert row["reward"] > own_r.mean()  # a difference reward is below the team's


def test_wrap_label_breaks_after_commas_within_the_width() -> None:
    from cosim.report import wrap_label

    label = "d4,grid,flooding,lambda=e^-1,entity,share=0.5,scale=0.25"
    lines = wrap_label(label, 28).split("\n")
    assert "".join(lines) == label and len(lines) == 2
    assert all(len(line) <= 29 for line in lines)  # a line may end in its comma
    assert wrap_label("short") == "short"
    assert wrap_label("a" * 40 + ",b", 10) == "a" * 40 + ",\nb"


def test_speed_figure_keeps_its_axes_with_long_config_labels(tmp_path: Path) -> None:
    """Config labels of 60 characters once collapsed the axes under constrained layout."""
    import types
    import warnings

    from cosim.report import fig_speed

    labels = [
        "d4,grid,flooding,lambda=e^-1,entity,share=0.5,scale=0.25",
        "d4,centralized,entity,scale=0.25",
        "d8,grid,flooding,lambda=e^-1,entity,share=0.5,scale=0.25,kind=maddpg",
    ]
    runs = pd.DataFrame(
        {"label": labels, "wall_s": [4400.0, 4100.0, 9000.0], "steps_per_s": [22.7, 24.2, 5.0]}
    )
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        fig_speed(types.SimpleNamespace(runs=runs, labels=labels), tmp_path / "speed.png")
    assert (tmp_path / "speed.png").stat().st_size > 0
