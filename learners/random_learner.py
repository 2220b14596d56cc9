"""Uniformly random actions: the no-learning baseline.

Keeps the same replay bookkeeping as the learning kinds (so data-age analytics work
unchanged) but never trains; its "policy" is empty (0 parameters).
:class:`FixedPolicyLearners` holds what every such non-learning kind shares (the scripted
policies of :mod:`learners.scripted` too).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from .base import Learners
from .config import RandomConfig

__all__ = ["FixedPolicyLearners", "RandomConfig", "RandomLearners"]


class FixedPolicyLearners(Learners):
    """Agents whose policy is fixed: no parameters to exchange, nothing to train."""

    def _check_states(self, local_states: Sequence[np.ndarray]) -> None:
        if len(local_states) != self.n_agents:
            raise ValueError(
                f"local_states: expected {self.n_agents} arrays, got {len(local_states)}"
            )

    def n_policy_params(self, agent: int) -> int:
        self._check_agent("agent", agent)
        return 0

    def policy_params(self, agent: int) -> np.ndarray:
        self._check_agent("agent", agent)
        return np.zeros(0, dtype=np.float32)

    def set_peer_policy(self, receiver: int, origin: int, params: np.ndarray) -> None:
        self._check_agent("receiver", receiver)
        self._check_agent("origin", origin)
        if receiver == origin:
            raise ValueError("origin: an agent's own policy is trained, not set from a peer")
        if np.asarray(params).size != 0:
            raise ValueError(f"params: expected 0 numbers, got {np.asarray(params).size}")

    def peer_policy(self, receiver: int, origin: int) -> np.ndarray:
        self._check_agent("receiver", receiver)
        self._check_agent("origin", origin)
        return np.zeros(0, dtype=np.float32)

    def train_step(self) -> dict[str, float]:
        return {}


class RandomLearners(FixedPolicyLearners):
    """Agents that act uniformly at random and do not learn."""

    CONFIG = RandomConfig

    def act(self, local_states: Sequence[np.ndarray], explore: bool) -> list[np.ndarray]:
        """Uniform actions whatever ``explore`` says (there is nothing else to do)."""
        self._check_states(local_states)
        d = self.n_agents
        u = torch.rand(d, self.max_act, generator=self.gen_noise, device=self.device)
        out = (u * 2.0 - 1.0).to("cpu").numpy()
        return [out[i, : self.act_dims[i]].copy() for i in range(d)]
