"""The ``Learners`` interface: all D agents' learners of one run behind one object.

In meaning every agent is separate (its own replay, networks, optimiser state, step count,
exploration noise); in code each of those is a tensor with a leading agent axis so that the
D agents run as one batched computation. This module holds what every kind shares: sizes,
the per-agent replays, the random streams, registration and persistence.
"""

from __future__ import annotations

import abc
import importlib
from collections.abc import Sequence
from typing import Any, ClassVar

import numpy as np
import torch

from channels.fields import register

from .config import LearnerConfig
from .replay import BatchedReplay

__all__ = ["Learners", "derive_seed"]

STATE_FORMAT = 3
"""3: the replay keeps each distinct row once (:meth:`BatchedReplay.state_dict`); states of
format 2 (the full ``data`` stack) load as they are. 2: replay rows carry the bootstrap
column; states of format 1 (rows without it) load with every stored tuple non-terminal,
which is what format 1 assumed."""


def derive_seed(seed: int, stream: int) -> int:
    """An independent 63-bit seed for random stream ``stream`` of run ``seed``."""
    state = np.random.SeedSequence([int(seed) & (2**63 - 1), stream]).generate_state(1, np.uint64)
    return int(state[0] >> np.uint64(1))


def _as_rows(name: str, x: Any, width: int | None) -> np.ndarray:
    arr = np.asarray(x, dtype=np.float32)
    if width is None:  # rewards: [B]
        arr = arr.reshape(-1) if arr.ndim <= 1 else arr
        if arr.ndim != 1:
            raise ValueError(f"{name}: expected shape [B], got {arr.shape}")
        return arr[:, None]
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != width:
        raise ValueError(f"{name}: expected shape [B, {width}], got {arr.shape}")
    return arr


class Learners(abc.ABC):
    """All D agents' learners of one run (see the module docstring for the layout)."""

    CONFIG: ClassVar[type[LearnerConfig]]
    _by_config: ClassVar[dict[type[LearnerConfig], type[Learners]]] = {}

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        cfg_cls = cls.__dict__.get("CONFIG")
        if cfg_cls is not None:
            register(Learners._by_config, cfg_cls, cls, "CONFIG")

    @classmethod
    def class_for(cls, cfg: LearnerConfig) -> type[Learners]:
        """The learner class that builds ``cfg`` (looked up along the config's MRO; a
        built-in kind's module is imported here, on first use)."""
        for c in type(cfg).__mro__:
            home = c.__dict__.get("IMPLEMENTED_IN")
            if c not in Learners._by_config and home:
                importlib.import_module(home)
            if c in Learners._by_config:
                return Learners._by_config[c]
        raise ValueError(
            f"kind: no learner is registered for {type(cfg).__name__} "
            "(define a Learners subclass with CONFIG set to it)"
        )

    def __init__(
        self, cfg: LearnerConfig, obs_dims: Sequence[int], act_dims: Sequence[int], seed: int
    ) -> None:
        obs, act = tuple(int(o) for o in obs_dims), tuple(int(a) for a in act_dims)
        if not obs or len(obs) != len(act):
            raise ValueError(
                f"obs_dims: need one entry per agent matching act_dims, got {obs} and {act}"
            )
        if min(obs) <= 0 or min(act) <= 0:
            raise ValueError(f"obs_dims: sizes must be positive, got {obs} and {act}")
        if cfg.device == "cuda" and not torch.cuda.is_available():
            raise ValueError("device: 'cuda' requested but torch.cuda.is_available() is False")
        self.cfg = cfg
        self.obs_dims, self.act_dims = obs, act
        self.seed = int(seed)
        self.device = torch.device(cfg.device)
        self.state_dim, self.action_dim = sum(obs), sum(act)
        self.obs_offsets = tuple(int(x) for x in np.cumsum((0, *obs[:-1])))
        self.act_offsets = tuple(int(x) for x in np.cumsum((0, *act[:-1])))
        self.max_obs, self.max_act = max(obs), max(act)
        d = len(obs)
        reward_column = self.state_dim + self.action_dim  # the one a receiver's rows own
        self.replay = BatchedReplay(
            d, cfg.replay_capacity, self.row_width, self.device, own_columns=(reward_column,)
        )
        # CPU generators whatever the device: sampling indices and noise are a few hundred
        # numbers per step, cheaper on the host, and their streams stay device-independent.
        self.gen_sample = torch.Generator().manual_seed(derive_seed(seed, 1))
        self.gen_noise = torch.Generator().manual_seed(derive_seed(seed, 2))

    # ----------------------------------------------------------------- bookkeeping
    @property
    def n_agents(self) -> int:
        """Number of agents D."""
        return len(self.obs_dims)

    def _check_agent(self, name: str, agent: int) -> int:
        if not 0 <= agent < self.n_agents:
            raise ValueError(f"{name}: agent index {agent} out of range [0, {self.n_agents})")
        return int(agent)

    # ----------------------------------------------------------------- replay
    @property
    def row_width(self) -> int:
        """Numbers per replay row: ``[s | a | r | s_next | bootstrap]``."""
        return 2 * self.state_dim + self.action_dim + 2

    @property
    def bootstrap_column(self) -> int:
        """Column of a row's bootstrap factor: 1.0, or 0.0 where the step was terminal."""
        return 2 * self.state_dim + self.action_dim + 1

    def store(self, agent: int, s: Any, a: Any, r: Any, s_next: Any, terminal: Any = None) -> None:
        """Add complete global tuples to ``agent``'s own replay.

        ``s`` / ``s_next``: [B, sum(obs_dims)], local states concatenated in agent order;
        ``a``: [B, sum(act_dims)]; ``r``: [B], agent's reward; ``terminal``: [B] bools, True
        where the step reached a terminal state (no value is bootstrapped beyond it; None:
        none did, as with a fixed horizon). A single tuple may drop the leading axis.
        Stored as float32, the terminal flag as the bootstrap factor ``1 - terminal``.
        """
        agent = self._check_agent("agent", agent)
        rows = [
            _as_rows("s", s, self.state_dim),
            _as_rows("a", a, self.action_dim),
            _as_rows("r", r, None),
            _as_rows("s_next", s_next, self.state_dim),
        ]
        n = {x.shape[0] for x in rows}
        if terminal is not None:
            flags = np.asarray(terminal, dtype=bool).reshape(-1)
            n.add(flags.shape[0])
        if len(n) != 1:
            raise ValueError(
                f"s: s, a, r, s_next (and terminal) need the same batch size, got {sorted(n)}"
            )
        boot = np.ones((rows[0].shape[0], 1), np.float32)
        if terminal is not None:
            boot[flags, 0] = 0.0
        self.replay.add(agent, np.concatenate([*rows, boot], axis=1))

    def replay_size(self, agent: int) -> int:
        """Number of tuples in ``agent``'s replay memory."""
        return self.replay.size[self._check_agent("agent", agent)]

    # ----------------------------------------------------------------- interface
    @abc.abstractmethod
    def n_policy_params(self, agent: int) -> int:
        """Length of ``agent``'s exchanged policy vector (unpadded)."""

    @abc.abstractmethod
    def act(self, local_states: Sequence[np.ndarray], explore: bool) -> list[np.ndarray]:
        """Each agent's action (float32, in [-1, 1]) for its own local state."""

    def reset_noise(self) -> None:  # noqa: B027 - optional hook, a no-op by default
        """Restart the exploration processes (call at the start of each episode/epoch)."""

    @abc.abstractmethod
    def policy_params(self, agent: int) -> np.ndarray:
        """Flat float32 copy of ``agent``'s current policy: the version sent over the network."""

    @abc.abstractmethod
    def set_peer_policy(self, receiver: int, origin: int, params: np.ndarray) -> None:
        """Replace ``receiver``'s local copy of ``origin``'s policy (a newer version arrived)."""

    def set_peer_policies(self, updates: Sequence[tuple[int, int, np.ndarray]]) -> None:
        """Several :meth:`set_peer_policy` calls at once, applied in order (learners with
        stacked parameters override this with one batched write)."""
        for receiver, origin, params in updates:
            self.set_peer_policy(receiver, origin, params)

    @abc.abstractmethod
    def peer_policy(self, receiver: int, origin: int) -> np.ndarray:
        """``receiver``'s current local copy of ``origin``'s policy (flat float32)."""

    @abc.abstractmethod
    def train_step(self) -> dict[str, float]:
        """One training iteration for every agent whose replay is large enough."""

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to resume bit-identically (loadable with weights_only=True)."""
        return {
            "format": STATE_FORMAT,
            "kind": self.CONFIG.KIND,
            "obs_dims": list(self.obs_dims),
            "act_dims": list(self.act_dims),
            "replay": self.replay.state_dict(),
            "rng": {
                "sample": self.gen_sample.get_state(),
                "noise": self.gen_noise.get_state(),
            },
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore a :meth:`state_dict` of a learner built with the same config and sizes."""
        fmt = state.get("format")
        if fmt not in (1, 2, STATE_FORMAT):
            raise ValueError(f"format: expected {STATE_FORMAT}, got {fmt!r}")
        if state.get("kind") != self.CONFIG.KIND:
            raise ValueError(f"kind: expected {self.CONFIG.KIND!r}, got {state.get('kind')!r}")
        if tuple(state["obs_dims"]) != self.obs_dims or tuple(state["act_dims"]) != self.act_dims:
            raise ValueError(
                f"obs_dims: state is for {state['obs_dims']}/{state['act_dims']}, "
                f"learner has {list(self.obs_dims)}/{list(self.act_dims)}"
            )
        replay = state["replay"]
        if fmt == 1:  # rows without the bootstrap column: every tuple non-terminal
            data, col = replay["data"], self.bootstrap_column
            ones = torch.ones(*data.shape[:2], 1, dtype=data.dtype, device=data.device)
            replay = {**replay, "data": torch.cat([data[..., :col], ones, data[..., col:]], -1)}
        self.replay.load_state_dict(replay)
        self.gen_sample.set_state(state["rng"]["sample"])
        self.gen_noise.set_state(state["rng"]["noise"])
