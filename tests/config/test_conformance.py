"""The conformance checks plugin authors run, over every registered kind, on broken
implementations (each must be caught), and a scenario that loads its kinds as plugins."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import ClassVar

import numpy as np
import pandas as pd
import pytest

from channels.config import BernoulliChannelConfig, ChannelConfig
from channels.conformance import check_channel
from channels.models import BernoulliChannel, ChannelModel
from cosim.tasks import SpreadConfig, TaskConfig
from cosim.tasks.conformance import check_task
from cosim.tasks.spread import SpreadTask
from learners import LearnerConfig, NetConfig
from learners.conformance import check_learners
from learners.random_learner import RandomLearners


def shrunk(cfg: LearnerConfig) -> LearnerConfig:
    """A CI-sized version of a learner config (small nets, short warm-up)."""
    names = {f.name for f in fields(cfg)}  # type: ignore[arg-type]
    if "critic" not in names:
        return cfg
    return replace(
        cfg,  # type: ignore[type-var]
        critic=NetConfig(hidden=(32, 16)),
        batch_size=16,
        learning_starts=32,
        replay_capacity=200,
    )


@pytest.mark.parametrize("kind", sorted(ChannelConfig.registry))
def test_every_channel_kind_conforms(kind: str) -> None:
    check_channel(ChannelConfig.registry[kind]())


@pytest.mark.parametrize("kind", sorted(LearnerConfig.registry))
def test_every_learner_kind_conforms(kind: str) -> None:
    check_learners(shrunk(LearnerConfig.registry[kind]()))


@pytest.mark.parametrize("kind", sorted(TaskConfig.registry))
def test_every_task_kind_conforms(kind: str) -> None:
    check_task(TaskConfig.registry[kind]())


@pytest.mark.parametrize("n", [4, 8])
@pytest.mark.parametrize("fixed", [False, True])
@pytest.mark.parametrize(
    ("reward", "observation"),
    [
        ("global", ("landmarks", "others")),
        ("difference", ("landmarks", "others")),
        ("global", ("landmarks", "distances")),
    ],
)
def test_the_many_agent_spread_settings_conform(
    n: int, fixed: bool, reward: str, observation: tuple[str, ...]
) -> None:
    """The settings of the many-agent studies: as many landmarks as agents, coverage, the
    landmarks redrawn every epoch or fixed (scenarios/multihop_study.yaml), the team's or
    each agent's difference reward, relative positions or distances."""
    grid = [(x, y) for y in (-0.5, 0.5) for x in np.linspace(-0.75, 0.75, n // 2)]
    check_task(
        SpreadConfig(
            n_agents=n,
            n_landmarks=n,
            coordination=False,
            observation=observation,
            landmark_positions=tuple(np.ravel(grid).tolist()) if fixed else (),
            reward=reward,
        )
    )


# --------------------------------------------------------------------- broken channels
@dataclass(frozen=True)
class _FarConfig(BernoulliChannelConfig):
    KIND: ClassVar[str] = ""  # not registered as a kind: only built directly here


class _FarChannel(BernoulliChannel):
    """Every packet also reaches the node two hops away."""

    CONFIG = _FarConfig

    def hear(self, slot, txs, nbrs):  # type: ignore[no-untyped-def]
        for s, r, p in super().hear(slot, txs, nbrs):
            yield s, r, p
            if r != (s + 2) % self.n and s != (s + 2) % self.n:
                yield s, (s + 2) % self.n, p


@dataclass(frozen=True)
class _ForgetfulConfig(BernoulliChannelConfig):
    KIND: ClassVar[str] = ""


class _ForgetfulChannel(BernoulliChannel):
    """Draws its gaps from a stream it never saves."""

    CONFIG = _ForgetfulConfig

    def __init__(self, cfg, n_agents, rng):  # type: ignore[no-untyped-def]
        super().__init__(cfg, n_agents, rng)
        self.own = np.random.default_rng(1)

    def gap(self, node: int) -> int:
        return int(self.own.geometric(self.cfg.p))


@dataclass(frozen=True)
class _UnbuiltConfig(ChannelConfig):
    KIND: ClassVar[str] = ""


def test_broken_channels_are_caught() -> None:
    with pytest.raises(AssertionError, match="not its neighbour"):
        check_channel(_FarConfig(p=0.5))
    with pytest.raises(AssertionError, match="did not continue exactly"):
        check_channel(_ForgetfulConfig(p=0.5))
    with pytest.raises(AssertionError, match="no channel model is registered"):
        check_channel(_UnbuiltConfig())
    assert ChannelModel._by_config[_FarConfig] is _FarChannel


# --------------------------------------------------------------------- broken tasks
class _EndlessTask(SpreadTask):
    def step(self, actions):  # type: ignore[no-untyped-def]
        res = super().step(actions)
        return res._replace(done=False)


class _ShortStateTask(SpreadTask):
    def reset(self, rng):  # type: ignore[no-untyped-def]
        return [s[:-1] for s in super().reset(rng)]


class _GlobalRandomTask(SpreadTask):
    def step(self, actions):  # type: ignore[no-untyped-def]
        res = super().step(actions)
        return res._replace(rewards=res.rewards + np.random.default_rng().normal())


class _TerminalMidEpisodeTask(SpreadTask):
    def step(self, actions):  # type: ignore[no-untyped-def]
        res = super().step(actions)
        return res._replace(terminated=not res.done)


class _UnscoredTask(SpreadTask):
    def step(self, actions):  # type: ignore[no-untyped-def]
        return super().step(actions)._replace(score=float("nan"))


class _BoolScoreTask(SpreadTask):
    def step(self, actions):  # type: ignore[no-untyped-def]
        return super().step(actions)._replace(score=True)


class _StrictTask(SpreadTask):
    def step(self, actions):  # type: ignore[no-untyped-def]
        if any(np.abs(a).max() > 1.0 for a in actions):
            raise ValueError("actions: out of range")
        return super().step(actions)


@pytest.mark.parametrize(
    ("task", "message"),
    [
        (_EndlessTask, "done is still False after horizon"),
        (_ShortStateTask, r"state has shape \(5,\), spec says \(6,\)"),
        (_GlobalRandomTask, "different trajectories"),
        (_StrictTask, "out of range"),
        (_TerminalMidEpisodeTask, "terminated is True but done is False"),
        (_UnscoredTask, "score must be None or a finite number"),
        (_BoolScoreTask, "score must be None or a finite number"),
    ],
)
def test_broken_tasks_are_caught(task: type[SpreadTask], message: str) -> None:
    with pytest.raises(AssertionError, match=message):
        check_task(lambda: task(SpreadConfig()))


class _Float32ScoreTask(SpreadTask):
    def step(self, actions):  # type: ignore[no-untyped-def]
        res = super().step(actions)
        return res._replace(score=np.float32(res.rewards[0]))


def test_a_numpy_score_conforms() -> None:
    check_task(lambda: _Float32ScoreTask(SpreadConfig()))


# --------------------------------------------------------------------- broken learners
class _Float64Learners(RandomLearners):
    def act(self, local_states, explore):  # type: ignore[no-untyped-def]
        return [a.astype(np.float64) for a in super().act(local_states, explore)]


class _NoStateLearners(RandomLearners):
    """Forgets to save its noise stream."""

    def state_dict(self):  # type: ignore[no-untyped-def]
        st = super().state_dict()
        st["rng"]["noise"] = __import__("torch").Generator().manual_seed(99).get_state()
        return st


@pytest.mark.parametrize(
    ("cls", "message"),
    [(_Float64Learners, "float32 array"), (_NoStateLearners, "did not continue exactly")],
)
def test_broken_learners_are_caught(
    cls: type[RandomLearners], message: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    import learners

    monkeypatch.setattr(learners, "build_learners", lambda cfg, o, a, s: cls(cfg, o, a, s))
    with pytest.raises(AssertionError, match=message):
        check_learners(LearnerConfig.registry["random"]())


# --------------------------------------------------------------------- plugins
PLUGIN = '''
"""A task and a channel kind defined outside the project."""
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from channels.config import BernoulliChannelConfig
from channels.models import ChannelModel
from cosim.tasks.base import StepResult, TaskConfig, TaskSpec, check_actions, param


@dataclass(frozen=True)
class DriftConfig(TaskConfig):
    """Each agent steers a point on a line towards 0."""

    KIND = "drift"
    n_agents: int = param(2, doc="agents", ge=1)
    horizon: int = param(10, doc="steps per epoch", ge=1)

    def build(self):
        return DriftTask(self)


class DriftTask:
    def __init__(self, cfg):
        self.spec = TaskSpec(cfg.n_agents, (1,) * cfg.n_agents, (1,) * cfg.n_agents, cfg.horizon)

    def reset(self, rng):
        self.x, self.t = rng.uniform(-1, 1, self.spec.n_agents), 0
        return [np.array([v], np.float32) for v in self.x]

    def step(self, actions):
        a = check_actions(actions, self.spec.act_dims)
        self.x = np.clip(self.x + 0.1 * np.concatenate(a), -1, 1)
        self.t += 1
        r = np.full(self.spec.n_agents, -float(np.abs(self.x).mean()))
        states = [np.array([v], np.float32) for v in self.x]
        return StepResult(states, r, self.t >= self.spec.horizon)

    def close(self):
        pass


@dataclass(frozen=True)
class EveryOtherConfig(BernoulliChannelConfig):
    """Access on even slots only."""

    KIND: ClassVar[str] = "every_other"


class EveryOtherChannel(ChannelModel):
    CONFIG = EveryOtherConfig

    def first_access(self, node):
        return 0

    def gap(self, node):
        return 2
'''

SCENARIO = """\
name: plugin-run
seed: 1
steps: 60
plugins: [my_kinds]
network:
  topology: {kind: full, n_agents: 2}
  channel: {kind: every_other, bits_per_slot: 15000}
task: {kind: drift, n_agents: 2, horizon: 10}
learner: {kind: random}
train: {eval_every: 0}
"""


def _cosim() -> list[str]:
    """The console script as users call it (the working directory is not on its path)."""
    exe = shutil.which("cosim", path=str(Path(sys.executable).parent))
    return [exe] if exe else [sys.executable, "-m", "cosim"]


def test_a_scenario_loads_its_kinds_from_plugin_modules(tmp_path: Path) -> None:
    (tmp_path / "my_kinds.py").write_text(PLUGIN)
    (tmp_path / "s.yaml").write_text(SCENARIO)
    run = subprocess.run(
        [*_cosim(), "run", "s.yaml", "--out", "out", "--quiet"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert run.returncode == 0, run.stderr
    deliveries = pd.read_parquet(tmp_path / "out" / "deliveries.parquet")
    assert len(deliveries) > 0 and (deliveries["slot"] % 2 == 0).all()
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["steps"] == 60
    assert "plugins: [my_kinds]" in (tmp_path / "out" / "config.yaml").read_text()


def test_a_missing_plugin_is_a_one_line_error(tmp_path: Path) -> None:
    (tmp_path / "s.yaml").write_text(SCENARIO.replace("my_kinds", "no_such_module"))
    run = subprocess.run(
        [*_cosim(), "validate", "s.yaml"], cwd=tmp_path, capture_output=True, text=True
    )
    assert run.returncode == 2
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in run.stderr
    assert lines[0].startswith("error: plugins[0]: cannot import 'no_such_module'")


class _ForgetfulSpread(SpreadTask):
    """Persistent agents, but a loaded state is ignored."""

    def load_state_dict(self, state):  # type: ignore[no-untyped-def]
        pass


def test_task_state_round_trip_is_checked() -> None:
    check_task(SpreadConfig(reset_agents=False))
    with pytest.raises(AssertionError, match="did not continue exactly"):
        check_task(lambda: _ForgetfulSpread(SpreadConfig(reset_agents=False)))


def test_a_second_model_for_one_config_is_refused() -> None:
    with pytest.raises(
        TypeError,
        match=r"^CONFIG: _FarConfig is already registered by .*_FarChannel; "
        r".*_Again defines it again$",
    ):

        class _Again(BernoulliChannel):
            CONFIG = _FarConfig


CONFIG_ONLY = """
from dataclasses import dataclass
from typing import ClassVar

from channels.config import ChannelConfig, ScheduleConfig
from cosim.tasks.base import TaskConfig
from learners.config import LearnerConfig


@dataclass(frozen=True)
class LonelyChannel(ChannelConfig):  # a subclass of a built-in config would use its model
    KIND: ClassVar[str] = "lonely"
    bits_per_slot: int = 15000


@dataclass(frozen=True)
class LonelyTask(TaskConfig):
    KIND = "lonely_task"


@dataclass(frozen=True)
class LonelyLearner(LearnerConfig):
    KIND: ClassVar[str] = "lonely_learner"


@dataclass(frozen=True)
class LonelySchedule(ScheduleConfig):  # neither alternate nor share: no node runs it
    KIND: ClassVar[str] = "lonely_schedule"
"""


@pytest.mark.parametrize(
    ("edit", "field"),
    [
        ({"channel": "{kind: lonely}"}, "network.channel.kind: no channel model"),
        ({"task": "{kind: lonely_task}"}, "task.kind: LonelyTask does not define build()"),
        ({"learner": "{kind: lonely_learner}"}, "learner.kind: no learner is registered"),
        (
            {"schedule": "{kind: lonely_schedule}"},
            "network.schedule.kind: 'lonely_schedule' has no implementation",
        ),
    ],
)
def test_a_plugin_kind_without_implementation_fails_validation(
    tmp_path: Path, edit: dict[str, str], field: str
) -> None:
    (tmp_path / "lonely.py").write_text(CONFIG_ONLY)
    text = SCENARIO.replace("my_kinds", "lonely")
    text = text.replace("{kind: every_other, bits_per_slot: 15000}", "{kind: bernoulli}")
    text = text.replace("{kind: drift, n_agents: 2, horizon: 10}", "{kind: spread}")
    for key, value in edit.items():
        lines = [ln for ln in text.splitlines() if not ln.strip().startswith(f"{key}:")]
        if key in ("channel", "schedule"):
            lines.insert(lines.index("network:") + 1, f"  {key}: {value}")
        else:
            lines.append(f"{key}: {value}")
        text = "\n".join(lines) + "\n"
    (tmp_path / "s.yaml").write_text(text)
    run = subprocess.run(
        [*_cosim(), "validate", "s.yaml"], cwd=tmp_path, capture_output=True, text=True
    )
    assert run.returncode == 2, run.stdout
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in run.stderr, run.stderr
    assert lines[0].startswith("error: " + field), lines[0]


def test_cosim_check_runs_the_checks_of_a_plugins_kinds(tmp_path: Path) -> None:
    (tmp_path / "my_kinds.py").write_text(PLUGIN)
    broken = PLUGIN.replace("self.t >= self.spec.horizon", "False").replace("my_kinds", "bad")
    (tmp_path / "bad_kinds.py").write_text(broken)
    good = subprocess.run(
        [*_cosim(), "check", "my_kinds"], cwd=tmp_path, capture_output=True, text=True
    )
    assert good.returncode == 0, good.stdout + good.stderr
    assert good.stdout.splitlines() == ["ok   task drift", "ok   channel every_other"]
    bad = subprocess.run(
        [*_cosim(), "check", "bad_kinds"], cwd=tmp_path, capture_output=True, text=True
    )
    assert bad.returncode == 1
    assert bad.stdout.splitlines()[0].startswith("FAIL task drift: AssertionError: task conf")


def test_cosim_check_refuses_modules_without_kinds_in_one_line(
    capsys: pytest.CaptureFixture[str],
) -> None:
    from cosim.cli import main

    assert main(["check", "json"]) == 2
    assert capsys.readouterr().err.startswith("error: modules: they register no")
    assert main(["check", "no_such_module"]) == 2
    assert capsys.readouterr().err.startswith("error: modules[0]: cannot import 'no_such_module'")
