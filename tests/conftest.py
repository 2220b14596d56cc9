"""Shared helpers for the network tests: build a traffic scenario from a dict and run it."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import pandas as pd
import pytest


class NetRun:
    """A finished network-only run with its tables at hand."""

    def __init__(self, data: dict[str, Any]) -> None:
        from cosim.analytics import aoi_frame, aoi_summary
        from cosim.logfiles import deliveries_frame
        from cosim.netrun import run_traffic
        from cosim.scenario import scenario_from_dict

        self.scenario = scenario_from_dict(data)
        self.result = run_traffic(self.scenario, progress=False)
        self.net = self.result.network
        self.steps = self.result.steps
        self.aoi = aoi_frame(self.net.aoi)
        self.summary = aoi_summary(self.aoi, self.steps)
        self.deliveries: pd.DataFrame = deliveries_frame(self.net.deliveries)

    def stat(
        self, kind: str, receiver: int | None = None, origin: int | None = None
    ) -> pd.DataFrame:
        s = self.summary[self.summary["kind"] == kind]
        if receiver is not None:
            s = s[s["receiver"] == receiver]
        if origin is not None:
            s = s[s["origin"] == origin]
        return s


def scenario_dict(
    *,
    steps: int,
    seed: int = 0,
    channel: dict[str, Any],
    topology: dict[str, Any] | None = None,
    schedule: dict[str, Any] | None = None,
    routing: dict[str, Any] | None = None,
    traffic: dict[str, Any] | None = None,
    aoi: dict[str, Any] | None = None,
    **network: Any,
) -> dict[str, Any]:
    """A network-only scenario; default: 2 agents, one 29-value policy fragment, no tuples."""
    return {
        "name": "test",
        "seed": seed,
        "steps": steps,
        "network": {
            "topology": topology or {"kind": "full", "n_agents": 2},
            "channel": channel,
            "schedule": schedule or {"kind": "share", "policy_share": 1.0},
            **({"routing": routing} if routing else {}),
            **network,
        },
        "traffic": traffic or {"policy_params": 29, "state_dim": 0, "action_dim": 0},
        **({"aoi": aoi} if aoi else {}),
    }


@pytest.fixture
def run_net() -> Callable[..., NetRun]:
    """``run_net(**scenario_dict kwargs)`` or ``run_net(data=dict)`` -> NetRun."""

    def _run(data: dict[str, Any] | None = None, **kw: Any) -> NetRun:
        return NetRun(data if data is not None else scenario_dict(**kw))

    return _run
