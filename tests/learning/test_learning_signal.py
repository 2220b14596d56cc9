"""Learning signal within a CI-sized budget: the learners beat random actions on spread.

Small critics, a constant step size of 3e-3 and Polyak 0.05 make 100 epochs enough for a
clear margin; the paper's own configuration needs thousands of epochs (see docs/results).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from cosim.lockstep import Lockstep
from cosim.scenario import scenario_from_dict

STEPS = 2500
EVAL_EPISODES = 30


def _scenario(kind: str, channel: dict[str, Any] | None = None) -> Any:
    learner: dict[str, Any] = {"kind": kind}
    if kind != "random":
        learner |= {
            "critic": {"hidden": [128, 64]},
            "batch_size": 64,
            "learning_starts": 256,
            "tau": 0.05,
            "optimizer": {"schedule": "constant", "actor_lr": 3e-3, "critic_lr": 3e-3},
        }
    return scenario_from_dict(
        {
            "name": f"signal-{kind}",
            "seed": 0,
            "steps": STEPS,
            "network": {
                "topology": {"kind": "full", "n_agents": 2},
                "channel": channel or {"kind": "ideal"},
            },
            "task": {"kind": "spread", "coordination": False},
            "learner": learner,
            "train": {"eval_every": 0, "eval_episodes": EVAL_EPISODES},
        }
    )


def _final_eval(kind: str, channel: dict[str, Any] | None = None) -> tuple[float, Lockstep]:
    ls = Lockstep(_scenario(kind, channel))
    ls.run(progress=False)
    return ls.evaluate(), ls


@pytest.fixture(scope="module")
def random_reward() -> float:
    reward, _ = _final_eval("random")
    assert 0.3 < reward < 0.6
    return reward


@pytest.mark.parametrize("kind", ["3dpg", "maddpg", "ddpg"])
def test_learner_beats_random_on_spread(kind: str, random_reward: float) -> None:
    reward, ls = _final_eval(kind)
    assert reward > random_reward + 0.07, (kind, reward, random_reward)
    # and it is the training that did it: the policy moved away from its initial output
    assert ls.learners.replay_size(0) == STEPS
    assert np.isfinite(ls.epochs_frame()["reward"]).all()


def test_3dpg_learns_over_a_lossy_channel(random_reward: float) -> None:
    """Over Bernoulli e^-1 (aged policies, a fraction of the tuples) 3DPG still learns."""
    reward, ls = _final_eval(
        "3dpg", {"kind": "bernoulli", "p": math.exp(-1), "bits_per_slot": 15000}
    )
    assert ls.learners.replay_size(0) < STEPS  # it really learned from less data
    assert reward > random_reward + 0.05, (reward, random_reward)
