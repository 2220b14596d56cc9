"""Independent DDPG learners: each critic sees only its agent's local state and action.

The baseline without any cooperation: no use of the other agents' policies or actions
(policy copies are still stored if set, so the network side can run unchanged).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from .actor_critic import ActorCriticLearners
from .config import ActorCriticConfig

__all__ = ["Ddpg", "DdpgConfig"]


@dataclass(frozen=True)
class DdpgConfig(ActorCriticConfig):
    """Independent DDPG; ``critic_state_columns`` does not apply (the critic is local)."""

    KIND: ClassVar[str] = "ddpg"

    def _check(self) -> None:
        super()._check()
        if self.critic_state_columns is not None:
            raise ValueError(
                "critic_state_columns: not used by ddpg (its critic sees the local state)"
            )


class Ddpg(ActorCriticLearners):
    """Independent DDPG learners of all agents of a run."""

    CONFIG = DdpgConfig
    GLOBAL_CRITIC = False
