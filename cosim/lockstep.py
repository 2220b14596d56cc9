"""The co-simulation: task, learners and network stepped in lockstep by one SimPy kernel.

Order within step n (SimPy time ``4 * slot + phase``, see ``channels.network``):

1. ACT (first slot of the step): at an epoch start the task resets; every agent acts on
   its local state with its own current policy plus exploration; the task steps; each
   agent's local tuple (s^i_n, a^i_n, s^i_{n+1}) and its own reward are kept locally and
   become available to its network node, as does its current policy (version n).
2. SEND / DELIVER (every slot of the step): nodes with channel access send; deliveries
   reach the receivers at the end of the slot. A completed newer policy version replaces
   the receiver's local copy; completed global tuples enter the receiver's replay.
3. TRAIN (last slot of the step): every learner takes its training step n.

Everything an agent knows of the others arrives through the simulated network, so each
age the learners see is one the network produced.
"""

from __future__ import annotations

import io
import itertools
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import simpy

from channels import ACT, PHASES, TRAIN, ItemSizes
from channels.engine import build_network
from channels.intervals import Run
from cosim import checkpoints, rundir
from cosim.checkpoints import LogParts, damaged, load_log_parts, save_log_part
from cosim.configload import ConfigError, section_errors
from cosim.divergence import Diverged, RunDiverged, check_actions, check_metrics
from cosim.driver import drive
from cosim.logfiles import spool_logs
from cosim.netrun import RunResult, seeds, write_run_outputs
from cosim.outputs import atomic_write_bytes, write_parquet
from cosim.rundir import RunDir
from cosim.scenario import Scenario, dump_scenario, same_scenario
from cosim.tasks.base import team_rewards

STORE_FIELDS = ("s", "a", "s2", "r", "terminal")
"""The tuple store's arrays, as checkpoints hold them."""


class TupleStore:
    """Each agent's own recent local tuples and rewards, indexed by step (a ring).

    The network carries step numbers; the content is immutable once produced, so a
    receiver assembling global tuple m reads the origins' entries for m from here. The
    ring is longer than any tuple can stay in flight (the network drops older ones).
    """

    def __init__(self, obs_dims: tuple[int, ...], act_dims: tuple[int, ...], horizon: int) -> None:
        self.h = horizon
        # rows of the global state / joint action (agents concatenated in order), so a
        # receiver's batch is one gather per field however many agents there are
        self.s = np.zeros((horizon, sum(obs_dims)), np.float32)
        self.a = np.zeros((horizon, sum(act_dims)), np.float32)
        self.s2 = np.zeros((horizon, sum(obs_dims)), np.float32)
        self.r = np.zeros((horizon, len(obs_dims)), np.float32)
        self.terminal = np.zeros(horizon, bool)

    def put(
        self,
        step: int,
        s: list[np.ndarray],
        a: list[np.ndarray],
        s2: list[np.ndarray],
        r: np.ndarray,
        terminated: bool = False,
    ) -> None:
        k = step % self.h
        self.s[k] = np.concatenate(s)
        self.a[k] = np.concatenate(a)
        self.s2[k] = np.concatenate(s2)
        self.r[k] = r
        self.terminal[k] = terminated

    def state_dict(self) -> dict[str, np.ndarray]:
        """The rings, one array per field (copies)."""
        return {name: getattr(self, name).copy() for name in STORE_FIELDS}

    def load_state_dict(self, state: dict[str, np.ndarray], steps_done: int) -> None:
        """Restore :meth:`state_dict` of a run ``steps_done`` steps in. A field an earlier
        version did not keep (the terminal flags) stays all False; a ring an earlier
        version sized differently gives its newest steps that fit both."""
        for name in STORE_FIELDS:
            if name in state:
                _restore_ring(getattr(self, name), np.asarray(state[name]), steps_done)

    def global_batch(self, receiver: int, runs: list[Run]) -> tuple[np.ndarray, ...]:
        """The global tuples of ``runs`` as ``receiver`` stores them: s, a, its reward, s',
        and whether each step was terminal."""
        steps = np.concatenate([np.arange(a, b) for a, b in runs]) % self.h
        return (
            self.s[steps],
            self.a[steps],
            self.r[steps, receiver].copy(),
            self.s2[steps],
            self.terminal[steps],
        )


class WireValues:
    """The numbers as the encoding carries them (``network.encoding.value``): a receiver
    gets what was sent, so with float16 every policy copy and every other agent's part of
    a global tuple is rounded to float16 (a receiver's own part never travels). With
    float32 nothing changes, as the learners compute in float32."""

    def __init__(self, value: str, obs_dims: tuple[int, ...], act_dims: tuple[int, ...]):
        self.dtype = np.float16 if value == "float16" else None
        self._s_cols = _agent_columns(obs_dims)
        self._a_cols = _agent_columns(act_dims)

    def values(self, x: np.ndarray) -> np.ndarray:
        """``x`` after a trip through the encoding (float32 again)."""
        if self.dtype is None:
            return x
        return x.astype(self.dtype).astype(np.float32)

    def received(
        self, receiver: int, s: np.ndarray, a: np.ndarray, s2: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Global tuples as ``receiver`` holds them: the other agents' columns rounded."""
        if self.dtype is None:
            return s, a, s2
        sc, ac = self._s_cols[receiver], self._a_cols[receiver]
        return self._others(s, sc), self._others(a, ac), self._others(s2, sc)

    def _others(self, x: np.ndarray, own: slice) -> np.ndarray:
        out = self.values(x)
        out[:, own] = x[:, own]
        return out


def _agent_columns(dims: tuple[int, ...]) -> list[slice]:
    """Each agent's columns in rows of its concatenated parts."""
    edges = [0, *np.cumsum(dims).tolist()]
    return [slice(a, b) for a, b in itertools.pairwise(edges)]


@dataclass
class EpochStats:
    """Accumulates one epoch's rewards and training metrics."""

    rewards: list[np.ndarray] = field(default_factory=list)
    team: list[np.ndarray] = field(default_factory=list)
    metrics: dict[str, list[float]] = field(default_factory=dict)

    def add_metrics(self, m: dict[str, float]) -> None:
        for k, v in m.items():
            self.metrics.setdefault(k, []).append(float(v))


class Lockstep:
    """One learning run: build everything from a scenario, then ``run()``."""

    def __init__(self, sc: Scenario, *, start_step: int = 0) -> None:
        import torch

        from cosim.tasks import build_task
        from learners import build_learners
        from learners.heap import HEAP_ENV, keep_freed_memory

        torch.set_num_threads(sc.train.threads)
        try:
            keep_freed_memory()
        except ValueError as exc:
            raise ConfigError(HEAP_ENV, str(exc).split(": ", 1)[1]) from None
        self.sc = sc
        ss = seeds(sc.seed)
        with section_errors("task"):
            self.task = build_task(sc.task)
            self.eval_task = build_task(sc.task)
        spec = self.task.spec
        if spec.n_agents != sc.n_agents:
            raise ConfigError(
                "network.topology.n_agents",
                f"is {sc.n_agents} but the task has {spec.n_agents} agents",
            )
        self.spec = spec
        self.task_rng = np.random.default_rng(ss["task"])
        self.eval_rng = np.random.default_rng(ss["extra"])
        learner_seed = int(ss["learner"].generate_state(1)[0])
        with section_errors("learner"):
            self.learners = build_learners(sc.learner, spec.obs_dims, spec.act_dims, learner_seed)
        enc = sc.network.encoding
        budget = sc.network.channel.budget_bits
        sizes = [
            ItemSizes(
                self.learners.n_policy_params(i),
                2 * spec.obs_dims[i] + spec.act_dims[i],
                enc,
                budget,
            )
            for i in range(spec.n_agents)
        ]
        self.env = simpy.Environment(initial_time=PHASES * start_step * sc.network.slots_per_step)
        replay_cap = int(getattr(sc.learner, "replay_capacity", sc.aoi.replay_window))
        # learning runs use the SimPy engine: it stops at step ends and hands over
        # completed policies and tuples through these hooks
        with section_errors("network", all_values=True):
            self.net = build_network(
                sc.network,
                sizes,
                rng=np.random.default_rng(ss["network"]),
                engine="simpy",
                env=self.env,
                replay_capacity=replay_cap,
                end_slot=sc.slots,
                on_policy=self._on_policy,
                on_tuples=self._on_tuples,
                policy_payload=self._policy_on_air,
            )
        self.store = TupleStore(spec.obs_dims, spec.act_dims, store_rows(sc))
        self.wire = WireValues(enc.value, spec.obs_dims, spec.act_dims)
        #: version of origin j held by receiver i (-1: the random initial copy)
        self.copies = np.full((spec.n_agents, spec.n_agents), -1, dtype=np.int64)
        self.epoch_rows: list[dict[str, Any]] = []
        self.steps_done = start_step
        self.train_time = 0.0
        self.checkpoint_path: Path | None = None
        #: where a stop request (SIGTERM/SIGINT) writes its checkpoint; None: it cannot
        self.stop_path: Path | None = None
        self.log_parts = LogParts([])  # the log rows the checkpoints have written so far
        self.resumed_from = start_step
        self._arrived: list[tuple[int, int, Any]] = []  # policy versions not yet handed over
        # the epoch in progress (a checkpoint is taken between epochs: none when resumed)
        self._states: list[np.ndarray] | None = None
        self._stats = EpochStats()
        self._t_step = 0
        self._epoch_ended = False

    # ------------------------------------------------------------------ network hooks
    def _on_policy(self, receiver: int, origin: int, version: int, payload: Any, step: int) -> None:
        # copies are read only by the training step: collect a step's arrivals, write once
        self._arrived.append((receiver, origin, payload))
        self.copies[receiver, origin] = version

    def _apply_arrivals(self) -> None:
        if self._arrived:
            self.learners.set_peer_policies(self._arrived)
            self._arrived = []

    def _on_tuples(self, receiver: int, runs: list[Run], step: int) -> None:
        self.learners.store(receiver, *self._batch(receiver, runs))

    def _policy_on_air(self, agent: int) -> np.ndarray:
        return self.wire.values(self.learners.policy_params(agent))

    def _batch(
        self, receiver: int, runs: list[Run]
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        s, a, r, s2, terminal = self.store.global_batch(receiver, runs)
        s, a, s2 = self.wire.received(receiver, s, a, s2)
        return s, a, r, s2, terminal

    # ------------------------------------------------------------------ the loop
    def step(self) -> None:
        """Step ``steps_done``: act at its first slot, run its slots, train at its last.

        SimPy runs the network's events up to each phase (its accesses fall on SEND phases
        only, so nothing of the network happens at ACT or TRAIN); a learning run may
        checkpoint or stop where an epoch ends (``at_boundary``), as all of its epoch's
        state is then in the learners, the replay and the tuple store.
        """
        k, n = self.sc.network.slots_per_step, self.steps_done
        _run_through(self.env, PHASES * n * k + ACT)
        if self._states is None:
            self._states = self.task.reset(self.task_rng)
            self.learners.reset_noise()
            self._t_step = 0
        states = self._states
        actions = self.learners.act(states, explore=True)
        check_actions(n, actions)
        res = self.task.step(actions)
        self.store.put(
            n,
            states,
            actions,
            res.next_states,
            np.asarray(res.rewards, np.float32),
            bool(getattr(res, "terminated", False)),
        )
        self._stats.rewards.append(np.asarray(res.rewards, np.float64))
        self._stats.team.append(team_rewards(res))
        self._states = res.next_states
        self._t_step += 1
        done = bool(res.done) or self._t_step >= self.spec.horizon
        _run_through(self.env, PHASES * ((n + 1) * k - 1) + TRAIN)
        self.net.flush((n + 1) * k)
        self.net.compact_logs()
        self._apply_arrivals()
        t0 = time.perf_counter()
        metrics = self.learners.train_step()
        check_metrics(n, metrics)
        self._stats.add_metrics(metrics)
        self.train_time += time.perf_counter() - t0
        self.steps_done = n + 1
        self._epoch_ended = done
        if done:
            self._end_epoch(self._stats)
            self._stats = EpochStats()
            self._states = None

    # the run as cosim.driver.drive sees it: one step per stretch
    def stops(self, steps: int) -> range:
        return range(self.steps_done + 1, steps + 1)

    def advance(self, step: int) -> None:
        assert step == self.steps_done + 1, (step, self.steps_done)
        self.step()

    def at_boundary(self) -> bool:
        return self._epoch_ended

    def checkpoint_due(self, step: int, steps: int) -> bool:
        every = self.sc.train.checkpoint_every
        return bool(every) and len(self.epoch_rows) % every == 0

    def save_checkpoint(self, path: Path) -> None:
        save_checkpoint(self, path)

    def bar_text(self) -> str:
        return self._bar_text()

    def finish(self) -> None:
        """A last, partial epoch ends with the run; what is in the air is resolved."""
        if self._stats.rewards:
            self._end_epoch(self._stats)
            self._stats = EpochStats()
        _run_through(self.env, PHASES * self.sc.slots - 1)
        self.net.flush(self.sc.slots)
        self._apply_arrivals()

    def _bar_text(self) -> str:
        if not self.epoch_rows:
            return ""
        last = self.epoch_rows[-1]
        return f"epoch {last['epoch']} reward {last['reward']:.3f}"

    def _end_epoch(self, stats: EpochStats) -> None:
        rewards = np.stack(stats.rewards)  # [T, D]
        epoch = len(self.epoch_rows)
        row: dict[str, Any] = {
            "epoch": epoch,
            "seed": self.sc.seed,
            "step": self.steps_done,
            "reward": float(np.stack(stats.team).mean()),
        }
        for i in range(rewards.shape[1]):
            row[f"reward_{i}"] = float(rewards[:, i].mean())
        for key, vals in sorted(stats.metrics.items()):
            row[key.replace("/", "_")] = float(np.mean(vals)) if vals else float("nan")
        every = self.sc.train.eval_every
        row["eval_reward"] = self.evaluate() if every and (epoch + 1) % every == 0 else float("nan")
        self.epoch_rows.append(row)

    def evaluate(self) -> float:
        """Mean per-step reward of noise-free episodes on a separate task instance."""
        from cosim.evaluation import episode_rewards

        totals = episode_rewards(
            self.eval_task, self.learners, self.sc.train.eval_episodes, self.eval_rng
        )
        return float(np.mean(totals))

    def run(self, progress: bool | None = None) -> RunResult:
        """Run to the end (through :func:`cosim.driver.drive`), checkpointing into
        ``checkpoint_path`` every ``train.checkpoint_every`` epochs."""
        wall = drive(
            self,
            self.sc.steps,
            self.sc.name,
            progress=progress,
            checkpoint=self.checkpoint_path,
            stop_path=self.stop_path,
        )
        return RunResult(self.net, self.sc.steps, wall, {})

    def epochs_frame(self) -> pd.DataFrame:
        return pd.DataFrame(self.epoch_rows)


def _run_through(env: simpy.Environment, t: int) -> None:
    """Process every event of ``env`` up to and including time ``t`` (``env.run(until=t)``
    would leave the events at ``t``, and refuses a ``t`` that is now)."""
    while env.peek() <= t:
        env.step()


def store_rows(sc: Scenario) -> int:
    """Rows of the tuple store (see ``channels.network.tuple_store_rows``)."""
    from channels.network import tuple_store_rows

    return tuple_store_rows(sc.network, sc.slots)


CHECKPOINT = rundir.LEARNING_CHECKPOINT


def save_checkpoint(ls: Lockstep, path: Path) -> None:
    """Everything to continue bit-identically, written atomically; reads back with
    ``checkpoints.read_torch``, weights only)."""
    import json

    import torch

    path.parent.mkdir(parents=True, exist_ok=True)
    net_state, arrays = save_log_part(ls.net, path, ls.log_parts)
    task_state = ls.task.state_dict() if hasattr(ls.task, "state_dict") else None
    meta = {
        "config": dump_scenario(ls.sc),
        "steps_done": ls.steps_done,
        "train_time": ls.train_time,
        "epoch_rows": ls.epoch_rows,
        "task_rng": ls.task_rng.bit_generator.state,
        "eval_rng": ls.eval_rng.bit_generator.state,
        "task": task_state,
        "network": net_state,
        "log_parts": ls.log_parts.files,
    }
    tensors = {f"net/{k}": torch.from_numpy(np.ascontiguousarray(v)) for k, v in arrays.items()}
    for name, ring in ls.store.state_dict().items():
        tensors[f"store/{name}"] = torch.from_numpy(ring)
    tensors["copies"] = torch.from_numpy(ls.copies.copy())
    blob = {"meta": json.dumps(meta), "tensors": tensors, "learners": ls.learners.state_dict()}
    checkpoints.write(path, checkpoints.torch_bytes(blob))


def load_checkpoint(sc: Scenario, path: Path) -> Lockstep:
    """Rebuild a run from ``path``, or from its previous generation when the newest is
    damaged; the scenario must be the one that wrote it."""
    return checkpoints.load_newest(path, lambda p: _load_generation(sc, p))


def _load_generation(sc: Scenario, path: Path) -> Lockstep:
    import json

    blob = checkpoints.read_torch(path)
    try:
        meta = json.loads(blob["meta"])
    except Exception as exc:  # not a checkpoint of ours
        raise damaged(path, exc) from None
    if not same_scenario(meta["config"], sc):
        raise ConfigError("--resume", f"the scenario differs from the one checkpointed in {path}")
    ls = Lockstep(sc, start_step=meta["steps_done"])
    tensors = blob["tensors"]
    arrays = {k[4:]: v.numpy() for k, v in tensors.items() if k.startswith("net/")}
    if "log_parts" in meta:
        ls.log_parts, logs = load_log_parts(path, meta["log_parts"], meta["network"]["log_rows"])
        arrays.update(logs)
    # else a checkpoint of an earlier version, whose arrays hold the whole logs; the next
    # checkpoint then writes them all as its first part
    ls.net.load_state_dict(meta["network"], arrays)
    store: dict[str, np.ndarray] = {}
    for name in STORE_FIELDS:
        if f"store/{name}" in tensors:
            store[name] = tensors[f"store/{name}"].numpy()
        elif f"store/{name}/0" in tensors:  # an earlier version kept one array per agent
            per_agent = [tensors[f"store/{name}/{i}"].numpy() for i in range(ls.spec.n_agents)]
            store[name] = np.concatenate(per_agent, axis=1)
    ls.store.load_state_dict(store, ls.steps_done)
    ls.copies[...] = tensors["copies"].numpy()
    ls.learners.load_state_dict(blob["learners"])
    ls.task_rng.bit_generator.state = meta["task_rng"]
    ls.eval_rng.bit_generator.state = meta["eval_rng"]
    if meta["task"] is not None and hasattr(ls.task, "load_state_dict"):
        ls.task.load_state_dict(meta["task"])
    ls.epoch_rows = meta["epoch_rows"]
    ls.train_time = meta["train_time"]
    return ls


def _restore_ring(ring: np.ndarray, saved: np.ndarray, done: int) -> None:
    """Copy a checkpointed ring (row ``m % len``) into ``ring``, which an earlier version may
    have sized differently: the newest steps that fit both, each to its own row."""
    if saved.shape == ring.shape:
        ring[...] = saved
        return
    if saved.shape[1:] != ring.shape[1:]:
        raise ConfigError("--resume", "the checkpoint's tuple store does not fit this scenario")
    steps = np.arange(max(0, done + 2 - min(len(ring), len(saved))), done + 2)
    ring[steps % len(ring)] = saved[steps % len(saved)]


def run_learning(
    sc: Scenario, out: Path, *, resume: bool = False, progress: bool | None = None
) -> dict[str, Any]:
    """Train a learner scenario and write its results (see the README's Outputs)."""
    files = RunDir(out)
    ckpt = files.checkpoint(learning=True)
    if resume:
        checkpoints.check_resumable(ckpt, "train.checkpoint_every")
        ls = load_checkpoint(sc, ckpt)
    else:
        ls = Lockstep(sc)
    spool_logs(ls.net, out)
    if sc.train.checkpoint_every:
        ls.checkpoint_path = ckpt
    ls.stop_path = ckpt
    diverged: Diverged | None = None
    t0 = time.perf_counter()
    try:
        res = ls.run(progress=progress)
    except Diverged as exc:
        diverged = exc
        res = RunResult(ls.net, ls.steps_done, time.perf_counter() - t0, {})
    epochs = ls.epochs_frame()
    if diverged is None:
        final_eval = ls.evaluate() if sc.train.eval_episodes else float("nan")
    else:
        final_eval = float("nan")  # a policy with non-finite numbers has no evaluation
    res.extra = {
        "status": "finished" if diverged is None else "diverged",
        "epochs": len(epochs),
        "final_eval_reward": final_eval,
        "final_train_reward": float(epochs["reward"].iloc[-1]) if len(epochs) else None,
        "steps_per_s": res.steps / res.wall_s if res.wall_s > 0 else None,
        "train_s": round(ls.train_time, 3),
        "learner": type(sc.learner).KIND,
        "resumed_from_step": ls.resumed_from if resume else None,
    }
    if diverged is not None:
        res.extra["diverged"] = diverged.as_dict()

    def learning_outputs(files: RunDir) -> None:
        write_parquet(files.epochs, epochs)
        if diverged is None:
            save_learners(ls, files.learners)

    summary = write_run_outputs(sc, res, out, learning_outputs)
    if diverged is not None:
        raise RunDiverged(diverged, out, len(epochs))
    return summary


def save_learners(ls: Lockstep, path: Path) -> None:
    """The learners' final state (networks, targets, copies, optimisers, replay, RNGs),
    loadable into ``build_learners(cfg, obs_dims, act_dims, seed)`` with
    ``load_state_dict(torch.load(path, weights_only=True))``."""

    import torch

    buf = io.BytesIO()
    torch.save(ls.learners.state_dict(), buf)
    atomic_write_bytes(path, buf.getvalue())
