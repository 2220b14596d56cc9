"""The paper's simplified simple-spread task (3DPG, Section 8 and Appendix B).

Agents and landmarks are points in [-1, 1]^2. An action in [-1, 1]^2 is clipped to that box,
scaled by `max_displacement` (0.1, so displacements lie in [-0.1, 0.1]^2) and added to the
agent's position, which is then clipped to the square. There is no physics, no size and no
collision penalty (unlike MPE `simple_spread`). The reward is global (every agent gets the
same number):

    r = exp(-mean_k min_i |p_i - l_k| / s)                   (coverage)
    r = exp(-mean_k min_i |p_i - l_k| / s) * exp(-angle)     (coordination=True, the paper's)

with the distance scale s = `coverage_scale`, 1 in the paper.

Learning rewards (`reward`): "global" (the paper's) gives every agent r. "difference" gives
agent i its difference reward r - r_{-i}, where r_{-i} is the same formula with agent i left
out (its position and heading): what the team would earn were agent i absent. Agent i's
action does not move r_{-i} at the next state, so r_{-i} only takes from agent i's signal
what the others did. With `coordination: false` it is agent i's margin: zero for an agent
that covers no landmark, never negative; with the heading term an agent facing away from
the others lowers the team's reward, and its difference reward can be negative. It is a
local reward structure in the paper's sense (every agent its own r^i, Section 2). Either
way the step's score (what runs, evaluations and baselines report) is the global r.

Order of operations in `step`: clip actions to [-1, 1] -> scale to displacements -> update
headings -> move -> clip positions -> count the step -> reward on the *new* positions and
headings -> `done` if the step count reached `horizon` -> observations of the new state.

Orientation (heading) of an agent: the direction of its last *commanded* non-zero
displacement (the clipped, scaled action, before the position is clipped at the wall: the
agent "moves/watches" where it chose to go). A zero displacement keeps the previous heading.
Before an agent's first move the heading is 0 rad (+x), reset together with the agent's
position. `angle` is the angle between two headings in [0, pi]; for D > 2 agents it is the
mean over all D(D-1)/2 pairs, and for D = 1 it is 0. Because the reward is taken after the
move, with continuous actions the angle term is the angle between the actions just taken.

Epochs: `reset` draws new landmarks uniformly in the square every epoch. The paper only says
landmarks are reset; by default agents are redrawn too (as in MPE, so epochs are i.i.d. and
per-epoch rewards are comparable). With `reset_agents=False` agents keep their position and
heading across epochs (drawn once, at the first reset). With `landmark_positions` given, the
landmarks stay at those points in every epoch (stations at known places: the task is then
who covers which, not where the landmarks are) and no landmark draws are made. Draw order
from the reset rng: agents (when drawn), then landmarks. `step` uses no randomness.

Observation layout (`observation`, components concatenated in the order given):
- "landmarks": l_k - p_i for every landmark k (2 * n_landmarks numbers)
- "others": p_j - p_i for every other agent j, in agent order (2 * (n_agents - 1))
- "position": own absolute position p_i (2)
- "heading": own heading as (cos, sin) (2)
- "distances": for every landmark k, |l_k - p_i| and the distance of the closest other
  agent to it, min_{j != i} |l_k - p_j| (2 * n_landmarks; needs n_agents >= 2): what
  "landmarks" and "others" give, in the form that says at once which landmarks agent i is
  the closest to, and by how much

The default, ("landmarks",), gives 6 numbers for 3 landmarks. The authors' code uses 6 numbers
per local observation; with the paper's 64-8 GELU actor and 2 actions that is
6*64+64 + 64*8+8 + 8*2+2 = 986 policy parameters, the message size the network side (bits per
slot, fragments per policy) is built around. The paper's text ("relative positions to the
landmarks and the other agent") is ("landmarks", "others") = 8 numbers (1114 parameters).
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from channels.fields import FieldError
from cosim.tasks.base import StepResult, TaskConfig, TaskSpec, check_actions, param

__all__ = [
    "AUTHORS_LAYOUT",
    "OBS_COMPONENTS",
    "PAPER_TEXT_LAYOUT",
    "REWARD_KINDS",
    "SpreadConfig",
    "SpreadTask",
    "agent_landmark_distances",
    "coverage_distance",
    "mean_pairwise_angle",
    "spread_reward",
]

OBS_COMPONENTS = ("landmarks", "others", "position", "heading", "distances")
AUTHORS_LAYOUT = ("landmarks",)
"""6 numbers for 3 landmarks: the size of the authors' code (986-parameter actor)."""
PAPER_TEXT_LAYOUT = ("landmarks", "others")
"""8 numbers for 2 agents and 3 landmarks: what the paper's text describes."""

REWARD_KINDS = ("global", "difference")
"""What each agent learns from: the shared reward, or its difference reward."""

_MIN_MOVE = 1e-12
"""Displacements shorter than this do not change the heading."""


@dataclass(frozen=True)
class SpreadConfig(TaskConfig):
    """Config of the paper's spread task; defaults reproduce its experiments."""

    KIND = "spread"

    n_agents: int = param(2, doc="number of agents D", ge=1)
    n_landmarks: int = param(3, doc="number of landmarks to cover", ge=1)
    horizon: int = param(25, doc="steps per epoch; landmarks are redrawn after each", ge=1)
    max_displacement: float = param(
        0.1, doc="largest move per step and axis; action 1 maps to this", gt=0.0, le=2.0
    )
    coordination: bool = param(
        True, doc="multiply the reward by exp(-angle between agents' headings) (paper's)"
    )
    coverage_scale: float = param(
        1.0,
        doc="distance scale s of the coverage factor exp(-d / s); 1: the paper's; a smaller "
        "s makes reaching the landmarks pay more sharply",
        gt=0.0,
    )
    reset_agents: bool = param(
        True, doc="redraw agent positions and headings every epoch, not only landmarks"
    )
    landmark_positions: tuple[float, ...] = param(
        (),
        doc="fixed landmarks as [x0, y0, x1, y1, ...] in [-1, 1], one pair per landmark, the "
        "same every epoch; empty (the paper's): redrawn uniformly every epoch",
        ge=-1.0,
        le=1.0,
    )
    observation: tuple[str, ...] = param(
        AUTHORS_LAYOUT,
        doc="local state components, in order (see module docstring)",
        choices=OBS_COMPONENTS,
    )
    reward: str = param(
        "global",
        doc="learning rewards: global (every agent the team's reward, the paper's) or "
        "difference (agent i the team's reward minus the team's without agent i); runs "
        "are scored by the team's reward either way",
        choices=REWARD_KINDS,
    )

    def _check(self) -> None:
        if not self.observation:
            raise FieldError("observation", "needs at least one component")
        if len(set(self.observation)) != len(self.observation):
            raise FieldError("observation", f"repeated component in {self.observation}")
        if self.obs_dim() < 1:
            raise FieldError("observation", f"{self.observation} is empty for one agent")
        if "distances" in self.observation and self.n_agents < 2:
            raise FieldError("observation", "distances needs n_agents >= 2 (no other agent)")
        if self.reward == "difference" and self.n_agents < 2:
            raise FieldError("reward", "difference needs n_agents >= 2 (one agent has no team)")
        given = len(self.landmark_positions)
        if given and given != 2 * self.n_landmarks:
            raise FieldError(
                "landmark_positions",
                f"needs 2 numbers per landmark ({2 * self.n_landmarks} for n_landmarks "
                f"{self.n_landmarks}), got {given}",
            )

    def fixed_landmarks(self) -> np.ndarray | None:
        """The fixed landmark positions [L, 2], or None when they are redrawn every epoch."""
        if not self.landmark_positions:
            return None
        return np.asarray(self.landmark_positions, dtype=np.float64).reshape(-1, 2)

    def _sizes(self) -> dict[str, int]:
        return {
            "landmarks": 2 * self.n_landmarks,
            "others": 2 * (self.n_agents - 1),
            "position": 2,
            "heading": 2,
            "distances": 2 * self.n_landmarks,
        }

    def obs_dim(self) -> int:
        """Length of one agent's local state."""
        sizes = self._sizes()
        return sum(sizes[c] for c in self.observation)

    def column_of(self, component: str) -> int | None:
        """First column of ``component`` in the local state (None: not observed)."""
        if component not in self.observation:
            return None
        sizes = self._sizes()
        return sum(sizes[c] for c in self.observation[: self.observation.index(component)])

    def build(self) -> SpreadTask:
        return SpreadTask(self)


def agent_landmark_distances(agents: np.ndarray, landmarks: np.ndarray) -> np.ndarray:
    """Distance of every agent to every landmark [D, L]; agents [D,2], landmarks [L,2]."""
    diff = agents[:, None, :] - landmarks[None, :, :]
    return np.sqrt(np.einsum("ijk,ijk->ij", diff, diff))


def coverage_distance(agents: np.ndarray, landmarks: np.ndarray) -> float:
    """Mean over landmarks of the distance to the closest agent; agents [D,2], landmarks [L,2]."""
    dist = agent_landmark_distances(agents, landmarks)
    return float(dist.min(axis=0).sum() / len(landmarks))


def mean_pairwise_angle(headings: np.ndarray) -> float:
    """Mean over agent pairs of the angle in [0, pi] between unit headings [D,2]; 0 if D=1."""
    i, j = _pairs(len(headings))
    if len(i) == 0:
        return 0.0
    hi, hj = headings[i], headings[j]
    cross = hi[:, 0] * hj[:, 1] - hi[:, 1] * hj[:, 0]
    dot = hi[:, 0] * hj[:, 0] + hi[:, 1] * hj[:, 1]
    return float(np.abs(np.arctan2(cross, dot)).sum() / len(i))


@functools.cache
def _pairs(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Index arrays of all pairs i < j (cached: triu_indices dominates a step otherwise)."""
    i, j = np.triu_indices(n, k=1)
    i.flags.writeable = False
    j.flags.writeable = False
    return i, j


def spread_reward(
    agents: np.ndarray,
    landmarks: np.ndarray,
    headings: np.ndarray,
    coordination: bool,
    scale: float = 1.0,
) -> float:
    """The global reward of one state (see the module docstring)."""
    r = np.exp(-coverage_distance(agents, landmarks) / scale)
    if coordination:
        r *= np.exp(-mean_pairwise_angle(headings))
    return float(r)


class SpreadTask:
    """Stateful simulator of the spread task; deterministic given the reset rng."""

    def __init__(self, cfg: SpreadConfig) -> None:
        self.cfg = cfg
        d = cfg.obs_dim()
        self.spec = TaskSpec(cfg.n_agents, (d,) * cfg.n_agents, (2,) * cfg.n_agents, cfg.horizon)
        self._agents: np.ndarray | None = None
        self._landmarks = np.zeros((cfg.n_landmarks, 2))
        self._headings = np.zeros((cfg.n_agents, 2))
        self._t = 0
        self._done = True

    @property
    def agents(self) -> np.ndarray:
        """Agent positions [D, 2] (a copy)."""
        self._require_started()
        return self._agents.copy()  # type: ignore[union-attr]

    @property
    def landmarks(self) -> np.ndarray:
        """Landmark positions [L, 2] (a copy)."""
        self._require_started()
        return self._landmarks.copy()

    @property
    def headings(self) -> np.ndarray:
        """Unit heading vectors [D, 2] (a copy)."""
        self._require_started()
        return self._headings.copy()

    @property
    def t(self) -> int:
        """Steps taken in the current epoch."""
        return self._t

    def reset(self, rng: np.random.Generator) -> list[np.ndarray]:
        n, m = self.cfg.n_agents, self.cfg.n_landmarks
        if self._agents is None or self.cfg.reset_agents:
            self._agents = rng.uniform(-1.0, 1.0, size=(n, 2))
            self._headings = np.tile([1.0, 0.0], (n, 1))
        fixed = self.cfg.fixed_landmarks()
        self._landmarks = rng.uniform(-1.0, 1.0, size=(m, 2)) if fixed is None else fixed
        self._t = 0
        self._done = False
        return self._observe()

    def state_dict(self) -> dict[str, list[list[float]] | None]:
        """What survives an epoch boundary (agents persist with ``reset_agents: false``)."""
        if self._agents is None:
            return {"agents": None, "headings": None}
        return {"agents": self._agents.tolist(), "headings": self._headings.tolist()}

    def load_state_dict(self, state: dict[str, list[list[float]] | None]) -> None:
        if state["agents"] is not None:
            self._agents = np.asarray(state["agents"], dtype=np.float64)
            self._headings = np.asarray(state["headings"], dtype=np.float64)

    def set_state(
        self, agents: np.ndarray, landmarks: np.ndarray, headings: np.ndarray | None = None
    ) -> list[np.ndarray]:
        """Place agents, landmarks and (angles in rad, [D]) headings by hand; keeps the step count.

        For oracle tests and scripted scenarios; positions must lie in [-1, 1]^2.
        """
        self._require_started()
        a = np.array(agents, dtype=np.float64)
        lm = np.array(landmarks, dtype=np.float64)
        if a.shape != (self.cfg.n_agents, 2) or lm.shape != (self.cfg.n_landmarks, 2):
            raise ValueError(
                f"set_state: expected agents {(self.cfg.n_agents, 2)} and "
                f"landmarks {(self.cfg.n_landmarks, 2)}, got {a.shape}, {lm.shape}"
            )
        if np.abs(a).max() > 1.0 or np.abs(lm).max() > 1.0:
            raise ValueError("set_state: positions must lie in [-1, 1]^2")
        self._agents, self._landmarks = a, lm
        if headings is not None:
            ang = np.asarray(headings, dtype=np.float64).reshape(self.cfg.n_agents)
            self._headings = np.stack([np.cos(ang), np.sin(ang)], axis=1)
        return self._observe()

    def step(self, actions: Sequence[np.ndarray]) -> StepResult:
        if self._done:
            raise RuntimeError("step: epoch is over (or never started); call reset(rng)")
        disp = np.stack(check_actions(actions, self.spec.act_dims)) * self.cfg.max_displacement
        norm = np.hypot(disp[:, 0], disp[:, 1])
        moved = norm > _MIN_MOVE
        self._headings[moved] = disp[moved] / norm[moved, None]
        self._agents = np.clip(self._agents + disp, -1.0, 1.0)
        self._t += 1
        r = spread_reward(
            self._agents,
            self._landmarks,
            self._headings,
            self.cfg.coordination,
            self.cfg.coverage_scale,
        )
        self._done = self._t >= self.cfg.horizon
        if self.cfg.reward == "global":
            rewards = np.full(self.cfg.n_agents, r, dtype=np.float64)
            return StepResult(self._observe(), rewards, self._done)
        rewards = r - self._rewards_without_each()
        return StepResult(self._observe(), rewards, self._done, score=r)

    def _rewards_without_each(self) -> np.ndarray:
        """r_{-i} for every agent i: the team's reward with agent i left out [D]."""
        assert self._agents is not None
        keep = ~np.eye(self.cfg.n_agents, dtype=bool)
        return np.array(
            [
                spread_reward(
                    self._agents[k],
                    self._landmarks,
                    self._headings[k],
                    self.cfg.coordination,
                    self.cfg.coverage_scale,
                )
                for k in keep
            ]
        )

    def close(self) -> None:
        """Nothing to release."""

    def _require_started(self) -> None:
        if self._agents is None:
            raise RuntimeError("SpreadTask: call reset(rng) first")

    def _observe(self) -> list[np.ndarray]:
        p = self._agents
        assert p is not None
        n = self.cfg.n_agents
        parts: list[np.ndarray] = []
        for comp in self.cfg.observation:
            if comp == "landmarks":
                parts.append((self._landmarks[None, :, :] - p[:, None, :]).reshape(n, -1))
            elif comp == "others":
                rel = p[None, :, :] - p[:, None, :]  # rel[i, j] = p_j - p_i
                keep = ~np.eye(n, dtype=bool)
                parts.append(rel[keep].reshape(n, -1))
            elif comp == "position":
                parts.append(p)
            elif comp == "distances":
                dist = agent_landmark_distances(p, self._landmarks)  # [D, L]
                others = np.where(np.eye(n, dtype=bool)[:, :, None], np.inf, dist[None, :, :])
                closest_other = others.min(axis=1)  # [i, k]: min over j != i of dist[j, k]
                parts.append(np.stack([dist, closest_other], axis=2).reshape(n, -1))
            else:  # "heading"
                parts.append(self._headings)
        obs = np.concatenate(parts, axis=1).astype(np.float32)
        return list(obs)
