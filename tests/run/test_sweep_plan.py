"""Sweep planning: the run set, run ids, and one-line errors for bad sweep sections."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from cosim import sweep as sweep_module
from cosim.configload import ConfigError, build
from cosim.sweep import SweepConfig, plan, run_sweep, seed_major, varied_keys

BASE = {
    "name": "t",
    "steps": 200,
    "network": {
        "topology": {"kind": "full", "n_agents": 2},
        "channel": {"kind": "bernoulli", "p": 0.3},
    },
    "traffic": {},
}


def _plan(sweep: dict) -> list:
    return plan({**BASE, "sweep": sweep}, build(SweepConfig, sweep, "sweep"))


def test_runs_are_configs_times_grid_times_seeds() -> None:
    specs = _plan(
        {
            "seeds": [0, 1],
            "grid": {
                "network.channel.p": [0.3679, 0.0183],
                "network.channel.bits_per_slot": [15000, 900],
            },
            "configs": [
                {
                    "label": "centralized",
                    "set": {"network.channel": {"kind": "ideal"}},
                    "with_grid": False,
                },
                {"label": "3dpg"},
            ],
        }
    )
    ids = [s.id for s in specs]
    assert len(ids) == len(set(ids)) == 2 + 2 * 2 * 2
    assert ids[:2] == ["centralized/seed_0", "centralized/seed_1"]
    assert "3dpg,p=0.0183,bits_per_slot=900/seed_1" in ids
    spec = next(s for s in specs if s.id == "3dpg,p=0.0183,bits_per_slot=900/seed_1")
    assert spec.seed == 1 and spec.data["seed"] == 1 and "sweep" not in spec.data
    assert spec.data["network"]["channel"] == {
        "kind": "bernoulli",
        "p": 0.0183,
        "bits_per_slot": 900,
    }
    assert spec.label == "3dpg,p=0.0183,bits_per_slot=900" and spec.config == "3dpg"
    central = specs[0]
    assert central.data["network"]["channel"] == {"kind": "ideal"}


def test_no_configs_no_grid_is_one_run_per_seed_named_after_the_scenario() -> None:
    assert [s.id for s in _plan({"seeds": [3, 5]})] == ["t/seed_3", "t/seed_5"]


def test_ids_are_sanitised_and_colliding_labels_get_a_digest() -> None:
    specs = _plan({"grid": {"name": ["a/b", "a b", "../x"]}})
    ids = [s.id for s in specs]
    assert len(set(ids)) == 3
    for i in ids:
        group = i.split("/")[0]
        assert group and not group.startswith(".") and " " not in group
        assert Path(i).parts == (group, "seed_0")


def test_config_labels_that_sanitise_alike_stay_apart() -> None:
    specs = _plan({"configs": [{"label": "a/b"}, {"label": "a_b"}]})
    assert len({s.id for s in specs}) == 2
    assert all(s.id.startswith("a_b~") for s in specs)
    assert [s.config for s in specs] == ["a/b", "a_b"]


def test_varied_keys_are_leaves() -> None:
    cfg = build(
        SweepConfig,
        {
            "grid": {"network.channel.p": [0.1]},
            "configs": [
                {"label": "c", "set": {"network.channel": {"kind": "ideal"}}, "with_grid": False}
            ],
        },
        "sweep",
    )
    assert varied_keys(cfg) == ["network.channel.kind", "network.channel.p"]


@pytest.mark.parametrize(
    ("sweep", "path"),
    [
        ({"seeds": []}, "sweep.seeds"),
        ({"seeds": [0, 0]}, "sweep.seeds"),
        ({"grid": {"network.channel.q": [1]}}, "sweep.grid.network.channel.q"),
        ({"grid": {"network.chanel.p": [1]}}, "sweep.grid.network.chanel.p"),
        ({"grid": {"network.channel.p": [0.5, 2.0]}}, "sweep.grid.network.channel.p"),
        ({"grid": {"network.channel.p": []}}, "sweep.grid.network.channel.p"),
        ({"grid": {"seed": [1, 2]}}, "sweep.grid.seed"),
        (
            {"configs": [{"label": "a", "set": {"learner.lr": 1}}]},
            "sweep.configs[0].set.learner.lr",
        ),
        ({"configs": [{"label": "a"}, {"label": "a"}]}, "sweep.configs[1].label"),
        ({"configs": [{"set": {}}]}, "sweep.configs[0].label"),
    ],
)
def test_bad_sweeps_name_the_key(sweep: dict, path: str) -> None:
    with pytest.raises(ConfigError) as err:
        _plan(sweep)
    assert err.value.path == path
    assert "\n" not in str(err.value)


def test_nothing_runs_when_one_combination_is_invalid(tmp_path: Path) -> None:
    f = tmp_path / "s.yaml"
    f.write_text(yaml.safe_dump({**BASE, "sweep": {"grid": {"network.channel.p": [0.5, 7]}}}))
    with pytest.raises(ConfigError, match=r"must be <= 1"):
        run_sweep(f, tmp_path / "out", workers=0, progress=False)
    assert not (tmp_path / "out").exists()


def _cli(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "cosim", *args], cwd=cwd, capture_output=True, text=True, timeout=120
    )


@pytest.mark.parametrize(
    ("sweep", "start"),
    [
        (
            {"seeds": [0], "grid": {"network.channel.q": [0.1]}},
            "error: sweep.grid.network.channel.q: unknown key",
        ),
        ({"seeds": []}, "error: sweep.seeds: must list at least one seed"),
    ],
)
def test_cli_bad_sweep_is_one_line_exit_2(tmp_path: Path, sweep: dict, start: str) -> None:
    f = tmp_path / "s.yaml"
    f.write_text(yaml.safe_dump({**BASE, "sweep": sweep}))
    res = _cli("sweep", str(f), "--out", str(tmp_path / "out"), "--quiet", cwd=tmp_path)
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(start), res.stderr
    assert "Traceback" not in res.stderr
    assert not (tmp_path / "out").exists()


def test_runs_start_seed_major_so_a_cut_short_sweep_stays_balanced(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    sweep = {
        "seeds": [3, 1],
        "configs": [{"label": "a", "set": {}}, {"label": "b", "set": {"steps": 150}}],
    }
    specs = _plan(sweep)
    assert [s.id for s in specs] == ["a/seed_3", "a/seed_1", "b/seed_3", "b/seed_1"]
    assert [s.id for s in seed_major(specs, [3, 1])] == [
        "a/seed_3",
        "b/seed_3",
        "a/seed_1",
        "b/seed_1",
    ]
    started: list[str] = []
    real = sweep_module._run_one

    def record(data: dict, path: str, one_thread: bool) -> dict:
        started.append(Path(path).relative_to(tmp_path / "out").as_posix())
        return real(data, path, one_thread)

    monkeypatch.setattr(sweep_module, "_run_one", record)
    scenario = tmp_path / "s.yaml"
    scenario.write_text(yaml.safe_dump({**BASE, "sweep": sweep}))
    run_sweep(scenario, tmp_path / "out", workers=0, progress=False)
    assert started == ["a/seed_3", "b/seed_3", "a/seed_1", "b/seed_1"]
