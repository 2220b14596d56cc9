"""Scenario pieces the tests share (import as ``from builders import ...``: pytest puts
``tests/`` on the path)."""

from __future__ import annotations

from typing import Any

TINY_3DPG: dict[str, Any] = {
    "kind": "3dpg",
    "critic": {"hidden": [16, 8]},
    "batch_size": 8,
    "learning_starts": 16,
}
"""A 3DPG learner small enough to train within a few dozen steps."""
