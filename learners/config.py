"""Typed, frozen configuration classes for the learners.

Every field carries ``metadata["doc"]`` (a one-line meaning) and optionally numeric bounds
(``"ge"``, ``"gt"``, ``"le"``, ``"lt"``; for ``tuple[int, ...]`` fields they apply to each
element) and ``"choices"`` for strings. ``__post_init__`` checks types, bounds and choices
generically, then runs the class's cross-field ``_check``. Every problem is reported as
``ValueError("<field_name>: <problem>")`` so a loader can prefix the dotted path.

Only simple field types are used (int, float, bool, str, ``tuple[int, ...]``,
``tuple[float, ...]``, nested config
dataclasses, ``Optional`` of those) so that a generic YAML loader can build them from dicts.
The kind-specific configs live beside the learner they build (``three_dpg.py``, ...); they
register themselves in :attr:`LearnerConfig.registry` under their lower-case ``KIND``.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from dataclasses import MISSING, dataclass
from typing import Any, ClassVar

__all__ = [
    "ActorCriticConfig",
    "ConfigBase",
    "ExplorationConfig",
    "LearnerConfig",
    "NetConfig",
    "OptimizerConfig",
    "meta",
    "param",
]

_META_KEYS = frozenset({"doc", "ge", "gt", "le", "lt", "choices"})


def meta(doc: str, **bounds: Any) -> dict[str, Any]:
    """Field metadata in the project's conventions: a mandatory one-line ``doc`` plus
    optional ``ge``/``gt``/``le``/``lt`` bounds and ``choices``."""
    unknown = set(bounds) - _META_KEYS
    if unknown:
        raise TypeError(f"unknown field metadata keys: {sorted(unknown)}")
    return {"doc": doc, **bounds}


def param(default: Any = MISSING, *, doc: str, **bounds: Any) -> Any:
    """A dataclass field with an immutable default and the project's metadata."""
    return dataclasses.field(default=default, metadata=meta(doc, **bounds))


def _unwrap_optional(tp: Any) -> tuple[Any, bool]:
    """Return (inner type, is_optional) for ``X | None`` / ``Optional[X]``."""
    origin = typing.get_origin(tp)
    if origin is typing.Union or origin is types.UnionType:
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if len(args) != 1:
            raise TypeError(f"unsupported union type {tp!r}")
        return args[0], True
    return tp, False


def _describe(value: Any) -> str:
    return f"{type(value).__name__} {value!r}"


def _coerce(name: str, value: Any, tp: Any) -> Any:
    """Check ``value`` against the declared type ``tp``; return it (lightly normalised)."""
    inner, optional = _unwrap_optional(tp)
    if value is None:
        if optional:
            return None
        raise ValueError(f"{name}: must not be None")
    if inner is bool:
        if not isinstance(value, bool):
            raise ValueError(f"{name}: expected bool, got {_describe(value)}")
        return value
    if inner is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError(f"{name}: expected int, got {_describe(value)}")
        return value
    if inner is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"{name}: expected float, got {_describe(value)}")
        value = float(value)
        if not math.isfinite(value):
            raise ValueError(f"{name}: must be finite, got {value!r}")
        return value
    if inner is str:
        if not isinstance(value, str):
            raise ValueError(f"{name}: expected str, got {_describe(value)}")
        return value
    if typing.get_origin(inner) is tuple:
        args = typing.get_args(inner)
        if len(args) != 2 or args[1] is not Ellipsis or args[0] not in (int, float):
            raise TypeError(f"{name}: only tuple[int | float, ...] is supported, not {inner!r}")
        elem = args[0].__name__
        if not isinstance(value, (tuple, list)):
            raise ValueError(f"{name}: expected a sequence of {elem}, got {_describe(value)}")
        for v in value:
            ok = isinstance(v, int) if args[0] is int else isinstance(v, (int, float))
            if isinstance(v, bool) or not ok:
                raise ValueError(
                    f"{name}: expected a sequence of {elem}, got element {_describe(v)}"
                )
            if args[0] is float and not math.isfinite(v):
                raise ValueError(f"{name}: elements must be finite, got {v!r}")
        return tuple(value) if args[0] is int else tuple(float(v) for v in value)
    if isinstance(inner, type) and dataclasses.is_dataclass(inner):
        if isinstance(value, inner):
            return value
        if isinstance(value, dict):
            return inner(**value)
        raise ValueError(f"{name}: expected {inner.__name__}, got {_describe(value)}")
    raise TypeError(f"{name}: unsupported field type {tp!r}")


def _check_bounds(name: str, value: Any, md: typing.Mapping[str, Any]) -> None:
    values = value if isinstance(value, tuple) else (value,)
    for v in values:
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            if "ge" in md and not v >= md["ge"]:
                raise ValueError(f"{name}: must be >= {md['ge']}, got {v!r}")
            if "gt" in md and not v > md["gt"]:
                raise ValueError(f"{name}: must be > {md['gt']}, got {v!r}")
            if "le" in md and not v <= md["le"]:
                raise ValueError(f"{name}: must be <= {md['le']}, got {v!r}")
            if "lt" in md and not v < md["lt"]:
                raise ValueError(f"{name}: must be < {md['lt']}, got {v!r}")
    if "choices" in md and value not in md["choices"]:
        raise ValueError(f"{name}: must be one of {list(md['choices'])}, got {value!r}")


@dataclass(frozen=True)
class ConfigBase:
    """Validation shared by all config dataclasses (types, bounds, choices, then ``_check``)."""

    def __post_init__(self) -> None:
        hints = typing.get_type_hints(type(self))
        for f in dataclasses.fields(self):
            value = _coerce(f.name, getattr(self, f.name), hints[f.name])
            object.__setattr__(self, f.name, value)
            if value is not None:
                _check_bounds(f.name, value, f.metadata)
        self._check()

    def _check(self) -> None:
        """Cross-field checks; override and raise ``ValueError("<field>: <problem>")``."""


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
            raise ValueError(f"sigma_min: must be <= sigma ({self.sigma}), got {self.sigma_min}")
        if self.kind == "ou" and self.theta * self.dt >= 2.0:
            raise ValueError("theta: theta*dt must be < 2 or the discrete OU process diverges")


def register(registry: dict[Any, type], key: Any, cls: type, field: str = "KIND") -> None:
    """Put ``cls`` under ``key``; refuse a key another definition holds (TypeError naming
    both). The registry rule of every kind in the project (``channels.registry.register``
    is the channel side's copy: ``learners`` may not import ``channels``). Registering the
    same class again (a module reloaded) is allowed."""
    other = registry.get(key)
    name = f"{cls.__module__}.{cls.__qualname__}"
    if other is not None and f"{other.__module__}.{other.__qualname__}" != name:
        shown = key.__name__ if isinstance(key, type) else repr(key)
        raise TypeError(
            f"{field}: {shown} is already registered by "
            f"{other.__module__}.{other.__qualname__}; {name} defines it again"
        )
    registry[key] = cls


@dataclass(frozen=True)
class LearnerConfig(ConfigBase):
    """Base of all learner configs; subclasses with a ``KIND`` register themselves."""

    KIND: ClassVar[str] = ""
    registry: ClassVar[dict[str, type[LearnerConfig]]] = {}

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
        default_factory=_actor_net, metadata=meta("actor tower (tanh output)")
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
    gamma: float = param(0.9, doc="discount factor", ge=0.0, le=1.0)
    tau: float = param(
        0.01, doc="Polyak rate of the target nets (joint actor and critic)", ge=0.0, le=1.0
    )
    batch_size: int = param(128, doc="minibatch size, sampled without replacement", gt=0)
    learning_starts: int = param(
        1280, doc="an agent trains once its replay holds this many tuples (10 x batch)", gt=0
    )
    actor_preact_reg: float = param(
        0.0,
        doc="weight c of c * mean(z^2), z the actor's pre-tanh outputs, added to the actor "
        "loss (openai/maddpg: 1e-3); 0: none, the authors' code",
        ge=0.0,
    )
    critic_state_columns: tuple[int, ...] | None = param(
        None,
        doc="columns of the global state the critic sees (None: all; the authors drop 2)",
        ge=0,
    )

    def _check(self) -> None:
        if self.batch_size > self.replay_capacity:
            raise ValueError(
                f"batch_size: must be <= replay_capacity ({self.replay_capacity}), "
                f"got {self.batch_size}"
            )
        if self.learning_starts < self.batch_size:
            raise ValueError(
                f"learning_starts: must be >= batch_size ({self.batch_size}), "
                f"got {self.learning_starts}"
            )
        if self.learning_starts > self.replay_capacity:
            raise ValueError(
                f"learning_starts: must be <= replay_capacity ({self.replay_capacity}), "
                f"got {self.learning_starts}"
            )
        cols = self.critic_state_columns
        if cols is not None:
            if not cols:
                raise ValueError("critic_state_columns: must not be empty (use None for all)")
            if len(set(cols)) != len(cols):
                raise ValueError("critic_state_columns: contains duplicates")
