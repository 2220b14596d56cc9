"""3DPG (Redder, Ramaswamy, Karl): actor gradients through the agent's aged policy copies.

Critic target ``r^i + gamma * Q'^i(s', pi'(s'))`` where pi' is agent i's target joint actor
(its own target tower and its target copies of the others); actor gradient
``grad_{a^i} Q^i(s, pi(s; phi_aged))`` with the other agents' actions recomputed from agent
i's local copies ``phi^j_{n - tau_ij(n)}`` of their policies, reaching only the own tower.
"""

from __future__ import annotations

from .actor_critic import ActorCriticLearners
from .config import ThreeDpgConfig

__all__ = ["ThreeDpg", "ThreeDpgConfig"]


class ThreeDpg(ActorCriticLearners):
    """3DPG learners of all agents of a run."""

    CONFIG = ThreeDpgConfig
    GLOBAL_CRITIC = True
    ACTOR_OTHERS = "policies"
