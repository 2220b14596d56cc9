"""MADDPG (Lowe et al.), "old actions" form as in openai/maddpg and the authors' baseline.

Same critic and critic target as 3DPG; in the actor loss the other agents' actions are the
ones stored in the replay sample, not recomputed from their policies (the difference the
paper's Section 7 analyses).
"""

from __future__ import annotations

from .actor_critic import ActorCriticLearners
from .config import MaddpgConfig

__all__ = ["Maddpg", "MaddpgConfig"]


class Maddpg(ActorCriticLearners):
    """MADDPG learners of all agents of a run."""

    CONFIG = MaddpgConfig
    GLOBAL_CRITIC = True
    ACTOR_OTHERS = "replay"
