"""Build typed, frozen config dataclasses from plain YAML data, with dotted-path errors.

Every component package (``channels``, ``learners``, ``cosim.tasks``) declares its configs
with the project's config kit (:mod:`channels.fields`): frozen dataclasses whose fields carry
a one-line ``doc`` and optional bounds (``ge``, ``gt``, ``le``, ``lt``) or ``choices``; a
class-level ``registry`` on a base class turns a field into a tagged union selected by
``kind``; cross-field checks live in ``_check`` and raise ``FieldError(field, problem)``.
This module is the one place that reads dicts into those classes (converting what YAML
leaves ambiguous, such as ``1e-3`` or ``e^-4`` as text), so every user mistake is reported
the same way: ``ConfigError`` with the dotted path of the offending field.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import re
import types
import typing
from collections.abc import Iterator, Mapping
from typing import Any, get_args, get_origin

import yaml

from channels.fields import ConfigError, FieldError, check_bounds, kind_class


class _StrictLoader(yaml.SafeLoader):
    """PyYAML's safe loader, refusing a key given twice in one mapping (YAML forbids it;
    PyYAML keeps the last one, so a second ``network:`` section would silently win)."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        seen: set[Any] = set()
        for key_node, _ in node.value:
            if not isinstance(key_node, yaml.ScalarNode) or key_node.tag.endswith(":merge"):
                continue  # a ``<<`` merge may be overridden; other keys are checked by PyYAML
            key = self.construct_object(key_node)
            if key in seen:
                raise yaml.constructor.ConstructorError(
                    "while constructing a mapping",
                    node.start_mark,
                    f"found duplicate key {key!r}",
                    key_node.start_mark,
                )
            seen.add(key)
        return super().construct_mapping(node, deep=deep)


def load_yaml(text: str) -> Any:
    """One YAML document as plain data, like ``yaml.safe_load`` but refusing duplicate keys."""
    return yaml.load(text, Loader=_StrictLoader)


@contextlib.contextmanager
def section_errors(section: str, *, all_values: bool = False) -> Iterator[None]:
    """Turn a config's complaint about its own field raised under ``section`` into the
    one-line ConfigError of that section's field.

    The packages below ``cosim`` raise ``FieldError(field, problem)``, which is prefixed
    with ``section``. A plugin may raise a plain ``ValueError("field: problem")``; this is
    the one place that reads such a message back. With ``all_values`` (validation: every
    ValueError there is a user's mistake) a message of another form becomes the section's
    error too; without it (building: what only building finds, such as an env that will not
    import) it passes unchanged, as a bug would. A ConfigError passes unchanged.
    """
    try:
        yield
    except FieldError as exc:
        raise _absolute(exc, section) from None
    except ConfigError:
        raise
    except ValueError as exc:
        err = _field_error(exc, section)
        if err is None:
            if not all_values:
                raise
            err = ConfigError(section, str(exc))
        raise err from None


_E_POWER = re.compile(r"^\s*e\^\(?\s*([-+]?\d+(?:\.\d*)?)\s*\)?\s*$")


INT64_MAX = 2**63 - 1
"""Integers in a scenario must fit the int64 arrays they size."""


def _parse_float_text(text: str) -> float | None:
    """Accept what PyYAML (YAML 1.1) leaves as a string (``1e-3``) and the paper's ``e^-4``."""
    m = _E_POWER.match(text)
    if m:
        try:
            return math.exp(float(m.group(1)))
        except OverflowError:
            return math.inf
    try:
        return float(text)
    except ValueError:
        return None


_WANTED = {int: "an integer", float: "a number", str: "a string", bool: "true or false"}


def _type_name(tp: Any) -> str:
    """What a value of ``tp`` is called in an error: ``must be <this>``."""
    if tp in _WANTED:
        return _WANTED[tp]
    return "a " + getattr(tp, "__name__", str(tp))


def _is_config_class(tp: Any) -> bool:
    return isinstance(tp, type) and dataclasses.is_dataclass(tp)


def _registry(tp: Any) -> dict[str, type] | None:
    reg = getattr(tp, "registry", None) if isinstance(tp, type) else None
    return reg if isinstance(reg, dict) else None


def _coerce(value: Any, tp: Any, path: str) -> Any:
    """Check ``value`` against the annotation ``tp`` and convert where YAML is ambiguous."""
    origin = get_origin(tp)
    if tp is Any:
        return value
    if origin in (typing.Union, types.UnionType):
        args = get_args(tp)
        if value is None:
            if type(None) in args:
                return None
            raise ConfigError(path, "must not be null")
        errors: list[ConfigError] = []
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _coerce(value, arg, path)
            except ConfigError as exc:
                errors.append(exc)
        if len(errors) == 1:  # Optional[X]: X's own error, with its inner path
            raise errors[0]
        raise ConfigError(path, " or ".join(e.problem for e in errors))
    if origin is typing.Literal:
        choices = get_args(tp)
        if value not in choices:
            raise ConfigError(path, f"must be one of {', '.join(map(str, choices))}, got {value!r}")
        return value
    if value is None:
        raise ConfigError(path, f"must be {_type_name(tp)}, got null")
    if _registry(tp) is not None or _is_config_class(tp):
        return build(tp, value, path)
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(path, f"must be true or false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                value = int(value)
            else:
                raise ConfigError(path, f"must be an integer, got {value!r}")
        if not -INT64_MAX - 1 <= value <= INT64_MAX:
            raise ConfigError(path, f"must fit in 64 bits (at most {INT64_MAX}), got {value}")
        return value
    if tp is float:
        if isinstance(value, bool):
            raise ConfigError(path, f"must be a number, got {value!r}")
        out: float | None = None
        if isinstance(value, int | float):
            try:
                out = float(value)
            except OverflowError:
                raise ConfigError(path, f"must be a finite number, got {value}") from None
        elif isinstance(value, str):
            out = _parse_float_text(value)
        if out is None:
            raise ConfigError(path, f"must be a number, got {value!r}")
        if math.isinf(out):
            raise ConfigError(path, f"must be a finite number, got {value!r}")
        return out
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(path, f"must be a string, got {value!r}")
        return value
    if origin in (tuple, list):
        if not isinstance(value, list | tuple):
            raise ConfigError(path, f"must be a list, got {value!r}")
        args = get_args(tp)
        if origin is tuple and len(args) == 2 and args[1] is Ellipsis:
            items = [_coerce(v, args[0], f"{path}[{k}]") for k, v in enumerate(value)]
        elif origin is tuple and args:
            if len(args) != len(value):
                raise ConfigError(path, f"must have {len(args)} items, got {len(value)}")
            items = [
                _coerce(v, a, f"{path}[{k}]")
                for k, (v, a) in enumerate(zip(value, args, strict=True))
            ]
        else:
            item_tp = args[0] if args else Any
            items = [_coerce(v, item_tp, f"{path}[{k}]") for k, v in enumerate(value)]
        return tuple(items) if origin is tuple else items
    if origin in (dict, Mapping) or tp is dict:
        if not isinstance(value, Mapping):
            raise ConfigError(path, f"must be a mapping, got {value!r}")
        args = get_args(tp)
        val_tp = args[1] if len(args) == 2 else Any
        return {str(k): _coerce(v, val_tp, f"{path}.{k}") for k, v in value.items()}
    raise ConfigError(path, f"unsupported field type {tp!r}")


def build(cls: type, data: Any, path: str = "") -> Any:
    """Build ``cls`` (a config dataclass, or a registry base picking a subclass by ``kind``)."""
    if isinstance(data, cls) if isinstance(cls, type) else False:
        return data
    if not isinstance(data, Mapping):
        raise ConfigError(path, f"must be a mapping, got {data!r}")
    data = dict(data)
    try:
        cls = kind_class(cls, data)
    except FieldError as exc:
        raise _absolute(exc, path) from None
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(data) - set(fields), key=str)  # YAML keys need not be strings
    if unknown:
        known = ", ".join(sorted(fields)) or "none"
        raise ConfigError(_join(path, str(unknown[0])), f"unknown key (known: {known})")
    kwargs: dict[str, Any] = {}
    for name, f in fields.items():
        sub = _join(path, name)
        if name in data:
            value = _coerce(data[name], hints[name], sub)
            try:
                check_bounds(value, f.metadata, name)
            except FieldError as exc:
                raise _absolute(exc, path) from None
            kwargs[name] = value
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise ConfigError(sub, "is required")
    try:
        return cls(**kwargs)
    except FieldError as exc:
        raise _absolute(exc, path) from None
    except ConfigError:
        raise
    except (ValueError, TypeError) as exc:
        raise _as_config_error(exc, path) from None


def _absolute(exc: FieldError, path: str) -> ConfigError:
    """A config's complaint about its own field, as the error of that field's dotted path."""
    return ConfigError(_join(path, exc.path) if exc.path != "<root>" else path, exc.problem)


def _as_config_error(exc: Exception, path: str) -> ConfigError:
    return _field_error(exc, path) or ConfigError(path, str(exc))


def _field_error(exc: Exception, path: str) -> ConfigError | None:
    """``"field: problem"`` as the ConfigError of ``path.field`` (None: not that form)."""
    field, sep, problem = str(exc).partition(": ")
    if sep and re.fullmatch(r"[A-Za-z_][\w.\[\]]*", field):
        return ConfigError(_join(path, field), problem)
    return None


def _join(path: str, name: str) -> str:
    return f"{path}.{name}" if path else name


def to_dict(cfg: Any) -> Any:
    """The resolved config as plain YAML-ready data (``kind`` first for tagged unions)."""
    if dataclasses.is_dataclass(cfg) and not isinstance(cfg, type):
        out: dict[str, Any] = {}
        kind = getattr(type(cfg), "KIND", "")
        if kind:
            out["kind"] = kind
        for f in dataclasses.fields(cfg):
            out[f.name] = to_dict(getattr(cfg, f.name))
        return out
    if isinstance(cfg, tuple | list):
        return [to_dict(v) for v in cfg]
    if isinstance(cfg, Mapping):
        return {k: to_dict(v) for k, v in cfg.items()}
    return cfg


def parse_override(text: str) -> tuple[list[str], Any]:
    """Split ``a.b.c=value``; the value is parsed as YAML so ``true``, ``3``, ``[1, 2]`` work."""
    key, sep, raw = text.partition("=")
    if not sep or not key.strip():
        raise ConfigError("--set", f"expected KEY=VALUE, got {text!r}")
    parts = key.strip().split(".")
    if any(not p for p in parts):
        raise ConfigError("--set", f"bad key {key!r}")
    try:
        value = yaml.safe_load(raw) if raw.strip() else ""
    except yaml.YAMLError:
        value = raw
    return parts, value


def apply_override(data: dict[str, Any], parts: list[str], value: Any) -> None:
    """Set a dotted key in raw scenario data, creating intermediate mappings as needed."""
    node: Any = data
    for k, part in enumerate(parts[:-1]):
        nxt = node.get(part) if isinstance(node, dict) else None
        if nxt is None:
            nxt = {}
            node[part] = nxt
        elif not isinstance(nxt, dict):
            raise ConfigError(
                ".".join(parts[: k + 1]), "is not a mapping, cannot set a key inside it"
            )
        node = nxt
    node[parts[-1]] = value


__all__ = [
    "ConfigError",
    "apply_override",
    "build",
    "load_yaml",
    "parse_override",
    "to_dict",
]
