"""Multi-agent learners: 3DPG, MADDPG, independent DDPG, and random and scripted baselines.

All D agents of a run live in one :class:`Learners` object whose tensors carry a leading
agent axis (see :mod:`learners.base`). Build one with :func:`build_learners`; configs are
frozen dataclasses registered by kind in :attr:`LearnerConfig.registry`.
"""

from __future__ import annotations

from collections.abc import Sequence

from .actor_critic import ActorCriticLearners
from .base import Learners
from .config import (
    ActorCriticConfig,
    ExplorationConfig,
    LearnerConfig,
    NetConfig,
    OptimizerConfig,
)
from .ddpg import Ddpg, DdpgConfig
from .maddpg import Maddpg, MaddpgConfig
from .random_learner import RandomConfig, RandomLearners
from .scripted import ScriptedConfig, ScriptedLearners
from .three_dpg import ThreeDpg, ThreeDpgConfig

__all__ = [
    "ActorCriticConfig",
    "ActorCriticLearners",
    "Ddpg",
    "DdpgConfig",
    "ExplorationConfig",
    "LearnerConfig",
    "Learners",
    "Maddpg",
    "MaddpgConfig",
    "NetConfig",
    "OptimizerConfig",
    "RandomConfig",
    "RandomLearners",
    "ScriptedConfig",
    "ScriptedLearners",
    "ThreeDpg",
    "ThreeDpgConfig",
    "build_learners",
]


def build_learners(
    cfg: LearnerConfig, obs_dims: Sequence[int], act_dims: Sequence[int], seed: int
) -> Learners:
    """Build the learners of all agents of one run (agent i: obs_dims[i], act_dims[i])."""
    return Learners.class_for(cfg)(cfg, obs_dims, act_dims, seed)
