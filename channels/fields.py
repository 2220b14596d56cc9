"""The project's one config kit: documented, bounded fields, their checks, the error type
and the registry rule, for every kind of config (channels, schedules, learners, tasks).

Configs are frozen stdlib dataclasses. A field is declared with :func:`param`: a one-line
``doc`` and optional numeric bounds (``ge``, ``gt``, ``le``, ``lt``; for a tuple field,
per element) or ``choices``. :class:`ConfigBase` checks them after construction, so a config
built in code is held to the same rules as one read from YAML (``cosim.configload`` checks
them again with the dotted path of the field, before construction).

Errors carry their field as data, never as text to be parsed back: :class:`ConfigError`
(``path``, ``problem``) is what a user sees as ``error: path: problem``; its subclass
:class:`FieldError` is raised by a config about one of its own fields, and whoever built that
config prefixes its path (``cosim.configload``).

Standard library only, and ``channels/__init__`` imports its submodules lazily, so
``learners`` and the tasks import this module without pulling in SimPy or numpy. It sits in
``channels`` because that is the lowest of the project's packages.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from collections.abc import Mapping
from dataclasses import MISSING, dataclass
from typing import Any

__all__ = [
    "META_KEYS",
    "ConfigBase",
    "ConfigError",
    "FieldError",
    "check_bounds",
    "check_fields",
    "kind_class",
    "meta",
    "param",
    "register",
]

META_KEYS = frozenset({"doc", "ge", "gt", "le", "lt", "choices"})

_MAX_TEXT = 500
"""Longest path or problem kept: a whole huge value quoted back is no help on one line."""


def _printable(text: str) -> str:
    """``text`` with control characters escaped, so that a user's key stays on one line."""
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


class ConfigError(ValueError):
    """A user mistake in a configuration: ``path`` is the dotted field, ``problem`` what is
    wrong. Shown as one line, ``path: problem``."""

    def __init__(self, path: str, problem: str) -> None:
        self.path = _printable(str(path))[:_MAX_TEXT] or "<root>"
        text = " ".join(line.strip() for line in str(problem).splitlines() if line.strip())
        self.problem = text if len(text) <= _MAX_TEXT else text[: _MAX_TEXT - 5] + " ..."
        super().__init__(f"{self.path}: {self.problem}")

    def __reduce__(self) -> tuple[Any, tuple[str, str]]:
        """Rebuilt from (path, problem), so the error crosses process boundaries intact."""
        return type(self), (self.path, self.problem)


class FieldError(ConfigError):
    """A config's complaint about one of its own fields: ``path`` is relative to that config
    (``batch_size``, ``actor.hidden[1]``); the code that built the config knows where it sits
    and prefixes it."""


def meta(doc: str, **bounds: Any) -> dict[str, Any]:
    """Field metadata in the project's conventions: a mandatory one-line ``doc`` plus
    optional ``ge``/``gt``/``le``/``lt`` bounds and ``choices``."""
    unknown = set(bounds) - META_KEYS
    if unknown:
        raise TypeError(f"unknown field metadata keys: {sorted(unknown)}")
    return {"doc": doc, **bounds}


def param(default: Any = MISSING, *, doc: str, factory: Any = MISSING, **bounds: Any) -> Any:
    """A dataclass field with an immutable ``default`` (or a ``factory`` for a nested
    config) and the project's metadata."""
    return dataclasses.field(default=default, default_factory=factory, metadata=meta(doc, **bounds))


_BOUNDS = (
    ("ge", lambda v, b: v >= b, ">="),
    ("gt", lambda v, b: v > b, ">"),
    ("le", lambda v, b: v <= b, "<="),
    ("lt", lambda v, b: v < b, "<"),
)


def check_bounds(value: Any, md: Mapping[str, Any], path: str) -> None:
    """Refuse ``value`` if it breaks the bounds or choices in the metadata ``md``: a
    :class:`FieldError` of ``path`` (``path[k]`` for the k-th element of a sequence)."""
    if isinstance(value, tuple | list):  # bounds and choices apply to each item
        for k, item in enumerate(value):
            check_bounds(item, md, f"{path}[{k}]")
        return
    if "choices" in md and value not in md["choices"]:
        raise FieldError(
            path, f"must be one of {', '.join(map(str, md['choices']))}, got {value!r}"
        )
    if not isinstance(value, int | float) or isinstance(value, bool):
        return
    if isinstance(value, float) and math.isnan(value):
        raise FieldError(path, "must not be NaN")
    for key, ok, word in _BOUNDS:
        if key in md and not ok(value, md[key]):
            raise FieldError(path, f"must be {word} {md[key]}, got {value}")


def _unwrap_optional(tp: Any) -> tuple[Any, bool]:
    """(inner type, whether None is allowed) for ``X | None``; other unions pass as they are."""
    if typing.get_origin(tp) in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if len(args) == 1:
            return args[0], len(args) < len(typing.get_args(tp))
    return tp, False


_SCALARS = {bool: "true or false", int: "an integer", float: "a number", str: "a string"}


def _check_scalar(value: Any, tp: type, path: str) -> Any:
    ok = isinstance(value, tp) and (tp is bool or not isinstance(value, bool))
    if tp is float and isinstance(value, int) and not isinstance(value, bool):
        ok, value = True, float(value)
    if not ok:
        raise FieldError(path, f"must be {_SCALARS[tp]}, got {value!r}")
    if tp is float and not math.isfinite(value):
        raise FieldError(path, f"must be a finite number, got {value!r}")
    return value


def _check_type(value: Any, tp: Any, path: str) -> Any:
    """``value`` checked against the annotation ``tp`` (lightly normalised: ints as floats,
    lists as tuples, dicts built into nested configs). Types this kit does not know are
    left to their config's own checks."""
    inner, optional = _unwrap_optional(tp)
    if value is None:
        if optional:
            return None
        if inner in _SCALARS or typing.get_origin(inner) is tuple or _is_config(inner):
            raise FieldError(path, "must not be None")
        return None
    if inner in _SCALARS:
        return _check_scalar(value, inner, path)
    if typing.get_origin(inner) is tuple:
        args = typing.get_args(inner)
        if len(args) != 2 or args[1] is not Ellipsis or args[0] not in _SCALARS:
            return value
        if not isinstance(value, tuple | list):
            raise FieldError(path, f"must be a list, got {value!r}")
        return tuple(_check_scalar(v, args[0], f"{path}[{k}]") for k, v in enumerate(value))
    if _is_config(inner):
        if isinstance(value, inner):
            return value
        if isinstance(value, dict):
            return _nested(inner, value, path)
        raise FieldError(path, f"must be a {inner.__name__}, got {value!r}")
    return value


def _is_config(tp: Any) -> bool:
    return isinstance(tp, type) and dataclasses.is_dataclass(tp)


def kind_class(cls: type, data: dict[str, Any]) -> type:
    """The class a mapping of ``cls`` describes, taking its ``kind`` key out of ``data``: for
    a registry base, the kind it names (or the base's ``DEFAULT_KIND``); for a kind, itself
    (a ``kind`` given must be its own). The one reading of ``kind`` for code and YAML alike."""
    registry = getattr(cls, "registry", None)
    if isinstance(registry, dict) and not getattr(cls, "KIND", ""):
        kind = data.pop("kind", getattr(cls, "DEFAULT_KIND", None))
        known = ", ".join(sorted(registry))
        if kind is None:
            raise FieldError("kind", f"is required (one of {known})")
        if not isinstance(kind, str) or kind not in registry:
            raise FieldError("kind", f"unknown kind {kind!r} (one of {known})")
        return registry[kind]
    if "kind" in data and getattr(cls, "KIND", None):
        if data["kind"] != cls.KIND:  # type: ignore[attr-defined]
            raise FieldError("kind", f"must be {cls.KIND!r}, got {data['kind']!r}")  # type: ignore[attr-defined]
        data.pop("kind")
    return cls


def _nested(cls: type, value: dict[str, Any], path: str) -> Any:
    """A nested config given as a dict (the kind it names when ``cls`` is a registry base)."""
    data = dict(value)
    try:
        return kind_class(cls, data)(**data)
    except FieldError as exc:  # the nested config's field, seen from this one
        raise FieldError(f"{path}.{exc.path}", exc.problem) from None
    except TypeError as exc:  # an unknown or missing key
        raise FieldError(path, str(exc)) from None


def check_fields(cfg: Any) -> None:
    """Check every field of the dataclass instance ``cfg``: its type where the kit knows it,
    then its bounds and choices (:class:`FieldError` naming the field)."""
    hints = typing.get_type_hints(type(cfg))
    for f in dataclasses.fields(cfg):
        value = _check_type(getattr(cfg, f.name), hints.get(f.name, Any), f.name)
        object.__setattr__(cfg, f.name, value)
        if value is not None:
            check_bounds(value, f.metadata, f.name)


@dataclass(frozen=True)
class ConfigBase:
    """Base of the project's config dataclasses: the generic field checks, then the class's
    cross-field :meth:`_check`."""

    def __post_init__(self) -> None:
        check_fields(self)
        self._check()

    def _check(self) -> None:
        """Cross-field rules; override and raise :class:`FieldError` naming the field."""


def _name(cls: type) -> str:
    return f"{cls.__module__}.{cls.__qualname__}"


def register(registry: dict[Any, type], key: Any, cls: type, field: str = "KIND") -> None:
    """Put ``cls`` under ``key``: the one registry rule of every kind in the project.

    A kind names one definition: a second, different class under a key already taken is a
    TypeError naming both (a plugin reusing a built-in kind by mistake would otherwise
    replace it silently). Registering the same class again (a module reloaded) is allowed.
    """
    other = registry.get(key)
    if other is not None and _name(other) != _name(cls):
        shown = key.__name__ if isinstance(key, type) else repr(key)
        raise TypeError(
            f"{field}: {shown} is already registered by {_name(other)}; "
            f"{_name(cls)} defines it again"
        )
    registry[key] = cls
