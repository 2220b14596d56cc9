"""Multi-agent learners: 3DPG, MADDPG, independent DDPG, and random and scripted baselines.

All D agents of a run live in one :class:`Learners` object whose tensors carry a leading
agent axis (see :mod:`learners.base`). Build one with :func:`build_learners`; configs are
frozen dataclasses registered by kind in :attr:`LearnerConfig.registry`.

The configs (:mod:`learners.config`, standard library only) load with the package; every
other name loads its module, and torch, on first use (PEP 562), so that validating a
scenario does not pay for torch.
"""

from __future__ import annotations

import importlib
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from .config import (
    ActorCriticConfig,
    DdpgConfig,
    ExplorationConfig,
    LearnerConfig,
    MaddpgConfig,
    NetConfig,
    OptimizerConfig,
    RandomConfig,
    ScriptedConfig,
    ThreeDpgConfig,
)

if TYPE_CHECKING:
    from .actor_critic import ActorCriticLearners
    from .base import Learners
    from .ddpg import Ddpg
    from .maddpg import Maddpg
    from .random_learner import RandomLearners
    from .scripted import ScriptedLearners
    from .three_dpg import ThreeDpg

_HOME = {
    "ActorCriticLearners": "learners.actor_critic",
    "Ddpg": "learners.ddpg",
    "Learners": "learners.base",
    "Maddpg": "learners.maddpg",
    "RandomLearners": "learners.random_learner",
    "ScriptedLearners": "learners.scripted",
    "ThreeDpg": "learners.three_dpg",
}
"""Where each implementation lives (loaded on first use)."""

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


def __getattr__(name: str) -> Any:
    home = _HOME.get(name)
    if home is None:
        raise AttributeError(f"module 'learners' has no attribute {name!r}")
    value = getattr(importlib.import_module(home), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_HOME))


def build_learners(
    cfg: LearnerConfig, obs_dims: Sequence[int], act_dims: Sequence[int], seed: int
) -> Learners:
    """Build the learners of all agents of one run (agent i: obs_dims[i], act_dims[i])."""
    from .base import Learners

    return Learners.class_for(cfg)(cfg, obs_dims, act_dims, seed)
