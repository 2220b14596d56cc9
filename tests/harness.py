"""Output hashes of every shipped scenario at a short length: the refactoring harness.

``tests/parity/test_output_hashes.py`` runs each case and compares its hashes with
``tests/golden_hashes.json``. Only what is the same on every machine is kept there: the
network's outputs (deliveries, AoI records, the AoI and availability summaries, packet and
bit counts) depend on the seeded channel and the message sizes alone, while rewards and
learner weights pass through float kernels that differ between CPUs in the last bits.

To check a change that must not move any number on one machine, hash everything before and
after::

    python tests/harness.py > before.json      # at the old commit
    python tests/harness.py > after.json       # at the new one
    diff before.json after.json

After a change that is meant to alter the network's outputs, rewrite the golden file:
``COSIM_UPDATE_GOLDEN=1 python -m pytest tests/parity/test_output_hashes.py``.
"""

from __future__ import annotations

import hashlib
import json
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd
import yaml

ROOT = Path(__file__).resolve().parents[1]
GOLDEN = Path(__file__).with_name("golden_hashes.json")
SHORT = 100
"""Steps of a full-size scenario in the harness."""
WALL = {"wall_s", "agent_slots_per_s", "steps_per_s", "train_s", "resumed_from_step"}


@dataclass(frozen=True)
class Case:
    name: str
    data: dict[str, Any]


def _short(data: dict[str, Any]) -> dict[str, Any]:
    return {**data, "steps": min(int(data.get("steps", SHORT)), SHORT)}


def cases() -> list[Case]:
    """Every shipped scenario's base at a short length (network-only ones on both
    engines), and every run of the CI-sized sweeps under ``scenarios/tiny`` (first seed)."""
    from cosim.configload import ConfigError, build
    from cosim.scenario import scenario_from_dict
    from cosim.sweep import SweepConfig, plan

    out: list[Case] = []
    for path in sorted((ROOT / "scenarios").glob("*.yaml")):
        raw = yaml.safe_load(path.read_text())
        base = _short({k: v for k, v in raw.items() if k != "sweep"})
        if base.get("learner") is None:
            for engine in ("simpy", "compiled"):
                data = {**base, "network": {**base["network"], "engine": engine}}
                try:
                    scenario_from_dict(data)
                except ConfigError as exc:  # the compiled engine cannot run this one
                    assert exc.path == "network.engine", exc
                    continue
                out.append(Case(f"{path.stem}[{engine}]", data))
        else:
            out.append(Case(path.stem, base))
    for path in sorted((ROOT / "scenarios" / "tiny").glob("*.yaml")):
        raw = yaml.safe_load(path.read_text())
        if not raw.get("sweep"):
            out.append(Case(f"tiny/{path.stem}", raw))
            continue
        cfg = build(SweepConfig, {**raw["sweep"], "seeds": raw["sweep"]["seeds"][:1]}, "sweep")
        for spec in plan(raw, cfg):
            out.append(Case(f"tiny/{path.stem}/{spec.id}", spec.data))
    return out


def _frame_digest(df: pd.DataFrame) -> str:
    """A digest of a frame's columns, names, dtypes and values (not of the file's bytes,
    which carry the writer's version)."""
    h = hashlib.sha256()
    for name in df.columns:
        col = df[name]
        h.update(f"{name}:{col.dtype}".encode())
        if isinstance(col.dtype, pd.CategoricalDtype):
            h.update("|".join(map(str, col.cat.categories)).encode())
            h.update(col.cat.codes.to_numpy().tobytes())
        else:
            h.update(col.to_numpy().tobytes())
    return h.hexdigest()[:16]


def _json_digest(obj: Any) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True).encode()).hexdigest()[:16]


def portable_hashes(out: Path) -> dict[str, str]:
    """What every machine reproduces: the network's outputs and summaries."""
    summary = json.loads((out / "summary.json").read_text())
    network = {k: summary.get(k) for k in ("aoi", "availability", "packets_sent", "bits_sent")}
    return {
        "deliveries": _frame_digest(pd.read_parquet(out / "deliveries.parquet")),
        "aoi": _frame_digest(pd.read_parquet(out / "aoi.parquet")),
        "network_summary": _json_digest(network),
    }


def all_hashes(out: Path) -> dict[str, str]:
    """Everything a run writes (for before/after on one machine): also the epochs, the
    whole summary but its wall-clock fields, and the learners' tensors."""
    got = portable_hashes(out)
    summary = json.loads((out / "summary.json").read_text())
    got["summary"] = _json_digest({k: v for k, v in summary.items() if k not in WALL})
    if (out / "epochs.parquet").is_file():
        got["epochs"] = _frame_digest(pd.read_parquet(out / "epochs.parquet"))
    if (out / "learners.pt").is_file():
        import torch

        state = torch.load(out / "learners.pt", weights_only=True)
        h = hashlib.sha256()
        _hash_state(state, h)
        got["learners"] = h.hexdigest()[:16]
    return got


def _hash_state(obj: Any, h: Any) -> None:
    import torch

    if isinstance(obj, torch.Tensor):
        h.update(obj.detach().cpu().contiguous().numpy().tobytes())
    elif isinstance(obj, dict):
        for k in sorted(obj, key=str):
            h.update(str(k).encode())
            _hash_state(obj[k], h)
    elif isinstance(obj, list | tuple):
        for v in obj:
            _hash_state(v, h)
    else:
        h.update(repr(obj).encode())


def run_case(case: Case, out: Path) -> Path:
    from cosim.runner import run_to_dir
    from cosim.scenario import scenario_from_dict

    run_to_dir(scenario_from_dict(case.data), out, progress=False)
    return out


def main() -> None:
    result = {}
    with tempfile.TemporaryDirectory() as tmp:
        for k, case in enumerate(cases()):
            result[case.name] = all_hashes(run_case(case, Path(tmp) / str(k)))
    json.dump(result, sys.stdout, indent=1, sort_keys=True)
    print()


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT))
    main()
