"""Resource estimates: refused before anything is allocated, in one line naming the key."""

from __future__ import annotations

import contextlib
import io
import time
from pathlib import Path

import pandas as pd
import pytest
import yaml

from cosim import resources
from cosim.cli import main
from cosim.configload import ConfigError
from cosim.scenario import scenario_from_dict

ROOT = Path(__file__).resolve().parents[2]


def _cli(*args: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(list(args))
    return rc, out.getvalue(), err.getvalue()


@pytest.mark.parametrize(
    ("args", "key"),
    [
        # a million agents on the default (full, learning) scenario: validation must not
        # build a million-squared graph, and the run is refused for its memory
        (
            ["--set", "network.topology.n_agents=1000000", "--set", "task.n_agents=1000000"],
            "network.topology.n_agents",
        ),
        # a network-only line of 200000 agents: the SimPy engine's per-node state is O(D^2)
        (
            [
                str(ROOT / "scenarios/whatif_line_flooding.yaml"),
                "--set",
                "network.topology.n_agents=200000",
            ],
            "network.topology.n_agents",
        ),
    ],
)
def test_runs_too_big_are_refused_at_once(tmp_path: Path, args: list[str], key: str) -> None:
    t0 = time.monotonic()
    rc, _, err = _cli("run", *args, "--out", str(tmp_path / "out"), "--quiet")
    assert rc == 2 and len(err.strip().splitlines()) == 1, err
    assert err.startswith(f"error: {key}: the run would need about ") and "--max-memory" in err
    assert time.monotonic() - t0 < 30  # no graph of D^2 edges, no allocation
    assert not (tmp_path / "out").exists()


def test_a_long_dense_run_is_refused_for_its_disk(tmp_path: Path) -> None:
    """Its logs spool to disk, so it is the disk that runs out (outputs and spool files)."""
    f = str(ROOT / "scenarios/whatif_grid_flooding.yaml")
    out = str(tmp_path / "o")
    rc, _, err = _cli("run", f, "--set", "steps=100000000", "--out", out, "--quiet")
    assert rc == 2 and err.startswith("error: network.record_deliveries: the outputs would ")
    assert "spool" in err or "deliveries.parquet" in err


def test_disk_limit_names_record_deliveries(tmp_path: Path) -> None:
    f = str(ROOT / "scenarios/whatif_grid_flooding.yaml")
    rc, _, err = _cli("run", f, "--max-disk", "1M", "--out", str(tmp_path / "o"), "--quiet")
    assert rc == 2 and err.startswith("error: network.record_deliveries: the outputs would take")
    assert "network.record_deliveries: false" in err and not (tmp_path / "o").exists()


def test_a_huge_delay_no_longer_allocates_its_length(tmp_path: Path) -> None:
    """The tuple store is bounded by the run's length: a delay longer than the run just
    means nothing arrives in time."""
    f = str(ROOT / "scenarios/tiny/paper_exp2.yaml")
    rc, _, err = _cli(
        "run", f, "--set", "network.delay_slots=1000000000", "--out", str(tmp_path), "--quiet"
    )
    assert rc == 0, err
    assert (tmp_path / "summary.json").is_file()


def test_validate_prints_the_estimates_as_yaml_comments(tmp_path: Path) -> None:
    f = str(ROOT / "scenarios/paper_exp1.yaml")
    rc, out, err = _cli("validate", f, "--out", str(tmp_path))
    assert rc == 0, err
    assert "# estimated peak memory:" in out and "# estimated outputs on disk:" in out
    assert "the replay memories (learner.replay_capacity)" in out
    assert yaml.safe_load(out)["name"] == "paper-exp1"  # still the resolved scenario
    rc, out, err = _cli("validate", f, "--max-memory", "10M")
    assert rc == 2 and err.startswith("error: ") and "--max-memory 10.0 MiB" in err


@pytest.mark.parametrize("text", ["lots", "-1G", "0", "inf", "1Q", ""])
def test_bad_limits_are_one_line(text: str) -> None:
    rc, _, err = _cli("validate", f"--max-memory={text}")
    assert rc == 2 and err.startswith("error: --max-memory: ") and len(err.splitlines()) == 1


@pytest.mark.parametrize(
    ("text", "n"), [("8G", 8 << 30), ("500M", 500 << 20), ("1.5KiB", 1536), ("123", 123)]
)
def test_parse_size(text: str, n: int) -> None:
    assert resources.parse_size(text, "--max-disk") == n


def test_log_estimates_bracket_what_runs_log(tmp_path: Path) -> None:
    """The estimates err high, but not wildly: within [0.5, 10] x what two real runs log."""
    for name in ("whatif_grid_flooding", "whatif_line_flooding"):
        data = yaml.safe_load((ROOT / "scenarios/tiny" / f"{name}.yaml").read_text())
        data.pop("sweep", None)
        f = tmp_path / f"{name}.yaml"
        f.write_text(yaml.safe_dump(data))
        out = tmp_path / name
        assert _cli("run", str(f), "--out", str(out), "--quiet")[0] == 0
        sc = scenario_from_dict(data)
        est_deliveries, est_aoi = resources._log_rows(sc)
        deliveries = len(pd.read_parquet(out / "deliveries.parquet"))
        aoi = len(pd.read_parquet(out / "aoi.parquet"))
        assert 0.5 <= est_deliveries / deliveries <= 10, (name, est_deliveries, deliveries)
        assert 0.5 <= est_aoi / aoi <= 10, (name, est_aoi, aoi)
        disk = sum(p.stat().st_size for p in out.glob("*.parquet"))
        assert resources.total(resources.disk_needs(sc)) <= 10 * disk


def test_memory_estimate_grows_with_what_sizes_it() -> None:
    def need(**net: object) -> int:
        network = {"topology": {"kind": "line", **net}, "engine": "simpy"}
        data = {"steps": 1000, "network": network, "traffic": {}}
        needs = resources.memory_needs(scenario_from_dict(data))
        return next(n.nbytes for n in needs if n.what == "the network's per-node state")

    assert need(n_agents=400) > 3.5 * need(n_agents=200) > 0  # per-node state is O(D^2)
    with pytest.raises(ConfigError, match=r"^network\.topology\.n_agents: "):
        sc = scenario_from_dict({"network": {"topology": {"n_agents": 10**6}}, "traffic": {}})
        resources.check_limits(sc, 1 << 30, 1 << 40)


def test_sweeps_are_refused_before_they_start(tmp_path: Path) -> None:
    data = yaml.safe_load((ROOT / "scenarios/tiny/whatif_grid_flooding.yaml").read_text())
    data["sweep"] = {"seeds": [0, 1, 2, 3]}
    f = tmp_path / "s.yaml"
    f.write_text(yaml.safe_dump(data))
    out = tmp_path / "sweep"
    sc = scenario_from_dict({k: v for k, v in data.items() if k != "sweep"})
    one = resources.total(resources.disk_needs(sc))
    # each run fits the disk, the four together do not
    rc, _, err = _cli("sweep", str(f), "--out", str(out), f"--max-disk={int(3.5 * one)}")
    assert rc == 2 and err.startswith("error: steps: the sweep's 4 runs would write about ")
    # memory is shared by the runs that go at once
    need = resources.BASE_BYTES + resources.total(resources.memory_needs(sc))
    args = ["sweep", str(f), "--out", str(out), f"--max-memory={int(1.5 * need)}", "--quiet"]
    rc, _, err = _cli(*args, "--workers", "2")
    assert rc == 2 and "per run, 2 at once" in err and "(sweep run " in err, err
    assert not out.exists()
    rc, _, err = _cli(*args, "--workers", "0")
    assert rc == 0, err
