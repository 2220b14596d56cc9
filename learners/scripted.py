"""Scripted policies: the baselines every learned number is read against.

Two policies that do not learn, chosen because the spread task rewards them well or
plainly (see ``cosim/tasks/spread.py``):

- ``constant``: every agent repeats one action vector (agent i takes the first
  ``act_dims[i]`` numbers of ``action``). The default (0.001, 0) barely moves and keeps
  every heading at +x: on the coordination variant the angle factor is then 1, which a
  "do-nothing convention" scores well above what the learners reach today.
- ``nearest_landmark``: every agent heads for the landmark nearest to it, reading the
  landmarks' relative positions from its local state (``n_landmarks`` (x, y) pairs from
  column ``landmark_offset`` on; the spread task's default layout puts them first), with
  ``action = clip(gain * (l - p), -1, 1)``; ``gain = 1 / max_displacement`` (10 for the
  paper's task) stops exactly on a landmark within reach. A greedy rule that ignores
  the other agents.
- ``own_landmark``: agent i heads for landmark i (mod ``n_landmarks``), with the same
  action rule: a fixed assignment agreed in advance, the convention that removes the greedy
  rule's collisions without any exchange. Where there are as many landmarks as agents it
  is what a learned assignment can be read against (an assignment by distance scores more).

Neither uses randomness or exploration noise. Like the random baseline they keep the
replay bookkeeping (so data-age analytics work) and exchange empty policies.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from channels.fields import FieldError

from .config import LANDMARK_POLICIES, ScriptedConfig
from .random_learner import FixedPolicyLearners

__all__ = ["LANDMARK_POLICIES", "ScriptedConfig", "ScriptedLearners", "move_onto", "nearest"]


def nearest(rel: np.ndarray) -> np.ndarray:
    """The row of ``rel`` (landmarks relative to an agent, [L, 2]) closest to the agent."""
    return rel[int(np.argmin(np.einsum("ij,ij->i", rel, rel)))]


def move_onto(target: np.ndarray, gain: float) -> np.ndarray:
    """The 2 action numbers toward a relative ``target``: ``clip(gain * target, -1, 1)``,
    which lands on it when ``gain`` is 1 / max_displacement and it is within reach."""
    return np.clip(gain * np.asarray(target, dtype=np.float64), -1.0, 1.0).astype(np.float32)


class ScriptedLearners(FixedPolicyLearners):
    """Agents that follow :class:`ScriptedConfig`'s policy and do not learn."""

    CONFIG = ScriptedConfig

    def __init__(
        self, cfg: ScriptedConfig, obs_dims: Sequence[int], act_dims: Sequence[int], seed: int
    ) -> None:
        super().__init__(cfg, obs_dims, act_dims, seed)
        self.cfg: ScriptedConfig = cfg
        if cfg.policy == "constant" and len(cfg.action) < self.max_act:
            raise FieldError(
                "action", f"has {len(cfg.action)} numbers but an agent acts in {self.max_act}"
            )
        if cfg.policy in LANDMARK_POLICIES:
            need = cfg.landmark_offset + 2 * cfg.n_landmarks
            if min(self.obs_dims) < need:
                raise FieldError(
                    "n_landmarks",
                    f"{cfg.n_landmarks} landmarks from column "
                    f"{cfg.landmark_offset} need {need} state numbers, an agent has "
                    f"{min(self.obs_dims)}",
                )
            if min(self.act_dims) < 2:
                raise FieldError("policy", f"{cfg.policy} needs 2 action numbers per agent")
        self._constant = np.asarray(cfg.action, dtype=np.float32)

    def act(self, local_states: Sequence[np.ndarray], explore: bool) -> list[np.ndarray]:
        """The scripted action of every agent; ``explore`` changes nothing."""
        self._check_states(local_states)
        if self.cfg.policy == "constant":
            return [self._constant[:dim].copy() for dim in self.act_dims]
        cfg, out = self.cfg, []
        lo = cfg.landmark_offset
        for i, (s, dim) in enumerate(zip(local_states, self.act_dims, strict=True)):
            rel = np.asarray(s, dtype=np.float64)[lo : lo + 2 * cfg.n_landmarks].reshape(-1, 2)
            target = rel[i % cfg.n_landmarks] if cfg.policy == "own_landmark" else nearest(rel)
            a = np.zeros(dim, dtype=np.float32)
            a[:2] = move_onto(target, cfg.gain)
            out.append(a)
        return out
