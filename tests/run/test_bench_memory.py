"""The long-run memory benchmark: its lines, and that a long run's memory stays flat."""

from __future__ import annotations

import pytest

from cosim.bench import MEMORY_CASES, bench_memory, memory_profile


def test_memory_profile_fields_and_spooling(monkeypatch: pytest.MonkeyPatch) -> None:
    from channels import logs

    make, _ = MEMORY_CASES["grid8x8-flooding-e1"]
    data = make(3000)
    line = memory_profile(data, stretches=10)
    assert not line["spooled"]
    assert line["engine"] == "compiled" and line["record_deliveries"] is True
    assert line["delivery_rows"] > 100_000 and line["aoi_rows"] > 10_000
    assert line["rss_mib_end"] >= line["rss_mib_after_warmup"] > 0
    # kept as compact int64 records, not as Python tuples (about 200 bytes each)
    assert line["growth_bytes_per_logged_row"] < 120
    data["network"]["record_deliveries"] = False
    off = memory_profile(data, stretches=10)
    assert off["delivery_rows"] == 0 and off["aoi_rows"] == line["aoi_rows"]
    assert off["rss_growth_mib"] < line["rss_growth_mib"]
    monkeypatch.setattr(logs, "SPOOL_ROWS", 20_000)  # what spooling keeps in memory
    spooled = memory_profile(make(3000), stretches=10)
    assert spooled["spooled"] and spooled["delivery_rows"] == line["delivery_rows"]
    assert spooled["rss_growth_mib"] < 0.5 * line["rss_growth_mib"]


@pytest.mark.slow
def test_long_runs_grow_by_their_logs_only() -> None:
    """The benchmark's full cases: 1,000,000 steps of 2 agents and 100,000 of the 8x8 grid."""
    for line in bench_memory():
        assert line["flat"], line
