"""Independent DDPG learners: each critic sees only its agent's local state and action.

The baseline without any cooperation: no use of the other agents' policies or actions
(policy copies are still stored if set, so the network side can run unchanged).
"""

from __future__ import annotations

from .actor_critic import ActorCriticLearners
from .config import DdpgConfig

__all__ = ["Ddpg", "DdpgConfig"]


class Ddpg(ActorCriticLearners):
    """Independent DDPG learners of all agents of a run."""

    CONFIG = DdpgConfig
    GLOBAL_CRITIC = False
