"""The network benchmark runs end to end and reports its same-run baseline."""

from __future__ import annotations

from cosim.bench import bench_network, per_slot_events_rate


def test_per_slot_baseline_counts_agent_slots() -> None:
    assert per_slot_events_rate(3, 0.5, 2000) > 0


def test_bench_network_quick_lines() -> None:
    lines = bench_network(quick=True)
    assert [line["case"] for line in lines] == [
        "paper-2agent-e4",
        "grid8x8-flooding-e1",
        "full32-ideal",
    ]
    for line in lines:
        assert line["agent_slots_per_s"] > 0 and line["per_slot_events_agent_slots_per_s"] > 0
        want = line["agent_slots_per_s"] / line["per_slot_events_agent_slots_per_s"]
        assert abs(line["ratio_to_per_slot_events"] - want) <= 0.01 * want + 0.01
        assert line["receptions"] >= line["packets"] > 0
        # the compiled engine runs every case, with the SimPy engine timed beside it
        assert line["engine"] == "compiled" and line["simpy_engine_agent_slots_per_s"] > 0
