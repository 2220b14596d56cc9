"""The registry rule of the channel-side kinds (channels, schedules, channel models).

A kind names one definition: registering a second, different class under a key already
taken is an error that names both, whichever registry it is (a plugin that reuses a
built-in kind by mistake would otherwise replace it silently). Registering the same class
again (a module reloaded) is allowed. ``learners.config.register`` applies the same rule
to the learner kinds; it is a copy because ``learners`` must not import ``channels``.
"""

from __future__ import annotations

from typing import Any

__all__ = ["register"]


def register(registry: dict[Any, type], key: Any, cls: type, field: str = "KIND") -> None:
    """Put ``cls`` under ``key``; refuse a key another definition holds (TypeError)."""
    other = registry.get(key)
    if other is not None and _name(other) != _name(cls):
        shown = key.__name__ if isinstance(key, type) else repr(key)
        raise TypeError(
            f"{field}: {shown} is already registered by {_name(other)}; "
            f"{_name(cls)} defines it again"
        )
    registry[key] = cls


def _name(cls: type) -> str:
    return f"{cls.__module__}.{cls.__qualname__}"
