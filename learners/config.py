"""Typed, frozen configuration classes for the learners.

Declared with the project's config kit (:mod:`channels.fields`): every field has a one-line
doc and optional bounds or choices; :class:`~channels.fields.ConfigBase` checks types,
bounds and choices, then the class's cross-field ``_check``, and every problem is a
:class:`~channels.fields.FieldError` naming the field, which the scenario loader prefixes
with its dotted path.

Only simple field types are used (int, float, bool, str, ``tuple[int, ...]``,
``tuple[float, ...]``, nested config
dataclasses, ``Optional`` of those) so that a generic YAML loader can build them from dicts.
The built-in kinds' configs live here too, torch-free, so that validating a scenario never
imports torch; each names the module of its implementation in ``IMPLEMENTED_IN``
(``three_dpg.py``, ...), loaded when a run builds it. Every kind registers itself in
:attr:`LearnerConfig.registry` under its lower-case ``KIND``.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import math
import sys
from dataclasses import dataclass
from typing import Any, ClassVar

from channels.fields import ConfigBase, FieldError, meta, param, register

__all__ = [
    "ACTOR_OUTPUTS",
    "LANDMARK_POLICIES",
    "MATCHING_POLICIES",
    "ActorCriticConfig",
    "ConfigBase",
    "DdpgConfig",
    "ExplorationConfig",
    "LearnerConfig",
    "MaddpgConfig",
    "NetConfig",
    "OptimizerConfig",
    "RandomConfig",
    "ScriptedConfig",
    "ThreeDpgConfig",
    "has_implementation",
    "meta",
    "param",
]


ACTOR_OUTPUTS = ("tanh", "clip")
"""The actor output squashings onto the action box [-1, 1]: ``tanh`` (the paper's) reaches
the box's edge only in the limit; ``clip`` (the identity inside the box) reaches it at a
pre-activation of +-1, so a linear pre-activation can be a task's own saturated
controller, e.g. spread's ``clip(offset / max_displacement)``. Its gradient on the edge
passes only where it points back into the box (``learners.nets.clip_backward``)."""


@dataclass(frozen=True)
class NetConfig(ConfigBase):
    """A fully connected network: hidden sizes, activation and initialisation."""

    hidden: tuple[int, ...] = param((64, 8), doc="hidden layer widths", gt=0)
    activation: str = param(
        "gelu",
        doc="hidden activation (the paper's (A5) asks for a C^2 one such as GELU)",
        choices=("gelu", "relu", "tanh"),
    )
    init: str = param(
        "glorot_uniform",
        doc="weight init: Keras' default (zero biases, the authors' code) or PyTorch's Linear",
        choices=("glorot_uniform", "torch_default"),
    )
    out_init: float = param(
        0.0,
        doc="if > 0, output-layer weights ~ uniform(+-out_init) (actor: 0.01); 0 keeps init",
        ge=0.0,
    )
    kind: str = param(
        "mlp",
        doc="mlp (the paper's: hidden, activation, init) or entity (actors only: attention "
        "over the sets of 2-D points of the local state; sets, width, layers, heads)",
        choices=("mlp", "entity"),
    )
    sets: tuple[int, ...] = param(
        (),
        doc="entity: (first column, number of points) pairs, one per set of 2-D points in "
        "the local state, e.g. [0, 8, 16, 7] for 8 landmarks then 7 other agents",
        ge=0,
    )
    width: int = param(32, doc="entity: token width", gt=0)
    layers: int = param(
        2, doc="entity: transformer layers (the last is read at the agent's token)", ge=1
    )
    heads: int = param(4, doc="entity: attention heads (dividing width)", gt=0)

    def _check(self) -> None:
        if self.kind != "entity":
            if self.sets:
                raise FieldError("sets", "only an entity network reads sets")
            defaults = {f.name: f.default for f in dataclasses.fields(self)}
            for name in ("width", "layers", "heads"):
                if getattr(self, name) != defaults[name]:
                    raise FieldError(name, f"only an entity network reads {name}")
            return
        if not self.sets or len(self.sets) % 2:
            raise FieldError(
                "sets",
                "an entity network (actors only) needs (first column, points) pairs, "
                f"got {list(self.sets)}",
            )
        if any(c == 0 for c in self.sets[1::2]):
            raise FieldError("sets", f"every set needs >= 1 point, got {list(self.sets)}")
        if self.width % self.heads:
            raise FieldError("heads", f"must divide width ({self.width}), got {self.heads}")

    @property
    def set_pairs(self) -> tuple[tuple[int, int], ...]:
        """``sets`` as ``((first column, points), ...)``."""
        return tuple(zip(self.sets[0::2], self.sets[1::2], strict=True))

    def entity_params(self, n_out: int) -> int:
        """Parameters of an entity actor with ``n_out`` actions (``EntityLayout.n_params``,
        counted without torch): per set an embedding of (x, y, x^2 + y^2), the agent's
        token, per layer two layer norms, attention (qkv without a key bias, projection)
        and a feed-forward of twice the width, a last layer norm and the head."""
        w = self.width
        per_layer = 8 * w * w + 10 * w
        return len(self.set_pairs) * 4 * w + 3 * w + self.layers * per_layer + (w + 1) * n_out


def _actor_net() -> NetConfig:
    return NetConfig(hidden=(64, 8), out_init=0.01)


def _critic_net() -> NetConfig:
    return NetConfig(hidden=(1024, 64), out_init=0.0)


@dataclass(frozen=True)
class OptimizerConfig(ConfigBase):
    """Optimiser and step-size schedule shared by the actor and the critic.

    The "paper" schedule follows the authors' code (``LRSchedule_Actor`` /
    ``LRSchedule_Critic``): actor lr(n) = c_a / (n/T + 1) and critic
    lr(n) = c_c / (n/T + 1) + c_c / (n/T + 1)^2, n = gradient steps already taken by that
    agent. The paper's Appendix B prints the two formulas the other way round; the code gives
    the critic the larger step, which is what Section 3.5 asks for (the critic should be the
    faster one, with the ratio tending to 1), so we follow the code.
    """

    name: str = param("adam", doc="optimiser", choices=("adam", "sgd"))
    schedule: str = param(
        "paper", doc="step-size schedule (see class docstring)", choices=("paper", "constant")
    )
    actor_lr: float = param(
        math.exp(-6), doc="actor step size ('constant') or its c_a ('paper'); e^-6", gt=0.0
    )
    critic_lr: float = param(
        math.exp(-6), doc="critic step size ('constant') or its c_c ('paper'); e^-6", gt=0.0
    )
    decay_steps: float = param(1000.0, doc="T of the 'paper' schedule, in gradient steps", gt=0.0)
    beta1: float = param(0.9, doc="Adam first-moment decay", ge=0.0, lt=1.0)
    beta2: float = param(0.999, doc="Adam second-moment decay", ge=0.0, lt=1.0)
    eps: float = param(1e-7, doc="Adam epsilon (1e-7: Keras' default, the authors' code)", gt=0.0)
    momentum: float = param(0.0, doc="SGD momentum (0: plain SGD)", ge=0.0, lt=1.0)


@dataclass(frozen=True)
class ExplorationConfig(ConfigBase):
    """Exploration noise added to the actions (then clipped to [-1, 1]).

    Ornstein-Uhlenbeck, discretised as in the authors' code:
    ``x <- x + theta*(mu - x)*dt + sigma*sqrt(dt)*N(0, 1)``; gaussian: ``sigma*N(0, 1)``.
    The effective sigma is ``max(sigma * decay^k, sigma_min)`` after k exploring act calls.

    ``reset`` says when the OU state returns to ``mu``. ``epoch`` (the default, this
    project's reading so far) restarts it at every epoch, so with theta 0.1, dt 0.01 its
    standard deviation only grows to about 0.125 in a 25-step epoch. ``never`` keeps it
    running across epochs, as the authors' noise class does (it has no reset); then it
    reaches its stationary deviation sigma / sqrt(2 theta) (0.56 for the defaults) over
    about 1 / (theta dt) steps. The Lillicrap et al. (DDPG) settings are theta 0.15,
    sigma 0.2, dt 1 (stationary deviation about 0.37, time constant about 7 steps).
    """

    kind: str = param("ou", doc="noise process", choices=("ou", "gaussian", "none"))
    sigma: float = param(0.25, doc="noise scale", ge=0.0)
    theta: float = param(0.1, doc="OU mean-reversion rate", ge=0.0)
    mu: float = param(0.0, doc="OU mean")
    dt: float = param(0.01, doc="OU time step", gt=0.0)
    decay: float = param(
        1.0, doc="multiplicative sigma decay per exploring act call", gt=0.0, le=1.0
    )
    sigma_min: float = param(0.0, doc="floor of the decayed sigma", ge=0.0)
    reset: str = param(
        "epoch",
        doc="when the OU state restarts at mu: every epoch, or never (the authors' code)",
        choices=("epoch", "never"),
    )

    def _check(self) -> None:
        if self.sigma_min > self.sigma:
            raise FieldError("sigma_min", f"must be <= sigma ({self.sigma}), got {self.sigma_min}")
        if self.kind == "ou" and self.theta * self.dt >= 2.0:
            raise FieldError("theta", "theta*dt must be < 2 or the discrete OU process diverges")


@dataclass(frozen=True)
class LearnerConfig(ConfigBase):
    """Base of all learner configs; subclasses with a ``KIND`` register themselves."""

    KIND: ClassVar[str] = ""
    registry: ClassVar[dict[str, type[LearnerConfig]]] = {}
    IMPLEMENTED_IN: ClassVar[str] = ""
    """The module whose ``Learners`` subclass builds this kind, imported when a run builds
    it (the built-in kinds: validating a scenario needs no torch). A plugin leaves it empty:
    its module, imported already, registers the implementation itself."""

    device: str = param("cpu", doc="torch device of all learner tensors", choices=("cpu", "cuda"))
    replay_capacity: int = param(20000, doc="replay memory size per agent (ring buffer)", gt=0)

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        kind = cls.__dict__.get("KIND", "")
        if not kind:
            return
        if kind != kind.lower():
            raise ValueError(f"KIND: registry keys are lower-case, got {kind!r}")
        register(LearnerConfig.registry, kind, cls)


@dataclass(frozen=True)
class ActorCriticConfig(LearnerConfig):
    """Fields shared by the deterministic actor-critic kinds (3DPG, MADDPG, DDPG).

    Defaults are the paper's (Appendix B) and the authors' code.
    """

    actor: NetConfig = dataclasses.field(
        default_factory=_actor_net, metadata=meta("actor tower (its output: actor_output)")
    )
    critic: NetConfig = dataclasses.field(
        default_factory=_critic_net, metadata=meta("critic (linear output)")
    )
    optimizer: OptimizerConfig = dataclasses.field(
        default_factory=OptimizerConfig, metadata=meta("optimiser and step sizes")
    )
    exploration: ExplorationConfig = dataclasses.field(
        default_factory=ExplorationConfig, metadata=meta("exploration noise")
    )
    gamma: float = param(0.9, doc="discount factor (the first, with a gamma_final)", ge=0.0, le=1.0)
    gamma_final: float | None = param(
        None,
        doc="discount the schedule ends at, moving linearly from gamma over gamma_ramp "
        "(None: gamma throughout)",
        ge=0.0,
        le=1.0,
    )
    gamma_ramp: tuple[int, ...] = param(
        (0, 0),
        doc="[first, last] train step of the linear move from gamma to gamma_final",
        ge=0,
    )
    tau: float = param(
        0.01, doc="Polyak rate of the target nets (joint actor and critic)", ge=0.0, le=1.0
    )
    batch_size: int = param(128, doc="minibatch size, sampled without replacement", gt=0)
    updates_per_step: int = param(
        1,
        doc="gradient steps (critic, actor, Polyak; each on a fresh minibatch) per "
        "environment step: the update-to-data ratio",
        gt=0,
    )
    learning_starts: int = param(
        1280, doc="an agent trains once its replay holds this many tuples (10 x batch)", gt=0
    )
    actor_output: str = param(
        "tanh",
        doc="the squashing of the actor's last layer onto the action box: tanh (the paper's) "
        "or clip (the identity inside [-1, 1], so the box's edge is reached at a finite "
        "pre-activation; on the edge only a gradient back inside passes)",
        choices=ACTOR_OUTPUTS,
    )
    actor_preact_reg: float = param(
        0.0,
        doc="weight c of c * mean(z^2), z the actor's outputs before tanh or clip, added to "
        "the actor loss (openai/maddpg: 1e-3); 0: none, the authors' code",
        ge=0.0,
    )
    critic_state_columns: tuple[int, ...] | None = param(
        None,
        doc="columns of the global state the critic sees (None: all; the authors drop 2)",
        ge=0,
    )

    def _check(self) -> None:
        if self.batch_size > self.replay_capacity:
            raise FieldError(
                "batch_size",
                f"must be <= replay_capacity ({self.replay_capacity}), got {self.batch_size}",
            )
        if self.learning_starts < self.batch_size:
            raise FieldError(
                "learning_starts",
                f"must be >= batch_size ({self.batch_size}), got {self.learning_starts}",
            )
        if self.learning_starts > self.replay_capacity:
            raise FieldError(
                "learning_starts",
                f"must be <= replay_capacity ({self.replay_capacity}), got {self.learning_starts}",
            )
        if len(self.gamma_ramp) != 2 or self.gamma_ramp[0] > self.gamma_ramp[1]:
            got = list(self.gamma_ramp)
            raise FieldError("gamma_ramp", f"must be [first, last] with first <= last, got {got}")
        if self.critic.kind != "mlp":
            raise FieldError("critic.kind", f"the critic is an mlp, got {self.critic.kind!r}")
        cols = self.critic_state_columns
        if cols is not None:
            if not cols:
                raise FieldError("critic_state_columns", "must not be empty (use None for all)")
            if len(set(cols)) != len(cols):
                raise FieldError("critic_state_columns", "contains duplicates")


# ------------------------------------------------------------------ the built-in kinds
@dataclass(frozen=True)
class ThreeDpgConfig(ActorCriticConfig):
    """3DPG with the paper's hyper-parameters (Appendix B) and the authors' code defaults."""

    KIND: ClassVar[str] = "3dpg"
    IMPLEMENTED_IN: ClassVar[str] = "learners.three_dpg"


@dataclass(frozen=True)
class MaddpgConfig(ActorCriticConfig):
    """MADDPG with the same hyper-parameters as 3DPG (the paper's comparison)."""

    KIND: ClassVar[str] = "maddpg"
    IMPLEMENTED_IN: ClassVar[str] = "learners.maddpg"


@dataclass(frozen=True)
class DdpgConfig(ActorCriticConfig):
    """Independent DDPG; ``critic_state_columns`` does not apply (the critic is local)."""

    KIND: ClassVar[str] = "ddpg"
    IMPLEMENTED_IN: ClassVar[str] = "learners.ddpg"

    def _check(self) -> None:
        super()._check()
        if self.critic_state_columns is not None:
            raise FieldError(
                "critic_state_columns", "not used by ddpg (its critic sees the local state)"
            )


@dataclass(frozen=True)
class RandomConfig(LearnerConfig):
    """Random baseline: actions ~ U[-1, 1] independently per component and step."""

    KIND: ClassVar[str] = "random"
    IMPLEMENTED_IN: ClassVar[str] = "learners.random_learner"


MATCHING_POLICIES = ("closest_claim", "greedy_match")
"""The scripted policies that also read the other agents' positions from the local state."""
LANDMARK_POLICIES = ("nearest_landmark", "own_landmark", *MATCHING_POLICIES)
"""The scripted policies that read landmark positions from the local state."""


@dataclass(frozen=True)
class ScriptedConfig(LearnerConfig):
    """A fixed, hand-written policy (see the module docstring)."""

    KIND: ClassVar[str] = "scripted"
    IMPLEMENTED_IN: ClassVar[str] = "learners.scripted"

    policy: str = param(
        "constant",
        doc="constant: repeat `action`; nearest_landmark: head for the closest landmark; "
        "own_landmark: agent i heads for landmark i (mod the count), a fixed assignment; "
        "closest_claim: head for the nearest landmark no other agent is closer to; "
        "greedy_match: every agent works out the same greedy matching of agents to "
        "landmarks (closest pair first) and heads for its own",
        choices=("constant", "nearest_landmark", "own_landmark", *MATCHING_POLICIES),
    )
    action: tuple[float, ...] = param(
        (0.001, 0.0),
        doc="the constant action (agent i takes its first act_dims[i] numbers), each in [-1, 1]",
        ge=-1.0,
        le=1.0,
    )
    n_landmarks: int = param(3, doc="landmark policies: landmark (x, y) pairs in the state", gt=0)
    landmark_offset: int = param(
        0, doc="landmark policies: column of the first landmark's x in the local state", ge=0
    )
    gain: float = param(10.0, doc="landmark policies: action = clip(gain * (l - p))", gt=0.0)
    others_offset: int = param(
        0,
        doc="matching policies: column of the first other agent's x in the local state (the "
        "other agents' offsets p_j - p_i, in agent order)",
        ge=0,
    )

    def _check(self) -> None:
        if not self.action:
            raise FieldError("action", "needs at least one number")


def has_implementation(cfg: LearnerConfig) -> bool:
    """Whether some ``Learners`` subclass builds ``cfg`` (looked up along its MRO, as
    ``Learners.class_for`` does), without importing a built-in kind's module."""
    base = sys.modules.get("learners.base")
    by_config = getattr(getattr(base, "Learners", None), "_by_config", {})
    for c in type(cfg).__mro__:
        if c in by_config:
            return True
        home = c.__dict__.get("IMPLEMENTED_IN")
        if home:
            return importlib.util.find_spec(home) is not None
    return False
