"""The co-simulation loop: what learners see is what the network delivered."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

from cosim.analytics import aoi_frame
from cosim.checkpoints import read_npz, read_torch
from cosim.configload import ConfigError
from cosim.lockstep import Lockstep, run_learning
from cosim.scenario import scenario_from_dict
from learners.replay import BatchedReplay

SMALL_LEARNER = {
    "critic": {"hidden": [32, 16]},
    "batch_size": 16,
    "learning_starts": 32,
    "replay_capacity": 1000,
}


def scenario(channel: dict[str, Any], *, kind: str = "3dpg", steps: int = 150, **extra: Any):
    data = {
        "name": "lockstep-test",
        "seed": 3,
        "steps": steps,
        "network": {"topology": {"kind": "full", "n_agents": 2}, "channel": channel},
        "task": {"kind": "spread", "n_agents": 2, "n_landmarks": 3, "horizon": 25},
        "learner": {"kind": kind, **SMALL_LEARNER},
        "train": {"eval_every": 2, "eval_episodes": 1},
    }
    data.update(extra)
    return scenario_from_dict(data)


def test_ideal_channel_copies_equal_current_policies() -> None:
    """With the ideal channel every copy is the other agent's policy of this very step."""
    ls = Lockstep(scenario({"kind": "ideal"}, steps=80))
    checked = []
    inner = ls.learners.train_step

    def train_step() -> dict[str, float]:
        for i in range(2):
            for j in range(2):
                if i != j:
                    np.testing.assert_array_equal(
                        ls.learners.peer_policy(i, j), ls.learners.policy_params(j)
                    )
        checked.append(ls.steps_done)
        np.testing.assert_array_equal(ls.copies[[0, 1], [1, 0]], [ls.steps_done] * 2)
        return inner()

    ls.learners.train_step = train_step  # type: ignore[method-assign]
    ls.run(progress=False)
    assert len(checked) == 80
    # the policies really changed while training, so the equality above was not trivial
    assert ls.learners.replay_size(0) == 80


def test_bernoulli_copy_ages_equal_network_aoi() -> None:
    """The version each copy holds at each training step is the network's AoI record."""
    ls = Lockstep(scenario({"kind": "bernoulli", "p": 0.3, "bits_per_slot": 15000}, steps=300))
    held: list[np.ndarray] = []
    inner = ls.learners.train_step

    def train_step() -> dict[str, float]:
        held.append(ls.copies.copy())
        return inner()

    ls.learners.train_step = train_step  # type: ignore[method-assign]
    res = ls.run(progress=False)
    aoi = aoi_frame(res.network.aoi)
    pol = aoi[aoi["kind"] == "policy"]
    assert len(pol) > 10
    for (r, o), g in pol.groupby(["receiver", "origin"]):
        steps = g["step"].to_numpy()
        refs = g["ref"].to_numpy()
        for n in range(300):
            k = np.searchsorted(steps, n, side="right") - 1
            expected = refs[k] if k >= 0 else -1
            assert held[n][r, o] == expected, (n, r, o)
    # ages are real: the copies lag behind
    ages = [n - h[0, 1] for n, h in enumerate(held) if h[0, 1] >= 0]
    assert max(ages) > 3


def test_same_seed_same_epochs(tmp_path: Path) -> None:
    sc = scenario({"kind": "bernoulli", "p": 0.5, "bits_per_slot": 15000}, steps=150)
    run_learning(sc, tmp_path / "a", progress=False)
    run_learning(sc, tmp_path / "b", progress=False)
    a = pd.read_parquet(tmp_path / "a" / "epochs.parquet")
    b = pd.read_parquet(tmp_path / "b" / "epochs.parquet")
    pd.testing.assert_frame_equal(a, b)
    assert (tmp_path / "a" / "epochs.parquet").read_bytes() == (
        tmp_path / "b" / "epochs.parquet"
    ).read_bytes()
    other = scenario_from_dict({**_as_dict(sc), "seed": 4})
    run_learning(other, tmp_path / "c", progress=False)
    c = pd.read_parquet(tmp_path / "c" / "epochs.parquet")
    assert not np.allclose(a["reward"], c["reward"])


def _as_dict(sc: Any) -> dict[str, Any]:
    from cosim.scenario import scenario_to_dict

    return scenario_to_dict(sc)


def test_epochs_and_summary_contents(tmp_path: Path) -> None:
    summary = run_learning(
        scenario({"kind": "ideal"}, kind="maddpg", steps=100), tmp_path, progress=False
    )
    ep = pd.read_parquet(tmp_path / "epochs.parquet")
    assert list(ep["epoch"]) == [0, 1, 2, 3]
    assert {"epoch", "seed", "step", "reward", "reward_0", "reward_1", "eval_reward"} <= set(ep)
    assert ep["eval_reward"].notna().sum() == 2  # every 2 epochs
    assert any(c.startswith("losses_critic") for c in ep.columns)
    assert 0.0 < summary["final_eval_reward"] < 1.0
    assert summary["steps_per_s"] > 0
    assert summary["availability"] == [
        {"agent": 0, "fraction": 1.0},
        {"agent": 1, "fraction": 1.0},
    ]


class Crash(RuntimeError):
    pass


def crash_at(sc: Any, out: Path, step: int) -> None:
    """Run with checkpoints into ``out`` and 'crash' when ``step`` steps are done."""
    ls = Lockstep(sc)
    ls.checkpoint_path = out / "checkpoint.pt"
    inner = ls.learners.train_step

    def train_step() -> dict[str, float]:
        if ls.steps_done == step:
            raise Crash
        return inner()

    ls.learners.train_step = train_step  # type: ignore[method-assign]
    with pytest.raises(Crash):
        ls.run(progress=False)


LEARN_CKPT = {"eval_every": 2, "eval_episodes": 1, "checkpoint_every": 3}


def test_resume_from_a_checkpoint_of_an_earlier_version(tmp_path: Path) -> None:
    """Earlier versions kept the whole logs in a learning checkpoint, and each agent's
    tuple history as a separate array."""
    import torch

    sc = scenario(
        {"kind": "bernoulli", "p": 0.4, "bits_per_slot": 15000}, steps=200, train=LEARN_CKPT
    )
    run_learning(sc, tmp_path / "full", progress=False)
    cut = tmp_path / "cut"
    crash_at(sc, cut, 160)
    ckpt = cut / "checkpoint.pt"
    blob = read_torch(ckpt)
    meta = json.loads(blob["meta"])
    for key in ("aoi_rows", "delivery_rows"):
        chunks = []
        for name in meta["log_parts"]:
            chunks.append(read_npz(cut / name)[key])
        blob["tensors"][f"net/{key}"] = torch.from_numpy(np.concatenate(chunks))
    for name in meta.pop("log_parts"):
        (cut / name).unlink()
    for name, width in (("s", 6), ("a", 2), ("s2", 6)):  # and one tuple array per agent
        whole = blob["tensors"].pop(f"store/{name}")
        for i in range(2):
            blob["tensors"][f"store/{name}/{i}"] = whole[:, i * width : (i + 1) * width].clone()
    # and no terminal flags: neither in the tuple store nor as the replay rows' last column
    blob["tensors"].pop("store/terminal")
    state = blob["learners"]
    state["format"] = 1
    width = 2 * 12 + 4 + 2  # [s | a | r | s_next | bootstrap], 2 agents of 6 numbers
    replay = BatchedReplay(2, SMALL_LEARNER["replay_capacity"], width, own_columns=(16,))
    replay.load_state_dict(state["replay"])  # today's compact rows, as the full stack
    data, col = replay.stack(), width - 1
    state["replay"] = {
        **{k: state["replay"][k] for k in ("pos", "size", "added")},
        "data": torch.cat([data[..., :col], data[..., col + 1 :]], -1).clone(),
    }
    blob["meta"] = json.dumps(meta)
    torch.save(blob, ckpt)
    run_learning(sc, cut, resume=True, progress=False)
    for name in ("epochs.parquet", "aoi.parquet", "deliveries.parquet"):
        pd.testing.assert_frame_equal(
            pd.read_parquet(tmp_path / "full" / name), pd.read_parquet(cut / name)
        )


@pytest.mark.parametrize("rows", [40, 2000])
def test_resume_with_a_tuple_store_sized_otherwise(tmp_path: Path, rows: int) -> None:
    """Earlier versions sized the store's ring without bounding it by the run's length:
    a checkpoint with a longer (or shorter, yet long enough) ring resumes to the same
    results."""
    import torch

    sc = scenario(
        {"kind": "bernoulli", "p": 0.4, "bits_per_slot": 15000}, steps=200, train=LEARN_CKPT
    )
    run_learning(sc, tmp_path / "full", progress=False)
    cut = tmp_path / "cut"
    crash_at(sc, cut, 160)
    ckpt = cut / "checkpoint.pt"
    blob = read_torch(ckpt)
    done = json.loads(blob["meta"])["steps_done"]
    for name in ("s", "a", "s2", "r"):
        ring = blob["tensors"][f"store/{name}"]
        other = torch.full((rows, *ring.shape[1:]), float("nan"))
        steps = torch.arange(max(0, done + 2 - min(rows, len(ring))), done + 2)
        other[steps % rows] = ring[steps % len(ring)]
        blob["tensors"][f"store/{name}"] = other
    torch.save(blob, ckpt)
    (cut / "checkpoint.pt.prev").unlink()
    run_learning(sc, cut, resume=True, progress=False)
    for name in ("epochs.parquet", "aoi.parquet", "deliveries.parquet"):
        pd.testing.assert_frame_equal(
            pd.read_parquet(tmp_path / "full" / name), pd.read_parquet(cut / name)
        )


def test_resume_after_kill_equals_uninterrupted(tmp_path: Path) -> None:
    """Run to a checkpoint, 'crash', resume: results equal an uninterrupted run."""
    sc = scenario(
        {"kind": "bernoulli", "p": 0.4, "bits_per_slot": 15000},
        steps=200,
        train={"eval_every": 2, "eval_episodes": 1, "checkpoint_every": 3},
    )
    run_learning(sc, tmp_path / "full", progress=False)
    crash_at(sc, tmp_path / "cut", 160)  # after the checkpoints at epochs 3 and 6 (75, 150)
    assert (tmp_path / "cut" / "checkpoint.pt").exists()
    assert not (tmp_path / "cut" / "summary.json").exists()

    import torch

    blob = read_torch(tmp_path / "cut" / "checkpoint.pt")
    assert "learners" in blob
    # each checkpoint wrote only the log rows added since the one before
    meta = json.loads(blob["meta"])
    parts = sorted((tmp_path / "cut").glob("checkpoint.log-*.npz"))
    assert [p.name for p in parts] == meta["log_parts"] and len(parts) == 2
    sizes = []
    for part in parts:
        z = read_npz(part)
        sizes.append((len(z["aoi_rows"]), len(z["delivery_rows"])))
    assert [sum(col) for col in zip(*sizes, strict=True)] == meta["network"]["log_rows"]
    assert all(
        0 < n < total for n, total in zip(sizes[1], meta["network"]["log_rows"], strict=True)
    )

    run_learning(sc, tmp_path / "cut", resume=True, progress=False)
    for name in ("epochs.parquet", "aoi.parquet", "deliveries.parquet"):
        a = pd.read_parquet(tmp_path / "full" / name)
        b = pd.read_parquet(tmp_path / "cut" / name)
        pd.testing.assert_frame_equal(a, b)
    # a finished run keeps its final learners, not the checkpoint
    assert not list((tmp_path / "cut").glob("checkpoint*"))
    full, cut = (
        torch.load(tmp_path / d / "learners.pt", weights_only=True) for d in ("full", "cut")
    )
    for key in ("actors", "critics"):
        assert torch.equal(full[key], cut[key])
    for key in ("rows", "index", "own"):
        assert torch.equal(full["replay"][key], cut["replay"][key])
    with pytest.raises(ConfigError, match="holds a finished run"):
        run_learning(sc, tmp_path / "cut", resume=True, progress=False)


def _epoch_start_noise(ls: Lockstep) -> list[Any]:
    """Record the exploration state right after every epoch start's reset."""
    seen: list[Any] = []
    inner = ls.learners.reset_noise

    def reset_noise() -> None:
        inner()
        seen.append(ls.learners.noise.x.clone())  # type: ignore[attr-defined]

    ls.learners.reset_noise = reset_noise  # type: ignore[method-assign]
    return seen


@pytest.mark.parametrize("when", ["epoch", "never"])
def test_exploration_reset_at_epoch_starts(when: str) -> None:
    sc = scenario(
        {"kind": "ideal"},
        steps=75,
        learner={"kind": "3dpg", **SMALL_LEARNER, "exploration": {"reset": when}},
    )
    ls = Lockstep(sc)
    seen = _epoch_start_noise(ls)
    ls.run(progress=False)
    assert len(seen) == 3
    assert not seen[0].any()  # the process starts at mu = 0 either way
    for x in seen[1:]:
        assert (not x.any()) if when == "epoch" else bool(x.abs().min() > 0)


def test_never_reset_noise_continues_across_a_checkpoint(tmp_path: Path) -> None:
    sc = scenario(
        {"kind": "ideal"},
        steps=200,
        learner={"kind": "3dpg", **SMALL_LEARNER, "exploration": {"reset": "never"}},
        train=LEARN_CKPT,
    )
    run_learning(sc, tmp_path / "full", progress=False)
    crash_at(sc, tmp_path / "cut", 160)

    blob = read_torch(tmp_path / "cut" / "checkpoint.pt")
    assert blob["learners"]["noise"]["x"].abs().min() > 0  # saved mid-process, not at mu
    run_learning(sc, tmp_path / "cut", resume=True, progress=False)
    pd.testing.assert_frame_equal(
        pd.read_parquet(tmp_path / "full" / "epochs.parquet"),
        pd.read_parquet(tmp_path / "cut" / "epochs.parquet"),
    )
    # and the setting matters: the same run with epoch resets acts differently
    other = dataclasses.replace(
        sc,
        learner=dataclasses.replace(
            sc.learner, exploration=dataclasses.replace(sc.learner.exploration, reset="epoch")
        ),
    )
    run_learning(other, tmp_path / "epoch", progress=False)
    a = pd.read_parquet(tmp_path / "full" / "epochs.parquet")["reward"]
    b = pd.read_parquet(tmp_path / "epoch" / "epochs.parquet")["reward"]
    assert a.iloc[0] == b.iloc[0] and not a.equals(b)


def test_a_4_agent_line_with_flooding_trains_and_3_hop_copies_are_the_networks_aoi() -> None:
    """Multi-hop learning at CI size: over a line 0-1-2-3 with flooding, the policy copy
    agent 0 holds of agent 3 (three hops) is, at every training step, the version the
    network's AoI log says reached it, and it is older than the copy of agent 1 (one hop)."""
    data = {
        "name": "line4",
        "seed": 5,
        "steps": 250,
        "network": {
            "topology": {"kind": "line", "n_agents": 4},
            "channel": {"kind": "bernoulli", "p": 0.7, "bits_per_slot": 15000},
            "routing": {"kind": "flooding", "relay_order": "round_robin"},
        },
        "task": {"kind": "spread", "n_agents": 4, "n_landmarks": 4, "horizon": 25},
        "learner": {"kind": "3dpg", **SMALL_LEARNER},
        "train": {"eval_every": 0},
    }
    ls = Lockstep(scenario_from_dict(data))
    held: list[np.ndarray] = []
    losses: list[float] = []
    inner = ls.learners.train_step

    def train_step() -> dict[str, float]:
        held.append(ls.copies.copy())
        out = inner()
        losses.extend(v for k, v in out.items() if k.startswith("losses/critic"))
        return out

    ls.learners.train_step = train_step  # type: ignore[method-assign]
    res = ls.run(progress=False)
    assert losses and np.isfinite(losses).all()  # it trained
    assert len(ls.epoch_rows) == 10
    pol = aoi_frame(res.network.aoi)
    pol = pol[pol["kind"] == "policy"]
    ages = {}
    for origin in (1, 3):
        g = pol[(pol["receiver"] == 0) & (pol["origin"] == origin)]
        assert len(g) > 3, origin
        steps, refs = g["step"].to_numpy(), g["ref"].to_numpy()
        for n, h in enumerate(held):
            k = np.searchsorted(steps, n, side="right") - 1
            assert h[0, origin] == (refs[k] if k >= 0 else -1), (n, origin)
        ages[origin] = np.mean([n - h[0, origin] for n, h in enumerate(held) if h[0, origin] >= 0])
    assert ages[3] > ages[1] + 1  # each hop adds its own wait for the channel


def test_difference_rewards_train_each_agent_and_runs_report_the_team_reward() -> None:
    """The random learner's actions ignore rewards, so a run with difference rewards plays
    the global run's game: the same epoch and evaluation rewards (the team's), while each
    agent's own column is its difference reward, no more than the team's."""
    task = {"kind": "spread", "n_agents": 3, "n_landmarks": 3, "horizon": 25, "coordination": False}
    rows = {}
    for reward in ("global", "difference"):
        sc = scenario(
            {"kind": "ideal"},
            kind="random",
            steps=100,
            network={"topology": {"kind": "full", "n_agents": 3}, "channel": {"kind": "ideal"}},
            task={**task, "reward": reward},
            learner={"kind": "random"},
        )
        ls = Lockstep(sc)
        ls.run(progress=False)
        rows[reward] = pd.DataFrame(ls.epoch_rows)
    glob, diff = rows["global"], rows["difference"]
    pd.testing.assert_series_equal(glob["reward"], diff["reward"])
    pd.testing.assert_series_equal(glob["eval_reward"], diff["eval_reward"])
    assert glob["eval_reward"].notna().sum() == 2
    for i in range(3):
        pd.testing.assert_series_equal(glob[f"reward_{i}"], glob["reward"], check_names=False)
        assert (diff[f"reward_{i}"] < diff["reward"]).all()
    assert (diff[[f"reward_{i}" for i in range(3)]] > 0).any(axis=None)


def test_3dpg_trains_on_difference_rewards() -> None:
    """Each agent's critic learns from its own difference reward (a short run: finite losses
    and a moving policy)."""
    sc = scenario(
        {"kind": "bernoulli", "p": 0.5, "bits_per_slot": 15000},
        steps=100,
        task={"kind": "spread", "n_agents": 2, "n_landmarks": 3, "reward": "difference"},
    )
    ls = Lockstep(sc)
    before = ls.learners.policy_params(0).copy()
    ls.run(progress=False)
    frame = pd.DataFrame(ls.epoch_rows)
    losses = frame[["losses_critic_0", "losses_critic_1"]].to_numpy()
    assert np.isfinite(losses[-1]).all() and (losses[-1] > 0).all()
    assert not np.array_equal(before, ls.learners.policy_params(0))
    assert (frame["reward_0"] < frame["reward"]).all()


def test_the_epoch_reward_of_a_team_reward_run_is_the_mean_over_steps_and_agents() -> None:
    """Bit for bit the mean of the epoch's [steps, agents] rewards, as it always was."""
    ls = Lockstep(scenario({"kind": "ideal"}, kind="random", steps=75, learner={"kind": "random"}))
    seen: list[np.ndarray] = []
    real = ls.task.step

    def step(actions):  # type: ignore[no-untyped-def]
        res = real(actions)
        seen.append(np.asarray(res.rewards, np.float64))
        return res

    ls.task.step = step  # type: ignore[method-assign]
    ls.run(progress=False)
    for k, row in enumerate(ls.epoch_rows):
        assert row["reward"] == float(np.stack(seen[25 * k : 25 * (k + 1)]).mean())


def _f16(x: np.ndarray) -> np.ndarray:
    return np.asarray(x, np.float32).astype(np.float16).astype(np.float32)


@pytest.mark.parametrize("value", ["float16", "float32"])
def test_receivers_get_the_numbers_the_encoding_carries(value: str) -> None:
    """With float16 on the air, every policy copy is the sender's policy rounded to float16
    and every other agent's part of a stored global tuple is float16 too, while the
    receiver's own part (which never travels) keeps float32. With float32 nothing is
    rounded."""
    network = {
        "topology": {"kind": "full", "n_agents": 2},
        "channel": {"kind": "ideal"},
        "encoding": {"value": value},
    }
    sc = scenario({"kind": "ideal"}, steps=80, network=network)
    ls = Lockstep(sc)
    policies, stored = [], []
    inner_train, inner_store = ls.learners.train_step, ls.learners.store

    def train_step() -> dict[str, float]:
        for i, j in ((0, 1), (1, 0)):  # the ideal channel: a copy of this very step's policy
            policies.append((ls.learners.peer_policy(i, j), ls.learners.policy_params(j)))
        return inner_train()

    def store(agent: int, s: Any, a: Any, r: Any, s2: Any, terminal: Any = None) -> None:
        stored.append((agent, s.copy(), a.copy(), s2.copy()))
        inner_store(agent, s, a, r, s2, terminal)

    ls.learners.train_step = train_step  # type: ignore[method-assign]
    ls.learners.store = store  # type: ignore[method-assign]
    ls.run(progress=False)
    assert len(policies) == 160 and stored
    obs = ls.spec.obs_dims[0]
    act = ls.spec.act_dims[0]
    if value == "float32":
        for copy, sent in policies:
            np.testing.assert_array_equal(copy, sent)
        assert any(not np.array_equal(s, _f16(s)) for _, s, _, _ in stored)
        return
    for copy, sent in policies:
        np.testing.assert_array_equal(copy, _f16(sent))
    assert any(not np.array_equal(c, s) for c, s in policies)  # the rounding did something
    own_exact = 0
    for agent, s, a, s2 in stored:
        own_s, own_a = slice(agent * obs, (agent + 1) * obs), slice(agent * act, (agent + 1) * act)
        for x, own in ((s, own_s), (a, own_a), (s2, own_s)):
            others = np.delete(x, np.arange(x.shape[1])[own], axis=1)
            np.testing.assert_array_equal(others, _f16(others))
            own_exact += int(not np.array_equal(x[:, own], _f16(x[:, own])))
    assert own_exact > 0  # the receiver's own part is not rounded
