"""Scripted policies: the baselines every learned number is read against.

Policies that do not learn, chosen because the spread task rewards them well or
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
- ``closest_claim``: agent i heads for the nearest of the landmarks it is the closest
  agent to; when it is the closest to none, for the landmark where it is least behind the
  closest other agent (own distance minus theirs). A local, one-step rule: who is closest
  to what now, without the rest of the assignment.
- ``greedy_match``: every agent works out one matching of agents to landmarks, the
  closest free (agent, landmark) pair first, repeated, and heads for its own match
  (agents left over, when there are more agents than landmarks, for their nearest). It
  reads the landmarks' and the other agents' offsets (``others_offset``: the spread
  task's "others" component, p_j - p_i in agent order) and recomputes the matching every
  step. All agents see the same relative geometry, so they agree on the matching up to
  float rounding of exact ties.

The two matching policies read every other agent's position from their own local state,
which the spread task gives with its "others" component: what choosing the split by the
state is worth to agents that see everyone (``greedy_match`` is one of the report's
baselines, ``cosim/evaluation.py``), not a rule for agents that see only their neighbours.
None uses randomness or exploration noise. Like the random baseline they keep the replay
bookkeeping (so data-age analytics work) and exchange empty policies.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from channels.fields import FieldError

from .config import LANDMARK_POLICIES, MATCHING_POLICIES, ScriptedConfig
from .random_learner import FixedPolicyLearners

__all__ = [
    "LANDMARK_POLICIES",
    "MATCHING_POLICIES",
    "ScriptedConfig",
    "ScriptedLearners",
    "closest_claim",
    "greedy_matching",
    "greedy_matchings",
    "move_onto",
    "nearest",
]


def nearest(rel: np.ndarray) -> np.ndarray:
    """The row of ``rel`` (landmarks relative to an agent, [L, 2]) closest to the agent."""
    return rel[int(np.argmin(np.einsum("ij,ij->i", rel, rel)))]


def move_onto(target: np.ndarray, gain: float) -> np.ndarray:
    """The 2 action numbers toward a relative ``target``: ``clip(gain * target, -1, 1)``,
    which lands on it when ``gain`` is 1 / max_displacement and it is within reach."""
    return np.clip(gain * np.asarray(target, dtype=np.float64), -1.0, 1.0).astype(np.float32)


def greedy_matching(dist: np.ndarray) -> np.ndarray:
    """The landmark of every agent (``dist``: agent-to-landmark distances [D, L]) in the
    greedy matching: the closest pair of a free agent and a free landmark first, until
    agents or landmarks run out; agents left over take their nearest landmark. Ties go
    to the lower (agent, landmark) index (``argmin``'s first, in row-major order)."""
    return greedy_matchings(dist[None])[0]


def greedy_matchings(dist: np.ndarray) -> np.ndarray:
    """:func:`greedy_matching` of every matrix of a stack [B, D, L] at once: [B, D]."""
    b, d, n_lm = dist.shape
    out = np.full((b, d), -1, dtype=np.intp)
    left = np.array(dist, dtype=np.float64)
    rows = np.arange(b)
    for _ in range(min(d, n_lm)):
        i, k = np.divmod(left.reshape(b, -1).argmin(axis=1), n_lm)
        out[rows, i] = k
        left[rows, i, :] = np.inf
        left[rows, :, k] = np.inf
    rest = out < 0
    out[rest] = dist[rest].argmin(axis=-1)
    return out


def closest_claim(dist: np.ndarray, agent: int) -> int:
    """The landmark ``agent`` heads for under ``closest_claim`` (``dist`` [D, L]): its
    nearest among those it is the closest agent to, else the one where its distance minus
    the closest other agent's is least."""
    mine = np.flatnonzero(dist.argmin(axis=0) == agent)
    if mine.size:
        return int(mine[np.argmin(dist[agent, mine])])
    others = np.delete(dist, agent, axis=0).min(axis=0)
    return int(np.argmin(dist[agent] - others))


def _positions_seen_by(state: np.ndarray, agent: int, n_agents: int, offset: int) -> np.ndarray:
    """Every agent's position relative to ``agent`` [D, 2], from its "others" offsets."""
    others = state[offset : offset + 2 * (n_agents - 1)].reshape(-1, 2)
    return np.concatenate([others[:agent], np.zeros((1, 2)), others[agent:]])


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
        if cfg.policy in MATCHING_POLICIES:
            need = cfg.others_offset + 2 * (self.n_agents - 1)
            if self.n_agents < 2:
                raise FieldError("policy", f"{cfg.policy} needs at least 2 agents")
            if min(self.obs_dims) < need:
                raise FieldError(
                    "others_offset",
                    f"{self.n_agents - 1} other agents from column {cfg.others_offset} need "
                    f"{need} state numbers, an agent has {min(self.obs_dims)}",
                )
        self._constant = np.asarray(cfg.action, dtype=np.float32)

    def act(self, local_states: Sequence[np.ndarray], explore: bool) -> list[np.ndarray]:
        """The scripted action of every agent; ``explore`` changes nothing."""
        self._check_states(local_states)
        if self.cfg.policy == "constant":
            return [self._constant[:dim].copy() for dim in self.act_dims]
        cfg, out = self.cfg, []
        lo = cfg.landmark_offset
        states = [np.asarray(s, dtype=np.float64) for s in local_states]
        rel = [s[lo : lo + 2 * cfg.n_landmarks].reshape(-1, 2) for s in states]
        targets = self._targets(states, rel)
        for target, dim in zip(targets, self.act_dims, strict=True):
            a = np.zeros(dim, dtype=np.float32)
            a[:2] = move_onto(target, cfg.gain)
            out.append(a)
        return out

    def _targets(self, states: list[np.ndarray], rel: list[np.ndarray]) -> list[np.ndarray]:
        """The landmark offset each agent heads for (``rel``: landmarks relative to it)."""
        policy, n = self.cfg.policy, self.n_agents
        if policy == "own_landmark":
            return [r[i % self.cfg.n_landmarks] for i, r in enumerate(rel)]
        if policy == "nearest_landmark":
            return [nearest(r) for r in rel]
        off = self.cfg.others_offset
        pos = np.stack([_positions_seen_by(s, i, n, off) for i, s in enumerate(states)])
        lm = np.stack(rel)
        dist = np.linalg.norm(pos[:, :, None, :] - lm[:, None, :, :], axis=3)  # [viewer, D, L]
        if policy == "closest_claim":
            return [r[closest_claim(dist[i], i)] for i, r in enumerate(rel)]
        mine = greedy_matchings(dist)[np.arange(n), np.arange(n)]  # each viewer's own match
        return [r[k] for r, k in zip(rel, mine, strict=True)]
