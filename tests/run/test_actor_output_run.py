"""``learner.actor_output: clip`` end to end: a scenario run with it trains, repeats, and
differs from the tanh run of the same seed (the setting reaches the actors)."""

from __future__ import annotations

import pandas as pd

from cosim.runner import run_to_dir
from cosim.scenario import load_scenario

TINY = "scenarios/tiny/multihop_split_d4.yaml"


def test_a_clip_actor_run_trains_repeats_and_differs_from_tanh(tmp_path) -> None:
    clip = load_scenario(TINY, ["learner.actor_output=clip"])
    assert clip.learner.actor_output == "clip"
    for name in ("a", "b"):
        run_to_dir(clip, tmp_path / name, progress=False)
    run_to_dir(load_scenario(TINY), tmp_path / "tanh", progress=False)
    a, b, tanh = (pd.read_parquet(tmp_path / n / "epochs.parquet") for n in ("a", "b", "tanh"))
    pd.testing.assert_frame_equal(a, b)
    trained = a["losses_actor_0"].notna()
    assert trained.any() and a["reward"].notna().all()
    assert not a.loc[trained, "losses_actor_0"].equals(tanh.loc[trained, "losses_actor_0"])
    assert not a["reward"].equals(tanh["reward"])
